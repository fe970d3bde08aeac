"""Common interface of the stiffness tasks, for transfer between them (thesis ch. 11, Fig. 11.6
right, Table 11.2).

:class:`CommonStiffness` shows every stiffness task as the 3-axis task CartesianCompliance is:

- **action**: the normalised stiffness of x, y and z in [-1, 1]^3, mapped linearly onto
  [``k_min``, ``k_max``] (N/m, default 20-2000, CartesianCompliance's bounds). The entries of the
  axes the task adapts go to the task (re-mapped onto its own bounds when those differ); the
  entries of the axes it does not adapt are ignored: those axes keep the task's fixed stiffness.
- **observation**: ``eef_pos`` (m), ``eef_vel`` (m/s), ``f_ext`` (N), ``goal_pos`` (m) and
  ``stiffness`` (3, N/m: the task's applied stiffness on the adapted axes, its fixed stiffness
  on the others); the task's extra entries (object or cube positions, ...) are left out. This
  is CartesianCompliance's own layout, so an agent trained on CartesianCompliance, wrapped or
  not, acts unchanged on any wrapped stiffness task (FallingObject: z; Push: x, y;
  DrawerOpening: x).
- **reward**: the task's own reward, unchanged; :meth:`CommonStiffness.reward_fn` computes it
  from the wrapped observations and the 3-axis action, pure and batched (numpy or torch), and
  charges the stiffness of the adapted axes only, as the task does.

The wrapper carries the vilc env contract agents read (``obs_layout``, ``adapted_dofs``,
``action_low`` / ``action_high``, the stiffness <-> action maps, ``reward_fn``,
``fixed_stiffness``, ``weights``, ``control_dt``, ``episode_metrics``), and agents read the
contract off ``env.unwrapped``: the wrapper's ``unwrapped`` is therefore the wrapper itself; the
wrapped task is :attr:`CommonStiffness.task_env`.

Usage::

    env = CommonStiffness(gym.make("vilc/FallingObject-v0"))
    agent.train(CommonStiffness(gym.make("vilc/CartesianCompliance-v0")), budget, seed)
    agent.act(obs)   # runs unchanged on the FallingObject env
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.checks import finite_action
from vilc_tasks.contract import action_bounds
from vilc_tasks.controllers.config import AXES
from vilc_tasks.specs.base import TaskSpec, reward

__all__ = ["COMMON_SPEC", "CommonStiffness"]

#: layout of the common observation (CartesianCompliance's, 15 entries) and its default bounds
COMMON_SPEC = TaskSpec(name="CommonStiffness", adapted_dofs=AXES)
_COMMON_PARTS = ("eef_pos", "eef_vel", "f_ext", "goal_pos")


def _clip(x: Any, lo: float, hi: float) -> Any:
    return x.clip(lo, hi)  # numpy arrays and torch tensors alike


def _stack(parts: list) -> Any:
    """Stack along a new last axis, numpy or torch as the parts are."""
    if isinstance(parts[0], np.ndarray) or np.isscalar(parts[0]):
        return np.stack(parts, -1)
    import torch

    return torch.stack(parts, -1)


class CommonStiffness(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A stiffness task seen through the 3-axis stiffness action and the common observation.

    Args:
        env: a vilc stiffness task (``action_kind == "stiffness"``, linear action map, adapted
            axes among x, y, z), e.g. ``gym.make("vilc/Push-v0")`` on either backend.
        k_min, k_max: stiffness (N/m) at common action -1 / +1 on every axis. A task's adapted
            axis with other bounds gets the stiffness the common action names, clipped to its
            own bounds.

    Raises:
        ValueError: for a force-tracking task, a log action map, an adapted DoF that is not a
            translational axis, an env without the vilc contract, or bad bounds.
    """

    def __init__(self, env: gym.Env, k_min: float = COMMON_SPEC.k_min, k_max: float = COMMON_SPEC.k_max) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, k_min=k_min, k_max=k_max)
        gym.Wrapper.__init__(self, env)
        task = env.unwrapped
        name = type(task).__name__
        missing = [a for a in ("obs_layout", "adapted_dofs", "fixed_stiffness", "stiffness_to_action")
                   if not hasattr(task, a)] + ([] if action_bounds(task) is not None else ["action_low", "action_high"])
        if missing:
            raise ValueError(f"CommonStiffness needs a vilc stiffness task; {name} lacks {missing}")
        kind, mapping = getattr(task, "action_kind", "stiffness"), getattr(task, "action_map", "linear")
        if kind != "stiffness":
            raise ValueError(f"CommonStiffness wraps stiffness tasks; {name} has action_kind={kind!r} "
                             f"(its action sets {tuple(task.adapted_dofs)})")
        if mapping != "linear":
            raise ValueError(f"CommonStiffness needs the linear action map, {name} has action_map={mapping!r}")
        bad = [d for d in task.adapted_dofs if d not in AXES]
        if bad:
            raise ValueError(f"CommonStiffness maps the axes {AXES}; {name} adapts {tuple(task.adapted_dofs)}")
        lay = task.obs_layout
        absent = [p for p in _COMMON_PARTS + ("stiffness",) if p not in lay]
        if absent:
            raise ValueError(f"{name}'s observation lacks {absent} of the common observation")
        k_min, k_max = float(k_min), float(k_max)
        if not (np.isfinite(k_min) and np.isfinite(k_max) and 0 <= k_min < k_max):
            raise ValueError(f"need finite stiffness bounds 0 <= k_min < k_max (N/m), got k_min={k_min}, k_max={k_max}")
        fixed = np.asarray(task.fixed_stiffness, dtype=float).reshape(-1)
        if fixed.shape != (3,):
            raise ValueError(f"{name}.fixed_stiffness must hold the 3 axes' stiffness (N/m), got {fixed}")

        self._idx = [AXES.index(d) for d in task.adapted_dofs]
        self._held = [i for i in range(3) if i not in self._idx]
        self._task_lo, self._task_hi = (b.reshape(-1) for b in action_bounds(task))
        self._identity = bool(np.all(self._task_lo == k_min) and np.all(self._task_hi == k_max))
        self._k_min, self._k_max = k_min, k_max
        self._fixed = fixed
        self._src = {p: lay[p] for p in _COMMON_PARTS + ("stiffness",)}
        spec: Optional[TaskSpec] = getattr(task, "task_spec", None)
        # the task's reward needs only the common parts (which lead every vilc layout) and the
        # stiffness of its adapted axes
        self._reward_spec = TaskSpec(name=spec.name if spec else name, adapted_dofs=tuple(task.adapted_dofs),
                                     k_min=float(self._task_lo[0]), k_max=float(self._task_hi[0]))
        if spec is not None and (spec.k_min, spec.k_max) != (self._reward_spec.k_min, self._reward_spec.k_max):
            raise ValueError(f"{name}: stiffness bounds {spec.k_min}-{spec.k_max} of its spec differ from its "
                             f"action_low / action_high")
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (COMMON_SPEC.obs_dim,), np.float32)

    # --- the vilc env contract --------------------------------------------------------------------
    @property
    def unwrapped(self) -> "CommonStiffness":
        """This wrapper: agents read the vilc contract off ``env.unwrapped`` (the task: :attr:`task_env`)."""
        return self

    @property
    def task_env(self) -> gym.Env:
        """The wrapped task (its own contract: adapted axes, layout with extras)."""
        return self.env.unwrapped

    @property
    def task_adapted_dofs(self) -> Tuple[str, ...]:
        """The axes the wrapped task adapts; the others are held at :attr:`fixed_stiffness`."""
        return tuple(AXES[i] for i in self._idx)

    obs_layout = property(lambda self: COMMON_SPEC.obs_layout, doc="Observation part name -> slice (common layout).")
    adapted_dofs = property(lambda self: AXES, doc="The action's axes: always ('x', 'y', 'z').")
    action_kind = property(lambda self: "stiffness")
    action_map = property(lambda self: "linear")
    supports_adaptive_law = property(lambda self: False)
    action_low = property(lambda self: np.full(3, self._k_min), doc="Stiffness at action -1 per axis (N/m).")
    action_high = property(lambda self: np.full(3, self._k_max), doc="Stiffness at action +1 per axis (N/m).")
    fixed_stiffness = property(lambda self: self._fixed.copy(),
                               doc="The task's fixed stiffness of the 3 axes (N/m): that of the held axes.")

    @property
    def weights(self) -> Any:
        """The task's cost weights."""
        return self.task_env.weights

    @property
    def task_spec(self) -> TaskSpec:
        """A spec of the common interface: 3 adapted axes, the common layout and bounds."""
        return TaskSpec(name=f"CommonStiffness({self._reward_spec.name})", adapted_dofs=AXES, k_min=self._k_min,
                        k_max=self._k_max, fixed_stiffness=tuple(float(k) for k in self._fixed))

    @property
    def control_dt(self) -> float:
        return float(getattr(self.task_env, "control_dt", 0.1))

    def stiffness_to_action(self, K: Any) -> np.ndarray:
        """Normalised common action for stiffness K (N/m) of x, y, z, clipped to [-1, 1]."""
        K = np.asarray(K, dtype=float)
        return np.clip(2.0 * (K - self._k_min) / (self._k_max - self._k_min) - 1.0, -1.0, 1.0).astype(np.float32)

    def action_to_stiffness(self, a: Any) -> np.ndarray:
        """Stiffness (N/m) a common action names on x, y, z (before the held axes are fixed)."""
        a = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
        return self._k_min + 0.5 * (a + 1.0) * (self._k_max - self._k_min)

    def task_action(self, action: Any) -> Any:
        """The wrapped task's action for a common action (numpy or torch, batched over leading dims):
        the adapted axes' entries, re-mapped onto the task's bounds where those differ."""
        a = action[..., self._idx]
        if self._identity:
            return a
        K = self._k_min + 0.5 * (_clip(a, -1.0, 1.0) + 1.0) * (self._k_max - self._k_min)
        out = [2.0 * (K[..., j] - lo) / (hi - lo) - 1.0 for j, (lo, hi) in enumerate(zip(self._task_lo, self._task_hi))]
        return _clip(_stack(out), -1.0, 1.0)

    def reward_fn(self, obs: Any, action: Any, next_obs: Any) -> Any:
        """The task's reward from common observations and 3-axis actions, pure and batched."""
        return reward(obs, self.task_action(action), next_obs, self._reward_spec, self.weights)

    def episode_metrics(self) -> Dict[str, float]:
        """The task's episode metrics."""
        return self.task_env.episode_metrics()

    def checked_action(self, action: Any) -> np.ndarray:
        """``action`` as float64 clipped to [-1, 1]; ValueError for a wrong shape or NaN / inf."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,) (normalised stiffness of x, y, z), got {a.shape}")
        a = finite_action(a, 3, hint="actions are normalised stiffness of x, y, z in [-1, 1]")
        return np.clip(a, -1.0, 1.0)

    # --- gymnasium --------------------------------------------------------------------------------
    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The common observation of one task observation (float32, :data:`COMMON_SPEC` layout)."""
        obs = np.asarray(obs)
        out = np.empty(COMMON_SPEC.obs_dim, np.float32)
        lay = COMMON_SPEC.obs_layout
        for part in _COMMON_PARTS:
            out[lay[part]] = obs[self._src[part]]
        K = self._fixed.copy()
        K[self._idx] = obs[self._src["stiffness"]]
        out[lay["stiffness"]] = K
        return out

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def step(self, action: Any):
        a = self.checked_action(action)
        obs, r, terminated, truncated, info = self.env.step(self.task_action(a).astype(np.float32))
        return self.observation(obs), r, terminated, truncated, info
