"""1-D force regulation on a spring surface under the VIC force-tracking adaptive law.

A point mass (the end-effector along z) is held by the impedance
M a = K (z_r - z) - D v + F, with F the force the surface exerts on it, and
starts a few millimetres above a compliant surface (Kelvin-Voigt: stiffness
k_s, damping d_s). The reference z_r lies below the surface, so the mass
falls into contact and presses on it. At 100 Hz the adaptive law of
:mod:`vilc_tasks.controllers.adaptive` (thesis eq. 9.17-9.18) adapts K and D
from the noisy force reading to reach the desired push f_d = 3 N. The agent
chooses the law's parameters (gamma_P, gamma_D) every 0.1 s (or once per
episode). Phase 0 is contact establishment; at ``sweep_start`` phase 1 begins:
the mass sweeps 5 cm along x over a surface with a small height undulation.

It follows the vilc env contract of :mod:`vilc_tasks.envs` and the observation
layout of ``vilc/SweepForceTracking-v0`` with the "vic_force" controller, with two
differences: its phases are 0 (contact) and 1 (sweep), where the task reports 1 and
2, and its action maps linearly onto the gain bounds, where the task's map is
log-uniform (``action_map="log"``):

- observation: eef_pos (3, m), eef_vel (3, m/s), f_ext (3, N, the force the
  environment exerts on the robot, world frame: pressing down gives
  f_ext[2] > 0; with sensor noise), goal_pos (3, the impedance reference, m),
  force_gains (2, the current (gamma_P, gamma_D), m^2 s and m^2/s),
  f_desired (1, N), phase (1);
- action (2,) in [-1, 1], mapped linearly to [action_low, action_high],
  which hold the bounds of (gamma_P, gamma_D);
- reward -(f_ext_z - f_d)^2 on the next observation (:meth:`reward_fn`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.checks import finite_action
from vilc_tasks.controllers.adaptive import adaptive_update
from vilc_tasks.controllers.config import VICForceConfig
from vilc_tasks.controllers.vic import action_to_stiffness, critical_damping, stiffness_to_action

__all__ = ["ContactToyParams", "ForceContactToyEnv", "PARAM_MODES", "surface_force"]

PARAM_MODES = ("episode", "step")
OBS_SIZES: Tuple[Tuple[str, int], ...] = (
    ("eef_pos", 3), ("eef_vel", 3), ("f_ext", 3), ("goal_pos", 3),
    ("force_gains", 2), ("f_desired", 1), ("phase", 1),
)


def surface_force(depth: Any, velocity: Any, stiffness: float, damping: float) -> Any:
    """Upward force (N) of a Kelvin-Voigt surface on a body ``depth`` (m) below its top.

    The surface only pushes: zero out of contact (depth <= 0) and never negative
    (it does not hold on to a body that leaves faster than it relaxes).
    ``velocity`` is the body's vertical velocity (m/s, up positive).
    """
    push = stiffness * depth - damping * velocity
    return np.where(depth > 0.0, np.maximum(push, 0.0), 0.0)


@dataclass(frozen=True)
class ContactToyParams:
    """Physics and task parameters of :class:`ForceContactToyEnv`.

    Attributes:
        surface_stiffness: k_s (N/m).
        surface_damping: d_s (N s/m).
        mass: apparent mass M of the impedance (kg).
        desired_force: f_d, the push on the surface to track (N).
        force_noise_var: variance of the force reading's Gaussian noise (N^2).
        stiffness0: initial impedance stiffness K (N/m); D starts critically damped.
        stiffness_bounds: clip of the adapted K (N/m).
        damping_bounds: clip of the adapted D (N s/m).
        ref_depth: depth of the impedance reference below the surface top (m).
        gap: (min, max) initial height above the surface, uniform (m).
        gamma_p_bounds: action range of gamma_P (m^2 s), linear map.
        gamma_d_bounds: action range of gamma_D (m^2/s), linear map.
        horizon: episode length (agent steps).
        control_dt: agent decision period (s).
        control_rate: rate of the impedance + adaptive law loop (Hz).
        physics_rate: integration rate of the mass and surface (Hz).
        sweep_start: time at which the sweep phase begins (s).
        sweep_length: sweep distance along x (m), covered by the end of the episode.
        undulation: amplitude of the surface height variation seen while sweeping (m).
        undulation_period: its spatial period along x (m).
        steady_band: |F - f_d| band that counts as steady state (N).
        param_mode: "step" (the action sets the parameters every step) or
            "episode" (the first action of an episode is held for the episode).
    """

    surface_stiffness: float = 1000.0
    surface_damping: float = 5.0
    mass: float = 1.0
    desired_force: float = 3.0
    force_noise_var: float = 0.015
    stiffness0: float = 100.0
    stiffness_bounds: Tuple[float, float] = (20.0, 2000.0)
    damping_bounds: Tuple[float, float] = VICForceConfig.damping_bounds
    ref_depth: float = 0.02
    gap: Tuple[float, float] = (0.002, 0.004)
    gamma_p_bounds: Tuple[float, float] = (3e-5, 1e-3)
    gamma_d_bounds: Tuple[float, float] = (1e-3, 0.2)
    horizon: int = 30
    control_dt: float = 0.1
    control_rate: float = 100.0
    physics_rate: float = 500.0
    sweep_start: float = 1.5
    sweep_length: float = 0.05
    undulation: float = 2e-4
    undulation_period: float = 0.02
    steady_band: float = 0.15
    param_mode: str = "step"

    def __post_init__(self) -> None:
        if self.param_mode not in PARAM_MODES:
            raise ValueError(f"param_mode must be one of {list(PARAM_MODES)}, got {self.param_mode!r}")
        positive = ("surface_stiffness", "mass", "desired_force", "stiffness0", "ref_depth", "control_dt",
                    "control_rate", "physics_rate", "undulation_period", "steady_band")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("surface_damping", "force_noise_var", "sweep_start", "sweep_length", "undulation"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("stiffness_bounds", "damping_bounds", "gap", "gamma_p_bounds", "gamma_d_bounds"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi and math.isfinite(hi)) or (name.startswith("gamma") and not 0 < lo < hi):
                raise ValueError(f"{name} must satisfy 0 <= min <= max (gamma bounds 0 < min < max), got {(lo, hi)}")
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"horizon must be an int >= 1, got {self.horizon!r}")
        ticks = self.control_dt * self.control_rate
        sub = self.physics_rate / self.control_rate
        if abs(ticks - round(ticks)) > 1e-9 or abs(sub - round(sub)) > 1e-9 or round(sub) < 1:
            raise ValueError(
                f"control_dt * control_rate ({ticks}) and physics_rate / control_rate ({sub}) must be integers >= 1"
            )
        if not self.stiffness_bounds[0] <= self.stiffness0 <= self.stiffness_bounds[1]:
            raise ValueError(f"stiffness0={self.stiffness0} outside stiffness_bounds {self.stiffness_bounds} N/m")


class ForceContactToyEnv(gym.Env):
    """Point mass under the adaptive force-tracking VIC pressing on a spring surface (module docstring).

    Args:
        **params: fields of :class:`ContactToyParams`; an unknown name raises ValueError.

    Metrics (:meth:`episode_metrics`) use the true contact force at every 100 Hz
    controller tick (no sensor noise): ``force_mse`` (N^2), ``time_to_steady``
    (s; first time after which |F - f_d| stays within ``steady_band``, the
    episode duration if never), ``overshoot`` (max(F) - f_d, >= 0, N),
    ``steady_state_var`` (variance of F after steady state, N^2; NaN if never).
    """

    metadata: Dict[str, Any] = {"render_modes": []}
    adapted_dofs: Tuple[str, ...] = ("gamma_p", "gamma_d")
    action_kind = "force_gains"
    supports_adaptive_law = True

    def __init__(self, **params: Any) -> None:
        valid = [f.name for f in dataclasses.fields(ContactToyParams)]
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise ValueError(f"ForceContactToyEnv: unknown parameter(s) {unknown}; valid ones are {valid}")
        self.params = p = ContactToyParams(**params)
        self.param_mode = p.param_mode
        self.control_dt = p.control_dt
        self.horizon = p.horizon
        self.action_low = np.array([p.gamma_p_bounds[0], p.gamma_d_bounds[0]])
        self.action_high = np.array([p.gamma_p_bounds[1], p.gamma_d_bounds[1]])
        self.obs_layout: Dict[str, slice] = {}
        start = 0
        for name, size in OBS_SIZES:
            self.obs_layout[name] = slice(start, start + size)
            start += size
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (start,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._ticks = int(round(p.control_dt * p.control_rate))
        self._substeps = int(round(p.physics_rate / p.control_rate))
        self._needs_reset = True
        self._forces: List[float] = []

    # -- the vilc contract --------------------------------------------------------------
    def stiffness_to_action(self, params: np.ndarray) -> np.ndarray:
        """Normalised action for controller parameters (gamma_P, gamma_D)."""
        return stiffness_to_action(np.asarray(params, dtype=float), self.action_low,
                                   self.action_high).astype(np.float32)

    def action_to_stiffness(self, action: np.ndarray) -> np.ndarray:
        """Controller parameters (gamma_P m^2 s, gamma_D m^2/s) commanded by a normalised action."""
        return action_to_stiffness(np.asarray(action, dtype=float), self.action_low, self.action_high)

    def adaptive_law_action(self) -> np.ndarray:
        """The action of the default law parameters (VICForceConfig: gamma_P 3e-4, gamma_D 5e-2)."""
        defaults = VICForceConfig()
        return self.stiffness_to_action(np.array([defaults.gamma_p, defaults.gamma_d]))

    def reward_fn(self, obs: Any, action: Any, next_obs: Any) -> Any:
        """-(f_ext_z - f_d)^2 (N^2) on ``next_obs``; pure and batched (numpy or torch)."""
        lay = self.obs_layout
        err = next_obs[..., lay["f_ext"].start + 2] - next_obs[..., lay["f_desired"].start]
        return -err * err

    def episode_metrics(self) -> Dict[str, float]:
        """Force-tracking metrics of the episode so far (see the class docstring)."""
        p = self.params
        F = np.asarray(self._forces)
        if F.size == 0:
            return {"force_mse": float("nan"), "time_to_steady": float("nan"),
                    "overshoot": float("nan"), "steady_state_var": float("nan")}
        outside = np.nonzero(np.abs(F - p.desired_force) > p.steady_band)[0]
        first_steady = 0 if outside.size == 0 else int(outside[-1]) + 1
        steady = F[first_steady:]
        return {
            "force_mse": float(np.mean((F - p.desired_force) ** 2)),
            "time_to_steady": first_steady / p.control_rate,
            "overshoot": float(max(F.max() - p.desired_force, 0.0)),
            "steady_state_var": float(steady.var()) if steady.size > 1 else float("nan"),
        }

    # -- gymnasium ------------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        p = self.params
        self._z = float(self.np_random.uniform(*p.gap))  # height above the flat surface top (m)
        self._v = 0.0
        self._K = float(p.stiffness0)
        self._D = float(np.clip(critical_damping(p.stiffness0, p.mass), *p.damping_bounds))
        self._gains = self.action_to_stiffness(self.adaptive_law_action())
        self._held: Optional[np.ndarray] = None
        self._t = 0.0
        self._steps = 0
        self._forces = []
        self._f_read = self._read(self._true_force())
        self._needs_reset = False
        return self._observation(), {}

    def step(self, action: np.ndarray):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has ended or not started)")
        a = finite_action(action, self.action_space.shape, hint="actions are normalised (gamma_P, gamma_D) in [-1, 1]")
        a = np.clip(a, -1.0, 1.0)
        if self.param_mode == "step" or self._held is None:
            self._held = a
        self._gains = self.action_to_stiffness(self._held)
        obs = self._observation()
        for _ in range(self._ticks):
            self._control_tick()
        self._steps += 1
        next_obs = self._observation()
        r = float(self.reward_fn(obs.astype(np.float64), a, next_obs.astype(np.float64)))
        truncated = self._steps >= self.horizon
        info: Dict[str, Any] = {"force": self._forces[-1], "stiffness": self._K, "damping": self._D}
        if truncated:
            self._needs_reset = True
            info["episode_metrics"] = self.episode_metrics()
        return next_obs, r, False, truncated, info

    # -- physics ------------------------------------------------------------------------
    def _x_and_surface(self, t: float) -> Tuple[float, float, float]:
        """Sweep position x (m), velocity (m/s) and surface-top height (m) at time t (s)."""
        p = self.params
        duration = p.horizon * p.control_dt - p.sweep_start
        if t < p.sweep_start or duration <= 0 or p.sweep_length == 0:
            return 0.0, 0.0, 0.0
        speed = p.sweep_length / duration
        x = min(speed * (t - p.sweep_start), p.sweep_length)
        return x, speed, p.undulation * math.sin(2.0 * math.pi * x / p.undulation_period)

    def _true_force(self) -> float:
        p = self.params
        _, _, top = self._x_and_surface(self._t)
        return float(surface_force(top - self._z, self._v, p.surface_stiffness, p.surface_damping))

    def _read(self, force: float) -> float:
        return force + float(self.np_random.normal(0.0, math.sqrt(self.params.force_noise_var)))

    def _control_tick(self) -> None:
        """One 100 Hz tick: adapt K, D from the force reading, then integrate the physics."""
        p = self.params
        z_ref = -p.ref_depth
        # Adaptive law in the thesis's robot-on-environment convention: f_ext = -F, f_d = -F_d.
        e_f = -self._f_read + p.desired_force
        self._K, self._D = (float(v) for v in adaptive_update(
            self._K, self._D, self._z - z_ref, self._v, e_f, self._gains[0], self._gains[1],
            1.0 / p.control_rate, p.stiffness_bounds, p.damping_bounds))
        h = 1.0 / p.physics_rate
        for _ in range(self._substeps):
            force = self._true_force()
            acc = (self._K * (z_ref - self._z) - self._D * self._v + force) / p.mass
            self._v += h * acc
            self._z += h * self._v
            self._t += h
        force = self._true_force()
        self._forces.append(force)
        self._f_read = self._read(force)

    def _observation(self) -> np.ndarray:
        p = self.params
        x, vx, _ = self._x_and_surface(self._t)
        parts = {
            "eef_pos": [x, 0.0, self._z],
            "eef_vel": [vx, 0.0, self._v],
            "f_ext": [0.0, 0.0, self._f_read],
            "goal_pos": [x, 0.0, -p.ref_depth],
            "force_gains": self._gains,
            "f_desired": [p.desired_force],
            "phase": [1.0 if self._t >= p.sweep_start - 1e-9 else 0.0],
        }
        return np.concatenate([np.asarray(parts[name], dtype=np.float64) for name, _ in OBS_SIZES]).astype(np.float32)
