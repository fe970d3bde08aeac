"""Backend-neutral task definitions: stiffness bounds, observation layout, cost.

The impedance tasks' cost is thesis eq. 10.2 / 11.2,

    C(s, K) = ds^T Q ds + lambda(K)^T R lambda(K),   reward r = -C,

with ds = s_r - s over position (m) and velocity (m/s), lambda(K) the adapted
diagonal stiffness (N/m). Q is constant by default (``q_mode="constant"``); with
``q_mode="linear"`` it grows linearly with the position deviation, as the thesis
chooses for reference tracking (ch. 10.2 / 11.3: "Q_t a linear function of
||ds_t||, so that MPC penalises larger deviations more than small ones"):

    Q(ds) = Q (1 + q_growth ||ds_pos||),  q_growth = LINEAR_Q_SLOPE = 100 1/m,

i.e. Q doubles at 1 cm of deviation and is 11 Q at 10 cm. Why 1 cm: with the
tasks' default weights the position term of a 1 cm error, alpha_Q q_pos (0.01 m)^2
= 0.1, equals the compliance term of one axis at K_max = 2000 N/m, alpha_R r K_max^2
= 0.1 (alpha_R = 0.1): 1 cm is the deviation where the default cost starts to buy
stiffness. Deviations well below it are scored nearly as with constant Q, while the
large ones (the training mode's 10 cm goal offsets, a cube or drawer far from its
target) cost up to an order of magnitude more. ||ds_pos|| is the position part
only: adding m and m/s in one norm would make the slope unit-dependent.
:func:`reward` is a pure function of (obs, action, next_obs) that works on
numpy arrays and on batched torch tensors, so the environment and a planner
evaluate the same objective.

Force-tracking tasks (``action_kind="force_gains"``: the action sets the
parameters of a force controller instead of a stiffness) use
:func:`force_tracking_cost`, C = q_force (F - F_d)^2 + alpha_Q q_pos ||ds_xy||^2,
with F the contact force along z and ds_xy the in-plane motion error.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Dict, Mapping, Sequence, Tuple

import numpy as np

from vilc_tasks.controllers.config import AXES, ConfigError
from vilc_tasks.controllers.vic import (
    action_to_log_range,
    action_to_stiffness,
    log_range_to_action,
    stiffness_to_action,
)

Array = Any

ACTION_KINDS = ("stiffness", "force_gains")
ACTION_MAPS = ("linear", "log")
#: what the f_ext and goal_pos of an observation describe: the control step that just ended
#: (as sensed: every simulator task) or the coming one (announced: an option of the impedance toy)
F_EXT_TIMINGS = ("ended", "ahead")
#: how the tracking weight Q depends on the deviation: "constant" (default) or "linear"
Q_MODES = ("constant", "linear")
#: slope of ``q_mode="linear"`` (1/m): Q (1 + LINEAR_Q_SLOPE ||ds_pos||), Q doubles at 1 cm (module docstring)
LINEAR_Q_SLOPE = 100.0
#: height of the table surface in every task (m, world frame, both backends)
TABLE_TOP = 0.8


@dataclass(frozen=True)
class CostWeights:
    """Weights of the impedance cost.

    Attributes:
        q_pos: weight on position error per axis (1/m^2).
        q_vel: weight on velocity error per axis (s^2/m^2).
        r: weight on each adapted stiffness (1/(N/m)^2).
        q_growth: Q grows as Q (1 + q_growth ||ds_pos||) (1/m); 0 keeps Q constant
            (``q_mode="constant"``), :data:`LINEAR_Q_SLOPE` is ``q_mode="linear"``.
        q_force: weight on the squared contact-force error of force-tracking tasks (1/N^2).
        alpha_Q, alpha_R: scale factors trading accuracy (alpha_Q) against compliance (alpha_R);
            the thesis uses alpha_R = 0.1 ("compliant") and 0.01 ("stiff").
    """

    q_pos: float = 1.0e3
    q_vel: float = 1.0e2
    r: float = 2.5e-7
    q_growth: float = 0.0
    alpha_Q: float = 1.0
    alpha_R: float = 0.1
    q_force: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v) or v < 0:
                raise ConfigError(f"cost weight {f.name} must be finite and >= 0, got {v}")

    @property
    def q_mode(self) -> str:
        """``"constant"`` (q_growth = 0) or ``"linear"`` (Q grows with the deviation)."""
        return "linear" if self.q_growth > 0 else "constant"

    def with_q_mode(self, q_mode: str) -> "CostWeights":
        """These weights with Q constant (``"constant"``) or growing at :data:`LINEAR_Q_SLOPE` (``"linear"``)."""
        check_q_mode(q_mode)
        return dataclasses.replace(self, q_growth=LINEAR_Q_SLOPE if q_mode == "linear" else 0.0)


def check_q_mode(q_mode: Any) -> str:
    """``q_mode`` if it is one of :data:`Q_MODES`; ValueError naming the valid ones otherwise."""
    if not isinstance(q_mode, str) or q_mode not in Q_MODES:
        raise ConfigError(f"q_mode must be one of {Q_MODES} (tracking weight Q constant, or growing linearly "
                          f"with the deviation at {LINEAR_Q_SLOPE} 1/m), got {q_mode!r}")
    return q_mode


@dataclass(frozen=True)
class TaskSpec:
    """Static description of a task shared by every backend.

    Attributes:
        name: task name (the robosuite class name and the ``vilc/<name>-v0`` id).
        adapted_dofs: translational axes whose stiffness the agent sets.
        k_min, k_max: stiffness bounds of the adapted axes (N/m).
        fixed_stiffness: stiffness of all three axes before adaptation / of the non-adapted axes (N/m).
        horizon: episode length in agent steps.
        control_freq: agent decision rate (Hz).
        extras: extra observation entries (name, size) after the common ones.
        cost: default cost weights.
        action_kind: ``"stiffness"`` (the action sets K of ``adapted_dofs``) or ``"force_gains"``
            (it sets force-controller parameters named by ``adapted_dofs``, bounded by ``action_bounds``).
        action_bounds: for ``"force_gains"``, ``(low, high)`` of each parameter (its own units).
        action_map: how [-1, 1] maps onto the bounds: ``"linear"`` or ``"log"`` (log-uniform).
    """

    name: str
    adapted_dofs: Tuple[str, ...]
    k_min: float = 20.0
    k_max: float = 2000.0
    fixed_stiffness: Tuple[float, float, float] = (20.0, 20.0, 20.0)
    horizon: int = 100
    control_freq: float = 10.0
    extras: Tuple[Tuple[str, int], ...] = ()
    cost: CostWeights = field(default_factory=CostWeights)
    action_kind: str = "stiffness"
    action_bounds: Tuple[Tuple[float, float], ...] = ()
    action_map: str = "linear"

    def __post_init__(self) -> None:
        if self.action_kind not in ACTION_KINDS:
            raise ConfigError(f"action_kind must be one of {ACTION_KINDS}, got {self.action_kind!r}")
        if self.action_map not in ACTION_MAPS:
            raise ConfigError(f"action_map must be one of {ACTION_MAPS}, got {self.action_map!r}")
        if self.action_kind == "stiffness":
            bad = [d for d in self.adapted_dofs if d not in AXES]
            if bad or self.action_bounds:
                raise ConfigError(f"a stiffness task adapts axes from {AXES} with bounds k_min/k_max, "
                                  f"got adapted_dofs={self.adapted_dofs}, action_bounds={self.action_bounds}")
        elif len(self.action_bounds) != self.n_adapted or not all(0 < lo < hi for lo, hi in self.action_bounds):
            raise ConfigError(f"force_gains needs one (low, high) with 0 < low < high per parameter "
                              f"{self.adapted_dofs}, got {self.action_bounds}")

    @property
    def n_adapted(self) -> int:
        return len(self.adapted_dofs)

    @property
    def adapted_index(self) -> Tuple[int, ...]:
        """World-axis index of each adapted DoF (stiffness tasks only)."""
        return tuple(AXES.index(a) for a in self.adapted_dofs)

    @property
    def action_key(self) -> str:
        """Observation entry holding the currently applied action values (N/m or gains)."""
        return "stiffness" if self.action_kind == "stiffness" else "force_gains"

    @property
    def action_low(self) -> np.ndarray:
        """Values at action -1, one per adapted entry (N/m for stiffness)."""
        if self.action_kind == "stiffness":
            return np.full(self.n_adapted, self.k_min)
        return np.array([lo for lo, _ in self.action_bounds])

    @property
    def action_high(self) -> np.ndarray:
        """Values at action +1, one per adapted entry."""
        if self.action_kind == "stiffness":
            return np.full(self.n_adapted, self.k_max)
        return np.array([hi for _, hi in self.action_bounds])

    @cached_property
    def obs_layout(self) -> Dict[str, slice]:
        """Name -> slice of the flat observation vector."""
        sizes = [("eef_pos", 3), ("eef_vel", 3), ("f_ext", 3), ("goal_pos", 3), (self.action_key, self.n_adapted)]
        sizes += list(self.extras)
        layout, i = {}, 0
        for name, n in sizes:
            layout[name] = slice(i, i + n)
            i += n
        return layout

    @cached_property
    def obs_dim(self) -> int:
        return max(s.stop for s in self.obs_layout.values())

    def cost_weights(self, alpha_Q: float | None = None, alpha_R: float | None = None,
                     q_mode: str | None = None) -> CostWeights:
        """The spec's cost weights with ``alpha_Q`` / ``alpha_R`` replaced (None: kept) and Q
        ``q_mode`` (None: the spec's, constant for every built-in task; see :data:`Q_MODES`).
        A force-tracking task scores the force error, not a deviation-weighted Q: ``"linear"``
        is refused there."""
        changes = {}
        if alpha_Q is not None:
            changes["alpha_Q"] = float(alpha_Q)
        if alpha_R is not None:
            changes["alpha_R"] = float(alpha_R)
        weights = dataclasses.replace(self.cost, **changes)
        if q_mode is None:
            return weights
        check_q_mode(q_mode)
        if q_mode == "linear" and self.action_kind == "force_gains":
            raise ConfigError(f"{self.name}: q_mode='linear' applies to the impedance cost of the stiffness "
                              f"tasks; this force-tracking task's cost (force error) supports only 'constant'")
        return weights.with_q_mode(q_mode)


def action_to_values(action: Array, low: Array, high: Array, mapping: str = "linear") -> Array:
    """Map a normalised action in [-1, 1] to values in [low, high], linearly or log-uniformly."""
    if mapping == "log":
        return action_to_log_range(np.asarray(action, dtype=float), np.asarray(low), np.asarray(high))
    return action_to_stiffness(np.asarray(action, dtype=float), low, high)


def values_to_action(values: Array, low: Array, high: Array, mapping: str = "linear") -> np.ndarray:
    """Inverse of :func:`action_to_values` (numpy), clipped to [-1, 1]."""
    if mapping == "log":
        return log_range_to_action(values, low, high)
    return stiffness_to_action(np.asarray(values, dtype=float), low, high)


def _sum_last(x: Array) -> Array:
    return x.sum(-1)


def impedance_cost(pos_err: Array, vel_err: Array, K: Array, w: CostWeights) -> Array:
    """Cost C = ds^T Q ds + K^T R K (thesis eq. 10.2 / 11.2), batched over leading dims.

    Q is ``w.alpha_Q`` diag(q_pos, q_vel) times (1 + ``w.q_growth`` ||pos_err||): constant for
    ``q_growth`` = 0, linear in the deviation otherwise (module docstring).

    Args:
        pos_err: s_r - s position part (m), (..., 3).
        vel_err: velocity error (m/s), (..., 3).
        K: adapted stiffness (N/m), (..., n).
        w: cost weights.
    """
    sq = pos_err * pos_err
    growth = 1.0 + w.q_growth * _sum_last(sq) ** 0.5
    track = w.alpha_Q * growth * (w.q_pos * _sum_last(sq) + w.q_vel * _sum_last(vel_err * vel_err))
    return track + w.alpha_R * w.r * _sum_last(K * K)


def force_tracking_cost(force_err: Array, pos_err_xy: Array, w: CostWeights) -> Array:
    """Cost C = q_force (F - F_d)^2 + alpha_Q q_pos ||ds_xy||^2, batched over leading dims.

    Args:
        force_err: F - F_d along the force axis (N), (...,).
        pos_err_xy: in-plane motion error s_r - s (m), (..., 2).
        w: cost weights.
    """
    return w.q_force * force_err * force_err + w.alpha_Q * w.q_pos * _sum_last(pos_err_xy * pos_err_xy)


def reward(obs: Array, action: Array, next_obs: Array, spec: TaskSpec, w: CostWeights) -> Array:
    """Reward r = -C for a transition, pure and batched (numpy or torch).

    Position and velocity errors come from ``next_obs`` (goal minus end-effector,
    zero reference velocity); the stiffness is the one the action commands.
    Force-tracking tasks score ``next_obs``'s contact force ``f_ext[z]`` against its
    ``f_desired`` entry and the in-plane error to ``goal_pos``.
    """
    lay = spec.obs_layout
    if spec.action_kind == "force_gains":
        err_xy = next_obs[..., lay["goal_pos"]][..., :2] - next_obs[..., lay["eef_pos"]][..., :2]
        f_err = next_obs[..., lay["f_ext"]][..., 2] - next_obs[..., lay["f_desired"]][..., 0]
        return -force_tracking_cost(f_err, err_xy, w)
    pos_err = next_obs[..., lay["goal_pos"]] - next_obs[..., lay["eef_pos"]]
    vel_err = -next_obs[..., lay["eef_vel"]]
    K = action_to_stiffness(action, spec.k_min, spec.k_max)
    return -impedance_cost(pos_err, vel_err, K, w)


def check_kwargs(name: str, given: Mapping[str, Any], valid: Sequence[str]) -> None:
    """Raise TypeError naming unknown keyword arguments and listing the valid ones."""
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise TypeError(f"{name}: unknown keyword argument(s) {unknown}; valid ones are {sorted(valid)}")
