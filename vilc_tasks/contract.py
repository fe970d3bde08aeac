"""The vilc env contract, once: what agents read from an env built on a :class:`TaskSpec`,
and what the gymnasium env reads from a simulator backend's task env.

:class:`SpecEnvContract` gives a gymnasium env the contract's attributes and methods
(observation layout, adapted DoFs, action kind and map, the stiffness <-> action map, the
pure batched reward) and the common action check. The env sets ``task_spec``, ``weights``
(its :class:`CostWeights`), ``action_low`` / ``action_high`` (the values at action -1 / +1:
stiffness in N/m, or force gains) and ``action_space``.

:class:`TaskBackend` is the interface a backend's task env (robosuite or ManiSkill) offers
:class:`~vilc_tasks.envs.VilcEnv`: the ``vilc_*`` calls, the metrics, rendering and closing;
:class:`ForceGainBackend` adds the default-gains action of the force-tracking tasks.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Protocol, Tuple, runtime_checkable

import numpy as np

from vilc_tasks.checks import finite_action
from vilc_tasks.forwarding import Forwarded
from vilc_tasks.specs.base import CostWeights, TaskSpec, action_to_values, reward, values_to_action


def action_bounds(env: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """(low, high): the values at action -1 / +1 of an env following the vilc contract
    (``action_low`` / ``action_high``); None if it has none."""
    if hasattr(env, "action_low"):
        return np.asarray(env.action_low, dtype=float), np.asarray(env.action_high, dtype=float)
    return None


class TaskCoreView(Protocol):
    """What :class:`~vilc_tasks.envs.VilcEnv` reads from a backend's task core
    (:class:`~vilc_tasks.core.TaskCoreBase`)."""

    #: the task's spec (a task with a controller choice: the chosen controller's variant)
    spec: TaskSpec
    #: the cost weights of the env's reward
    weights: CostWeights


@runtime_checkable
class TaskBackend(Protocol):
    """A task on one simulator backend, as :class:`~vilc_tasks.envs.VilcEnv` drives it.

    Actions are the law's normalised action (the gymnasium action, checked and clipped to
    [-1, 1]); observations are flat float32 vectors in ``core.spec``'s layout.
    """

    #: the task core: spec and cost weights
    core: TaskCoreView
    #: policy (control) rate (Hz); one :meth:`vilc_step` lasts 1 / control_freq s
    control_freq: float

    def vilc_reset(self, seed: int) -> Dict[str, Any]:
        """Start an episode with the task's randomness seeded by ``seed``; returns the step info at t = 0."""
        ...

    def vilc_step(self, action: np.ndarray) -> Tuple[bool, Dict[str, Any]]:
        """One policy step with ``action``; returns (horizon reached, per-step info)."""
        ...

    def vilc_observation(self) -> np.ndarray:
        """The flat observation (float32, ``core.spec.obs_layout``) of the current state."""
        ...

    def terminated(self) -> bool:
        """Whether the episode ended by the task's own condition (not the horizon)."""
        ...

    def episode_metrics(self) -> Dict[str, float]:
        """Task metrics of the episode so far."""
        ...

    def render_frame(self) -> np.ndarray:
        """An RGB frame (H, W, 3), uint8."""
        ...

    def close(self) -> None:
        """Release the simulator."""
        ...


@runtime_checkable
class ForceGainBackend(TaskBackend, Protocol):
    """A force-tracking task's backend (``action_kind == "force_gains"``): a :class:`TaskBackend`
    that also names the action of its controller's hand-set gains (the ``adaptive`` baseline)."""

    def default_action(self) -> np.ndarray:
        """The normalised action of the controller's default (hand-set) gains."""
        ...


class SpecEnvContract:
    """Mixin: the vilc env contract read off ``self.task_spec`` (see the module docstring)."""

    obs_layout = Forwarded("task_spec", "Observation part name -> slice of the flat float32 observation.")
    adapted_dofs = Forwarded("task_spec", "Names of the action entries: adapted axes, or force-controller gains.")
    action_kind = Forwarded("task_spec", '``"stiffness"`` (action = adapted K) or ``"force_gains"`` '
                            "(action = force-controller gains).")
    action_map = Forwarded("task_spec", '``"linear"`` or ``"log"``: how [-1, 1] maps onto [action_low, action_high].')

    #: what ``f_ext`` and ``goal_pos`` of an observation describe (see ``specs.base.F_EXT_TIMINGS``):
    #: the control step that just ended, as a wrist sensor reads it, on every simulator task
    f_ext_timing: str = "ended"

    @property
    def supports_adaptive_law(self) -> bool:
        """Whether the controller adapts on its own (force tracking): the ``adaptive`` baseline applies."""
        return self.task_spec.action_kind == "force_gains"

    def stiffness_to_action(self, K: np.ndarray) -> np.ndarray:
        """Normalised action for stiffness K (N/m) of the adapted axes (or for gains)."""
        return values_to_action(K, self.action_low, self.action_high, self.action_map).astype(np.float32)

    def action_to_stiffness(self, a: np.ndarray) -> np.ndarray:
        """Stiffness (N/m) or gains commanded by a normalised action."""
        return action_to_values(a, self.action_low, self.action_high, self.action_map)

    def reward_fn(self, obs: Any, action: Any, next_obs: Any) -> Any:
        """The env's reward as a pure, batched function (numpy or torch)."""
        return reward(obs, action, next_obs, self.task_spec, self.weights)

    def checked_action(self, action: Any) -> np.ndarray:
        """``action`` as float64 clipped to [-1, 1]; ValueError for a wrong shape or NaN / inf."""
        a = finite_action(action, self.action_space.shape,
                          hint=f"actions are normalised {self.action_kind} {self.adapted_dofs} in [-1, 1]")
        return np.clip(a, -1.0, 1.0)
