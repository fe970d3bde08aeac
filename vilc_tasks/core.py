"""What every task shares on every backend: spec, cost weights, random generator, goal and
home pose, the pre-episode settle, the flat observation, the cost, per-step info and episode
statistics.

A backend's task core subclasses :class:`TaskCoreBase` and provides ``arm`` (an object with
the :class:`~vilc_tasks.controllers.laws.LawFacade` interface), the physics substep the settle
runs on (``substeps_in``, ``substep``) and ``apply_external_force``.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Dict, Optional, Sequence

import numpy as np

from vilc_tasks.controllers.registry import controller as controller_entry
from vilc_tasks.controllers.vic import action_to_stiffness, orientation_error
from vilc_tasks.specs.base import CostWeights, TaskSpec, impedance_cost


def level_orientation(R: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation with the tool z axis pointing straight down, heading of ``R`` turned by ``yaw`` (rad)."""
    z = np.array([0.0, 0.0, -1.0])
    x = R[:, 0] - np.dot(R[:, 0], z) * z
    x /= np.linalg.norm(x)
    c, s = np.cos(yaw), np.sin(yaw)
    x = c * x + s * np.cross([0.0, 0.0, 1.0], x)
    return np.column_stack([x, np.cross(z, x), z])


def law_overrides(spec: TaskSpec, controller: str, extra: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The arm law's config fields a task's spec implies for ``controller`` (its config class's
    :meth:`~vilc_tasks.controllers.config.LawConfig.spec_fields`: "vic": adapted axes and
    stiffness bounds; "vic_force" / "hfmc": the gain bounds), with the reference set by the
    task, then ``extra``. An unknown controller raises ``ConfigError`` naming the valid ones."""
    return {"reference": "task", **controller_entry(controller).spec_fields(spec), **(extra or {})}


def scale_weights(weights: CostWeights, reward_scale: Optional[float]) -> CostWeights:
    """``weights`` with every cost term multiplied by ``reward_scale`` (None: unchanged), so the
    reward -C becomes ``reward_scale * (-C)`` in the simulator's reward and in the pure reward
    function alike. ``reward_scale`` must be a finite number > 0 (a negative one would turn the
    cost into a reward to maximise)."""
    if reward_scale is None:
        return weights
    try:
        s = float(reward_scale)
    except (TypeError, ValueError):
        s = float("nan")
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"reward_scale must be None (unscaled) or a finite number > 0, got {reward_scale!r}")
    return dataclasses.replace(weights, q_pos=weights.q_pos * s, q_vel=weights.q_vel * s, r=weights.r * s,
                               q_force=weights.q_force * s)


class TaskCoreBase:
    """State and helpers shared by the task environments of every backend.

    Args:
        spec: the task's backend-neutral spec.
        alpha_Q, alpha_R: cost scale factors (None keeps the spec's defaults).
        q_mode: tracking weight Q "constant" (default) or "linear" in the deviation
            (:data:`~vilc_tasks.specs.base.Q_MODES`); the episode metrics report it as
            ``q_growth_per_m`` (0 for constant Q) and ``weights.q_mode`` names it.

    ``rng`` starts unseeded; :meth:`seed` replaces it, and a backend may derive it from its
    simulator's own seeded generator (robosuite:
    :meth:`~vilc_tasks.robosuite.base.RobosuiteTaskCore.follow_env_rng`).
    """

    def __init__(self, spec: TaskSpec, alpha_Q: Optional[float] = None, alpha_R: Optional[float] = None,
                 q_mode: Optional[str] = None) -> None:
        self.spec = spec
        self.weights: CostWeights = spec.cost_weights(alpha_Q, alpha_R, q_mode)
        self.rng = np.random.default_rng()
        self.external_force = np.zeros(3)
        self.goal_pos = np.zeros(3)
        self.home_pos = np.zeros(3)
        self._last_action = np.zeros(spec.n_adapted)
        self.reset_stats()

    @property
    def arm(self) -> Any:
        raise NotImplementedError

    def seed(self, seed: Optional[int]) -> None:
        self.rng = np.random.default_rng(seed)

    def take_home(self) -> None:
        """Hold the pose reached as home and goal; statistics restart (end of the settle)."""
        arm = self.arm
        arm.set_reference(arm.state.pos)
        self.home_pos = arm.state.pos.copy()
        self.goal_pos = self.home_pos.copy()
        self.reset_stats()

    # --- the pre-episode settle -------------------------------------------------------------
    def substeps_in(self, seconds: float) -> int:
        """The number of physics substeps lasting ``seconds`` (backend)."""
        raise NotImplementedError

    def substep(self) -> None:
        """One physics substep outside an env step: the arm's law runs, the external force acts (backend)."""
        raise NotImplementedError

    def settle(self, seconds: float = 0.6, target: Optional[np.ndarray] = None, yaw: float = 0.0) -> None:
        """Level the tool, move it stiffly towards ``target`` (m, world; default: stay) for
        ``seconds`` and take the pose reached as home; ``yaw`` (rad) turns the tool about the
        vertical. Runs before t = 0 of the episode, on the backend's physics substeps: the
        reference reaches ``target`` halfway and holds it; a VIC law runs at ``k_max``
        meanwhile, its commanded stiffness restored at the end."""
        arm = self.arm
        start = arm.state.pos
        end = start if target is None else np.asarray(target, dtype=float)
        arm.set_reference(start, level_orientation(arm.state.rot, yaw))
        saved = arm.stiffness.copy() if hasattr(arm.ctrl, "stiffness") else None
        if saved is not None:
            arm.set_stiffness(arm.k_max)
        n = self.substeps_in(seconds)
        for i in range(n):
            arm.set_reference(start + min(1.0, 2.0 * i / n) * (end - start))
            self.substep()
        if saved is not None:
            arm.set_stiffness(saved)
        self.take_home()

    # --- observation / reward --------------------------------------------------------------
    def set_action(self, action: np.ndarray) -> None:
        self._last_action = np.asarray(action, dtype=float)

    def observation(self, extras: Optional[Dict[str, np.ndarray]] = None,
                    action_values: Optional[np.ndarray] = None) -> np.ndarray:
        """Flat observation in the spec's layout; ``action_values`` fills the action entry
        (default: the applied stiffness of the adapted axes)."""
        arm = self.arm
        st = arm.state
        if action_values is None:
            action_values = arm.applied_stiffness[arm.adapted]
        parts = [st.pos, st.twist()[:3], arm.last_wrench[:3], self.goal_pos, action_values]
        for name, n in self.spec.extras:
            parts.append(np.asarray(extras[name], dtype=float).reshape(n))
        return np.concatenate(parts).astype(np.float32)

    def cost(self) -> float:
        st = self.arm.state
        K = action_to_stiffness(self._last_action, self.spec.k_min, self.spec.k_max)
        return float(impedance_cost(self.goal_pos - st.pos, -st.twist()[:3], K, self.weights))

    def reset_stats(self) -> None:
        self._stats = {"n": 0, "dev_sum": 0.0, "dev_max": 0.0, "k_sum": 0.0, "f_max": 0.0}

    def record(self, info: Dict[str, Any]) -> Dict[str, Any]:
        """Accumulate episode statistics from one step's info; returns the info."""
        s = self._stats
        s["n"] += 1
        s["dev_sum"] += info["deviation"]
        s["dev_max"] = max(s["dev_max"], info["deviation"])
        s["k_sum"] += float(np.mean(info["stiffness"][list(self.spec.adapted_index)]))
        s["f_max"] = max(s["f_max"], float(np.linalg.norm(info["f_ext_peak"])))
        return info

    def episode_metrics(self) -> Dict[str, float]:
        s, n = self._stats, max(self._stats["n"], 1)
        return {
            "mean_deviation_m": s["dev_sum"] / n,
            "max_deviation_m": s["dev_max"],
            "mean_stiffness": s["k_sum"] / n,
            "max_force_n": s["f_max"],
            "q_growth_per_m": float(self.weights.q_growth),
        }

    def step_info(self) -> Dict[str, Any]:
        arm = self.arm
        st = arm.state
        return {
            "stiffness": np.array(arm.applied_stiffness),
            "f_ext": arm.last_wrench[:3].copy(),
            "f_ext_peak": arm.peak_wrench[:3].copy(),
            "eef_pos": st.pos,
            "goal_pos": self.goal_pos.copy(),
            "deviation": float(np.linalg.norm(self.goal_pos - st.pos)),
            "external_force": self.external_force.copy(),
            "orientation_error": float(np.linalg.norm(orientation_error(arm.goal_ori, st.rot))),
        }


class TaskHooks:
    """The task side every backend's base env shares: the parameters taken from the keyword
    arguments, and the hooks a task fills in, in the order they run.

    Construction: :meth:`_take_params` (called first by the backend's ``__init__``) stores
    ``params`` (an instance of the task's ``PARAMS``), sets their :meth:`~TaskParams.attributes`
    on the env, starts the task clock ``_t`` and calls :meth:`_configure`.

    Episode start, after the backend's own reset: :meth:`_init_objects` (objects placed),
    the external force cleared, :meth:`_settle` (the stiff pre-episode move), ``_t = 0``,
    :meth:`_episode_start`. Every policy step: :meth:`_law_action`, the core's action, then
    :meth:`_pre_step`. Every physics substep: :meth:`_substep_hook` (robosuite: before the
    controller's update; ManiSkill: after it), then the clock advances.
    """

    PARAMS: type
    core: Any
    params: Any
    _t: float
    #: the pre-episode settle: its duration (s), target (m, world; None: stay) and tool yaw (rad)
    SETTLE_SECONDS = 0.6
    SETTLE_TARGET: Optional[Sequence[float]] = None
    SETTLE_YAW = 0.0

    def _take_params(self, kwargs: Dict[str, Any]) -> Any:
        """Take the task's parameters out of ``kwargs`` (see the class docstring); returns them."""
        self.params = self.PARAMS.from_kwargs(kwargs, owner=type(self).__name__)
        for name, value in self.params.attributes().items():
            setattr(self, name, value)
        self._t = 0.0
        self._configure()
        return self.params

    def _controller_overrides(self, extra: Optional[Dict[str, Any]]) -> Dict[str, Any]:
        """The law config fields the parameters imply, updated by the caller's ``controller_overrides``."""
        return {**self.params.controller_defaults(), **(extra or {})}

    # --- hooks, in the order they run -------------------------------------------------------------
    def _configure(self) -> None:
        """Task state derived from the parameters, before the simulator is built (hook)."""

    def _init_objects(self, options: dict) -> None:
        """Place the task's objects at the start of an episode, before the settle (hook)."""

    def settle_target(self) -> Optional[np.ndarray]:
        """Where the settle moves the end-effector before t = 0 (m, world; None: stay)."""
        return None if self.SETTLE_TARGET is None else np.asarray(self.SETTLE_TARGET, dtype=float)

    def _settle(self) -> None:
        """The pre-episode settle (hook): level the tool and move it stiffly to :meth:`settle_target`
        for ``SETTLE_SECONDS``, turned by ``SETTLE_YAW``; the pose reached is home."""
        self.core.settle(self.SETTLE_SECONDS, target=self.settle_target(), yaw=self.SETTLE_YAW)

    def _begin_task_episode(self) -> None:
        """What follows the backend's reset and :meth:`_init_objects`: no external force, the settle, the
        clock at 0, the task's start."""
        self.core.apply_external_force(np.zeros(3))
        self._settle()
        self._t = 0.0
        self._episode_start()

    def _episode_start(self) -> None:
        """Task state at t = 0, after the settle (hook)."""

    def _law_action(self, action: np.ndarray) -> np.ndarray:
        """The action the law gets this policy step (hook; default: ``action`` itself)."""
        return action

    def _pre_step(self, action: np.ndarray) -> None:
        """Task logic at the start of a policy step, after the core took the action (hook)."""

    def _substep_hook(self) -> None:
        """Task logic every physics substep at time ``_t`` (hook), e.g. a reference or an external force."""

    # --- the vilc interface's defaults ------------------------------------------------------------
    def task_info(self) -> Dict[str, Any]:
        """Per-step info: the core's step info (recorded into the episode statistics)."""
        return self.core.record(self.core.step_info())

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation()

    def episode_metrics(self) -> Dict[str, float]:
        return self.core.episode_metrics()

    def terminated(self) -> bool:
        return False

    def _check_success(self) -> bool:
        return False
