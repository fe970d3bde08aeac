"""What every task shares on every backend: spec, cost weights, random generator, goal and
home pose, the flat observation, the cost, per-step info and episode statistics.

A backend's task core subclasses :class:`TaskCoreBase` and provides ``arm`` (an object with
the :class:`~vilc_tasks.controllers.laws.LawFacade` interface), the pre-episode settle and
the external push.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Dict, Optional

import numpy as np

from vilc_tasks.controllers.vic import action_to_stiffness, orientation_error
from vilc_tasks.specs.base import CostWeights, TaskSpec, impedance_cost

TABLE_TOP = 0.8  # m, height of the table surface in every task (world frame, both backends)


def level_orientation(R: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation with the tool z axis pointing straight down, heading of ``R`` turned by ``yaw`` (rad)."""
    z = np.array([0.0, 0.0, -1.0])
    x = R[:, 0] - np.dot(R[:, 0], z) * z
    x /= np.linalg.norm(x)
    c, s = np.cos(yaw), np.sin(yaw)
    x = c * x + s * np.cross([0.0, 0.0, 1.0], x)
    return np.column_stack([x, np.cross(z, x), z])


def law_overrides(spec: TaskSpec, controller: str, extra: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The arm law's config fields a task's spec implies for ``controller`` ("vic": adapted axes
    and stiffness bounds; "vic_force" / "hfmc": the gain bounds), with the reference set by the
    task, then ``extra``."""
    out: Dict[str, Any] = dict(reference="task")
    if controller == "vic":
        out.update(adapted_dofs=list(spec.adapted_dofs), stiffness_min=spec.k_min, stiffness_max=spec.k_max,
                   stiffness=list(spec.fixed_stiffness))
    elif controller == "vic_force":
        out.update(stiffness=list(spec.fixed_stiffness), gamma_p_bounds=list(spec.action_bounds[0]),
                   gamma_d_bounds=list(spec.action_bounds[1]))
    elif controller == "hfmc":
        out.update(k_lambda_bounds=list(spec.action_bounds[0]), d_lambda_bounds=list(spec.action_bounds[1]))
    out.update(extra or {})
    return out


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

    ``rng`` starts unseeded; :meth:`seed` replaces it, and a backend may derive it from its
    simulator's own seeded generator (robosuite: :meth:`TaskCore.follow_env_rng`).
    """

    def __init__(self, spec: TaskSpec, alpha_Q: Optional[float] = None, alpha_R: Optional[float] = None) -> None:
        self.spec = spec
        self.weights: CostWeights = spec.cost_weights(alpha_Q, alpha_R)
        self.rng = np.random.default_rng()
        self.push = np.zeros(3)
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
            "push": self.push.copy(),
            "orientation_error": float(np.linalg.norm(orientation_error(arm.goal_ori, st.rot))),
        }


FORCE_PROFILES = ("train", "sinusoid", "constant", "none")


class PushProfile:
    """External force profile of CartesianCompliance (N, world), the same on every backend.

    Args:
        profile: "train" (a force ~ U(-force_range, force_range) N per axis and a goal offset
            ~ U(-goal_range, goal_range) m per axis, resampled every ``resample_period`` s),
            "sinusoid" (``amplitude`` N sine at ``frequency`` Hz per axis, phases 0, 2pi/3,
            4pi/3, plus uniform noise +-``noise`` N drawn every agent step), "constant"
            (``force``) or "none".
    """

    def __init__(self, profile: str = "sinusoid", force: Any = (0.0, 0.0, 0.0), amplitude: float = 10.0,
                 frequency: float = 0.25, noise: float = 5.0, resample_period: float = 1.0,
                 force_range: float = 20.0, goal_range: float = 0.1) -> None:
        if profile not in FORCE_PROFILES:
            raise ValueError(f"force_profile must be one of {FORCE_PROFILES}, got {profile!r}")
        force = np.asarray(force, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ValueError(f"force must be three finite numbers (N), got {force!r}")
        self.profile = profile
        self.constant_force = force
        self.amplitude, self.frequency, self.noise = float(amplitude), float(frequency), float(noise)
        self.resample_period, self.force_range, self.goal_range = float(resample_period), float(force_range), float(goal_range)
        self.reset()

    def reset(self) -> None:
        self._next_resample = 0.0
        self._noise = np.zeros(3)
        self._train_force = np.zeros(3)

    def begin_step(self, rng: np.random.Generator) -> None:
        """Draw the per-agent-step noise of the sinusoid profile."""
        if self.profile == "sinusoid":
            self._noise = rng.uniform(-self.noise, self.noise, 3)

    def substep(self, t: float, core: TaskCoreBase) -> np.ndarray:
        """The force at time ``t`` (s); in "train" mode also resamples the core's goal (and the
        arm's reference) when due."""
        if self.profile == "train" and t >= self._next_resample:
            core.goal_pos = core.home_pos + core.rng.uniform(-self.goal_range, self.goal_range, 3)
            core.arm.set_reference(core.goal_pos)
            self._train_force = core.rng.uniform(-self.force_range, self.force_range, 3)
            self._next_resample += self.resample_period
        return self.force(t)

    def force(self, t: float) -> np.ndarray:
        """External force (N, world) of the profile at time t (s)."""
        if self.profile == "none":
            return np.zeros(3)
        if self.profile == "constant":
            return self.constant_force
        if self.profile == "train":
            return self._train_force
        phases = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t + phases) + self._noise
