"""Backend-neutral logic of SweepForceTracking: parameters, phase schedule, sweep reference,
the per-substep log and the force-tracking metrics.

Both backends (:class:`vilc_tasks.robosuite.tasks.SweepForceTracking`,
:class:`vilc_tasks.maniskill.tasks.sweep_force_tracking.SweepForceTracking`) mix in
:class:`SweepTaskMixin` and keep only the simulator reads and the scene building. No
simulator is imported here.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Dict, List, Optional

import numpy as np

from vilc_tasks.controllers.config import HFMCConfig, VICForceConfig
from vilc_tasks.controllers.registry import controller
from vilc_tasks.controllers.vic import log_range_to_action
from vilc_tasks.specs.base import TaskSpec, force_tracking_cost
from vilc_tasks.specs.registry import TaskParams

_VIC_FORCE, _HFMC = VICForceConfig(), HFMCConfig()

#: SweepForceTracking with the VIC force-tracking controller: the action sets the adaptive law's
#: gamma_P (m^2 s) and gamma_D (m^2/s), log-uniformly over the bounds of ``VICForceConfig``.
SWEEP_VIC_FORCE = TaskSpec(name="SweepForceTracking", adapted_dofs=("gamma_p", "gamma_d"),
                           fixed_stiffness=(1000.0, 1000.0, 50.0), horizon=50,
                           extras=(("f_desired", 1), ("phase", 1)), action_kind="force_gains",
                           action_bounds=(_VIC_FORCE.gamma_p_bounds, _VIC_FORCE.gamma_d_bounds), action_map="log")

#: SweepForceTracking with HFMC: the action sets the force PD gains K_lambda (1/s^2) and
#: D_lambda (1/s), log-uniformly over the bounds of ``HFMCConfig``.
SWEEP_HFMC = dataclasses.replace(SWEEP_VIC_FORCE, adapted_dofs=("k_lambda", "d_lambda"),
                                 action_bounds=(_HFMC.k_lambda_bounds, _HFMC.d_lambda_bounds))

#: controller -> spec, the default first
SWEEP_SPECS = {"vic_force": SWEEP_VIC_FORCE, "hfmc": SWEEP_HFMC}
#: the controllers the task runs: names of the controller table (``controller(name)`` checks each)
CONTROLLERS = tuple(controller(name).name for name in SWEEP_SPECS)
PARAM_MODES = ("episode", "step")
#: hand-set gamma_P of the adaptive law on this task (m^2 s): reaches 3 N in about 1.1 s on the
#: default surface (the controller's generic default, 3e-4, needs about 2.5 s)
SWEEP_GAMMA_P = 1.5e-4
#: entries of the per-substep log: time (s), noise-free contact force along z (N), phase (1 / 2),
#: in-plane motion error (m)
LOG_KEYS = ("t", "f", "phase", "err_xy")


def steady_state_time(t: np.ndarray, f: np.ndarray, f_d: float, band: float) -> float:
    """First time after which ``|f - f_d| <= band`` holds to the end of the samples (s); inf if never.

    Args:
        t: sample times (s), (n,).
        f: force samples (N), (n,).
        f_d: desired force (N).
        band: tolerance (N).
    """
    outside = np.flatnonzero(np.abs(f - f_d) > band)
    if outside.size == 0:
        return float(t[0]) if t.size else float("inf")
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("inf")


def phase_at(t: float, contact_time: float) -> int:
    """1 while establishing contact (``t`` < ``contact_time``, s), 2 from the start of the sweep on."""
    return 1 if t < contact_time else 2


def sweep_progress(t: float, contact_time: float, sweep_time: float) -> float:
    """Fraction of the sweep done at time ``t`` (s): 0 until ``contact_time``, then a smooth cubic
    (no velocity step at start and stop) reaching 1 after ``sweep_time`` (s)."""
    u = np.clip((t - contact_time) / sweep_time, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def sweep_reference(t: float, start_pos: np.ndarray, z_ref: float, sweep_length: float,
                    contact_time: float, sweep_time: float) -> np.ndarray:
    """End-effector reference (m, world) at time ``t`` (s): ``start_pos`` moved
    ``sweep_progress * sweep_length`` (m) along +x, at height ``z_ref`` (m)."""
    s = sweep_progress(t, contact_time, sweep_time)
    goal = start_pos + np.array([s * sweep_length, 0.0, 0.0])
    goal[2] = z_ref
    return goal


def new_log() -> Dict[str, List[float]]:
    """An empty per-substep log (entries ``LOG_KEYS``)."""
    return {k: [] for k in LOG_KEYS}


def force_tracking_metrics(t: np.ndarray, f: np.ndarray, phase: np.ndarray, err_xy: np.ndarray,
                           f_d: float, band: float) -> Dict[str, float]:
    """Episode metrics of force tracking from the logged arrays (empty dict for an empty log).

    Args:
        t: sample times (s), (n,).
        f: noise-free contact force along z (N), (n,).
        phase: phase of each sample (1 contact, 2 sweep), (n,).
        err_xy: in-plane motion error (m), (n,).
        f_d: desired force (N).
        band: steady-state tolerance on |f - f_d| (N).

    Returns:
        ``force_mse`` (all, ``_phase1``, ``_phase2``; N^2), ``time_to_steady_state_s`` (s),
        ``overshoot_n`` (N above f_d in phase 1), ``steady_state_variance`` (N^2, after steady
        state and in phase 2), ``mean_force_n`` (N, same samples), ``motion_rmse_m`` (m, phase 2);
        nan where a phase has no sample.
    """
    out: Dict[str, float] = {}
    if t.size == 0:
        return out
    sq = (f - f_d) ** 2
    out["force_mse"] = float(sq.mean())
    p1, p2 = phase == 1, phase == 2
    out["force_mse_phase1"] = float(sq[p1].mean()) if p1.any() else float("nan")
    out["force_mse_phase2"] = float(sq[p2].mean()) if p2.any() else float("nan")
    t_ss = steady_state_time(t, f, f_d, band)
    out["time_to_steady_state_s"] = t_ss
    out["overshoot_n"] = float(max(0.0, f[p1].max() - f_d)) if p1.any() else 0.0
    steady = (t >= t_ss) | p2
    out["steady_state_variance"] = float(f[steady].var()) if steady.any() else float("nan")
    out["mean_force_n"] = float(f[steady].mean()) if steady.any() else float("nan")
    out["motion_rmse_m"] = float(np.sqrt((err_xy[p2] ** 2).mean())) if p2.any() else float("nan")
    return out


@dataclass(frozen=True)
class SweepForceTrackingParams(TaskParams):
    """Parameters of SweepForceTracking (see the task cards)."""

    SPEC = SWEEP_VIC_FORCE
    VARIANTS = SWEEP_SPECS

    controller: str = "vic_force"
    """"vic_force" (VIC with the adaptive law on z) or "hfmc" (hybrid force/motion control)."""
    param_mode: str = "episode"
    """"episode" holds the first action's gains for the episode; "step" applies every action."""
    desired_force: float = 3.0
    """f_d along z (N), > 0."""
    surface_stiffness: float = 1000.0
    """the plate's spring (N/m), > 0."""
    surface_damping: float = 5.0
    """the plate's damper (N s/m), >= 0."""
    friction: float = 0.1
    """Coulomb friction of tip and plate, >= 0."""
    force_noise_var: float = 0.015
    """variance of the noise on each sensed force component (N^2), >= 0."""
    approach_gap: float = 0.005
    """gap between the tip and the resting plate at t = 0 (m), >= 0."""
    reference_depth: float = 0.02
    """the z reference below the resting surface (m), >= 0."""
    contact_time: float = 2.0
    """end of phase 1, start of the sweep (s), > 0."""
    sweep_length: float = 0.05
    """sweep along +x (m), >= 0."""
    sweep_time: float = 2.5
    """duration of the sweep (s), > 0."""
    steady_band: float = 0.3
    """steady-state tolerance on |F - f_d| (N), > 0."""

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.param_mode not in PARAM_MODES:
            raise ValueError(f"param_mode must be one of {PARAM_MODES}, got {self.param_mode!r}")
        self._normalise(**self._numbers(
            positive=("desired_force", "surface_stiffness", "contact_time", "sweep_time", "steady_band"),
            non_negative=("surface_damping", "friction", "force_noise_var", "approach_gap", "reference_depth",
                          "sweep_length")))

    def controller_defaults(self) -> Dict[str, Any]:
        """The desired force, and ``SWEEP_GAMMA_P`` (VIC-force) or the surface stiffness (HFMC)."""
        out: Dict[str, Any] = dict(desired_force=self.desired_force)
        if self.controller == "vic_force":
            out["gamma_p"] = SWEEP_GAMMA_P
        else:
            out["env_stiffness"] = self.surface_stiffness
        return out

    def attributes(self) -> Dict[str, Any]:
        """The fields plus ``controller_name`` and ``force_noise_std`` (N)."""
        return {**super().attributes(), "controller_name": self.controller,
                "force_noise_std": float(np.sqrt(self.force_noise_var))}


class SweepTaskMixin:
    """SweepForceTracking's methods over a few accessors; put it first in a task's bases.

    The task provides ``core`` (the backend's task core: ``arm`` with ``state``, ``law`` /
    ``hfmc``; ``goal_pos``, ``weights``, ``observation``, ``step_info``), ``_controller_config()``,
    ``_set_gains(a)``, ``surface_top``, ``tip_radius`` (m), the parameters' attributes and the
    episode time ``_t`` (s).
    """

    SPEC: TaskSpec
    core: Any
    _t: float
    _log: Dict[str, List[float]]
    _params_fixed: bool
    _held: np.ndarray
    start_pos: np.ndarray
    surface_top: float
    tip_radius: float

    def _configure(self) -> None:
        super()._configure()
        self._params_fixed = False
        self._held = np.zeros(self.SPEC.n_adapted)
        self._log = new_log()
        self.surface_top = 0.0
        self.start_pos = np.zeros(3)

    # --- actions --------------------------------------------------------------------------------
    def _controller_config(self) -> Any:
        """The force controller's config (``gamma_p``, ``gamma_d`` / ``k_lambda``, ``d_lambda``); backend read."""
        raise NotImplementedError

    def default_action(self) -> np.ndarray:
        """Normalised action of the controller's default gains (the hand-set parameters)."""
        values = self._controller_config().default_gains()
        return log_range_to_action(np.array(values), self.SPEC.action_low, self.SPEC.action_high).astype(np.float32)

    def gains(self) -> np.ndarray:
        """Currently applied controller parameters ((gamma_P m^2 s, gamma_D m^2/s) or
        (K_lambda 1/s^2, D_lambda 1/s))."""
        return np.asarray(self.core.arm.parameter_values(), dtype=float)

    def _set_gains(self, a: np.ndarray) -> None:
        """Give the controller the normalised gain action ``a``; backend write."""
        raise NotImplementedError

    def _apply_params(self, a: np.ndarray) -> None:
        """Apply the normalised gain action ``a`` to the controller and the core, and hold it."""
        a = np.asarray(a, dtype=float)
        self._set_gains(a)
        self.core.set_action(a)
        self._held = a.copy()

    def _begin_episode(self) -> None:
        """Episode start, once the arm holds its start pose above the placed surface: force
        noise from the core's rng, the start / home pose, the default gains (not yet held),
        ``_t`` = 0, the reference of t = 0 and an empty log."""
        arm, core = self.core.arm, self.core
        arm.state.set_force_noise(self.force_noise_std, core.rng)
        self.start_pos = arm.state.pos.copy()
        core.home_pos = self.start_pos.copy()
        self._apply_params(self.default_action())
        self._params_fixed = False
        self._t = 0.0
        self._set_reference(0.0)
        self._log = new_log()

    def _accept_params(self) -> bool:
        """Whether this policy step's action sets the gains: always in ``"step"`` mode, only the
        first time of the episode in ``"episode"`` mode (the gains are then held)."""
        if self._params_fixed:
            return False
        self._params_fixed = self.param_mode == "episode"
        return True

    # --- schedule -------------------------------------------------------------------------------
    def phase(self, t: Optional[float] = None) -> int:
        """1 while establishing contact, 2 from the start of the sweep on (``t`` in s; default now)."""
        return phase_at(self._t if t is None else t, self.contact_time)

    def _set_reference(self, t: Optional[float] = None) -> None:
        """Set the core's goal and the arm's reference to :func:`sweep_reference` at time ``t``
        (s; default now): ``reference_depth`` below the resting surface."""
        z_ref = self.surface_top + self.tip_radius - self.reference_depth
        goal = sweep_reference(self._t if t is None else t, self.start_pos, z_ref, self.sweep_length,
                               self.contact_time, self.sweep_time)
        self.core.goal_pos = goal
        self.core.arm.set_reference(goal)

    def _log_sample(self, t: float) -> None:
        """Append time ``t`` (s), the noise-free force (N), the phase and the in-plane error (m) to the log."""
        st = self.core.arm.state
        log = self._log
        log["t"].append(t)
        log["f"].append(float(st.clean_wrench[2]))
        log["phase"].append(self.phase(t))
        log["err_xy"].append(float(np.linalg.norm(self.core.goal_pos[:2] - st.pos[:2])))

    # --- reward, observation, metrics -----------------------------------------------------------
    def contact_force(self) -> float:
        """Noise-free contact force along z (N, environment on robot: pressing down gives > 0)."""
        return float(self.core.arm.state.clean_wrench[2])

    def reward(self, action: Optional[np.ndarray] = None) -> float:
        """-force_tracking_cost of the sensed force along z and the in-plane error."""
        st = self.core.arm.state
        f_err = float(st.last_wrench[2]) - self.desired_force
        return -float(force_tracking_cost(f_err, self.core.goal_pos[:2] - st.pos[:2], self.core.weights))

    def task_info(self) -> Dict[str, Any]:
        """The core's step info with phase, forces (N), force error (N), gains and, for VIC-force,
        the law's z stiffness (N/m) and damping (N s/m)."""
        # the impedance statistics of the core do not apply: the force metrics come from the log
        info = self.core.step_info()
        arm = self.core.arm
        info.update(
            phase=self.phase(), f_contact=self.contact_force(), f_desired=self.desired_force,
            force_error=self.contact_force() - self.desired_force, gains=self.gains(),
        )
        if arm.force_mode:
            info.update(stiffness_z=float(arm.adaptive_law.K), damping_z=float(arm.adaptive_law.D))
        return info

    def vilc_observation(self) -> np.ndarray:
        """The core's observation with ``f_desired`` (N), ``phase`` and the applied gains."""
        return self.core.observation({"f_desired": [self.desired_force], "phase": [float(self.phase())]},
                                     action_values=self.gains())

    def episode_metrics(self) -> Dict[str, float]:
        """:func:`force_tracking_metrics` of the episode's log."""
        log = self._log
        return force_tracking_metrics(np.asarray(log["t"]), np.asarray(log["f"]), np.asarray(log["phase"]),
                                      np.asarray(log["err_xy"]), self.desired_force, self.steady_band)
