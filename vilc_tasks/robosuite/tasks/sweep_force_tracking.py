"""SweepForceTracking: press a spherical tip on a compliant surface with 3 N, then sweep 5 cm."""
from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.utils.mjcf_utils import new_element

from vilc_tasks.controllers.vic import log_range_to_action
from vilc_tasks.robosuite.models import SpringSurfaceObject
from vilc_tasks.robosuite.scene import VilcTask, setup_task, table_model
from vilc_tasks.specs.base import force_tracking_cost
from vilc_tasks.specs.tasks import SPEC_VARIANTS

CONTROLLERS = tuple(SPEC_VARIANTS["SweepForceTracking"])
PARAM_MODES = ("episode", "step")
#: hand-set gamma_P of the adaptive law on this task (m^2 s): reaches 3 N in about 1.1 s on the
#: default surface (the controller's generic default, 3e-4, needs about 2.5 s)
SWEEP_GAMMA_P = 1.5e-4
#: contact of the tip with the plate: MuJoCo's default critically damped soft contact (time constant
#: 0.02 s), much stiffer than the spring; stiffer settings made the light plate chatter while sliding
TIP_SOLREF = (0.02, 1.0)


def steady_state_time(t: np.ndarray, f: np.ndarray, f_d: float, band: float) -> float:
    """First time after which ``|f - f_d| <= band`` holds to the end of the samples (s); inf if never."""
    outside = np.flatnonzero(np.abs(f - f_d) > band)
    if outside.size == 0:
        return float(t[0]) if t.size else float("inf")
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("inf")


class SweepForceTracking(VilcTask, ManipulationEnv):
    """**Task card - SweepForceTracking** (thesis ch. 9)

    **Overview**: the Panda carries a rod with a 15 mm spherical tip (``SweepTipGripper``)
    5 mm above a flat compliant surface. Phase 1 (0 - ``contact_time`` s): establish
    contact and reach the desired force f_d = 3 N along z. Phase 2: sweep 5 cm along +x
    (smooth cubic profile: 2 cm/s on average, 3 cm/s at most) while tracking f_d and holding
    y and the orientation; then hold.

    **Surface**: a plate on a vertical spring-damper (``SpringSurfaceObject``) of known
    stiffness ``surface_stiffness`` (N/m, default 1000) and damping ``surface_damping``
    (N s/m, default 5): the normal force is k * deflection + d * deflection rate. The tip
    touches it through a stiff, damped soft contact (a few N/mm, so the spring dominates)
    with Coulomb friction ``friction`` (0.1).

    **Controller** (``controller=``):
      - ``"vic_force"``: VIC with the adaptive law on z (SPEC 1.2); the z reference lies
        ``reference_depth`` (2 cm) below the resting surface; hand-set gains gamma_P = 1.5e-4 m^2 s,
        gamma_D = 5e-2 m^2/s; the action sets (gamma_P, gamma_D),
        log-uniformly over [1e-5, 1e-1] m^2 s x [1e-3, 1] m^2/s;
      - ``"hfmc"``: hybrid force/motion control (SPEC 1.3), told the surface stiffness; hand-set
        gains K_lambda = 100 1/s^2, D_lambda = 20 1/s;
        the action sets (K_lambda, D_lambda), log-uniformly over [1, 2000] 1/s^2 x [0.5, 200] 1/s.

    **Parameter mode** (``param_mode=``): ``"episode"`` holds the first action of the
    episode for its whole length (what PILCO-style agents learn); ``"step"`` applies
    every action.

    **Sensing**: Gaussian noise of variance ``force_noise_var`` (0.015 N^2, thesis) on each
    force component of the reading the controller and the observation see; metrics use
    the noise-free contact force.

    **Episode**: 5 s at 10 Hz (50 steps): 2 s contact, 2.5 s sweep (2 cm/s), 0.5 s hold.

    **Metrics** (info and episode summary): force MSE over the episode and per phase (N^2),
    time to steady state (s, |F - f_d| within ``steady_band`` = 0.3 N from then to the
    end of the episode), overshoot (N above f_d in phase 1), steady-state force variance (N^2, phase 1
    after steady state and phase 2), RMS motion tracking error in the plane (m, phase 2).
    """

    def __init__(
        self,
        robots: Any = "Panda",
        controller: str = "vic_force",
        param_mode: str = "episode",
        desired_force: float = 3.0,
        surface_stiffness: float = 1000.0,
        surface_damping: float = 5.0,
        friction: float = 0.1,
        force_noise_var: float = 0.015,
        approach_gap: float = 0.005,
        reference_depth: float = 0.02,
        contact_time: float = 2.0,
        sweep_length: float = 0.05,
        sweep_time: float = 2.5,
        steady_band: float = 0.3,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
        if param_mode not in PARAM_MODES:
            raise ValueError(f"param_mode must be one of {PARAM_MODES}, got {param_mode!r}")
        positive = dict(desired_force=desired_force, surface_stiffness=surface_stiffness,
                        contact_time=contact_time, sweep_time=sweep_time, steady_band=steady_band)
        non_negative = dict(surface_damping=surface_damping, friction=friction, force_noise_var=force_noise_var,
                            approach_gap=approach_gap, reference_depth=reference_depth, sweep_length=sweep_length)
        for name, v in positive.items():
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name, v in non_negative.items():
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        self.SPEC = SPEC_VARIANTS["SweepForceTracking"][controller]
        self.controller_name, self.param_mode = controller, param_mode
        self.desired_force = float(desired_force)
        self.surface_stiffness, self.surface_damping = float(surface_stiffness), float(surface_damping)
        self.friction, self.force_noise_std = float(friction), float(np.sqrt(force_noise_var))
        self.approach_gap, self.reference_depth = float(approach_gap), float(reference_depth)
        self.contact_time, self.sweep_length, self.sweep_time = float(contact_time), float(sweep_length), float(sweep_time)
        self.steady_band = float(steady_band)
        overrides: Dict[str, Any] = dict(desired_force=self.desired_force)
        if controller == "vic_force":
            overrides["gamma_p"] = SWEEP_GAMMA_P
        else:
            overrides["env_stiffness"] = self.surface_stiffness
        overrides.update(controller_overrides or {})
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=overrides, controller_configs=controller_configs,
            control_freq=control_freq, horizon=horizon, gripper_types="SweepTipGripper", controller=controller,
        ))

    # --- scene --------------------------------------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self.surface = SpringSurfaceObject("surface", self.surface_stiffness, self.surface_damping)
        self.model = table_model(self, [self.surface])
        tip = self.robots[0].gripper["right"].naming_prefix + "tip"
        self.model.contact.append(new_element(
            "pair", name="tip_surface", geom1=tip, geom2="surface_plate", condim="3",
            friction=f"{self.friction} {self.friction} 0.005 0.0001 0.0001",
            solref=f"{TIP_SOLREF[0]} {TIP_SOLREF[1]}",
        ))

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.surface_body = m.body_name2id(self.surface.root_body)
        self.press_qpos = m.get_joint_qpos_addr("surface_press")
        self.press_qvel = m.get_joint_qvel_addr("surface_press")
        pair = self.sim.model._model.pair("tip_surface")
        self.tip_radius = float(self.sim.model._model.geom_size[pair.geom1[0], 0])

    def surface_deflection(self) -> float:
        """How far the surface is pressed in (m, positive down)."""
        return -float(self.sim.data.qpos[self.press_qpos])

    def _place_surface(self) -> None:
        """Put the resting surface top ``approach_gap`` below the tip's lowest point."""
        tip = self.core.arm.state.pos
        top = tip[2] - self.tip_radius - self.approach_gap
        self.sim.model.body_pos[self.surface_body] = [tip[0] + 0.05, tip[1], top]
        self.sim.data.qpos[self.press_qpos] = 0.0
        self.sim.data.qvel[self.press_qvel] = 0.0
        self.surface_top = top
        self.sim.forward()

    def _reset_internal(self) -> None:
        super()._reset_internal()
        self._place_surface()
        arm, core = self.core.arm, self.core
        arm.reset_goal()
        arm.state.set_force_noise(self.force_noise_std, core.rng)
        self.start_pos = arm.state.pos.copy()
        core.home_pos = self.start_pos.copy()
        self._apply_params(self.default_action())
        self._params_fixed = False
        self._t = 0.0
        self._set_reference()
        self._log = {"t": [], "f": [], "phase": [], "err_xy": []}

    # --- actions ------------------------------------------------------------------------------
    def default_action(self) -> np.ndarray:
        """Normalised action of the controller's default gains (the hand-set parameters)."""
        cfg = self.core.arm.config
        values = (cfg.gamma_p, cfg.gamma_d) if self.controller_name == "vic_force" else (cfg.k_lambda, cfg.d_lambda)
        return log_range_to_action(np.array(values), self.SPEC.action_low, self.SPEC.action_high).astype(np.float32)

    def gains(self) -> np.ndarray:
        """Currently applied controller parameters ((gamma_P, gamma_D) or (K_lambda, D_lambda))."""
        arm = self.core.arm
        if self.controller_name == "vic_force":
            return np.array([arm.law.gamma_p, arm.law.gamma_d], dtype=float)
        return np.array([arm.hfmc.k_lambda, arm.hfmc.d_lambda], dtype=float)

    def _apply_params(self, a: np.ndarray) -> None:
        self.core.arm.set_goal(np.asarray(a, dtype=float))
        self.core.set_action(a)

    def phase(self, t: Optional[float] = None) -> int:
        """1 while establishing contact, 2 from the start of the sweep on."""
        return 1 if (self._t if t is None else t) < self.contact_time else 2

    def _set_reference(self) -> None:
        u = np.clip((self._t - self.contact_time) / self.sweep_time, 0.0, 1.0)
        s = u * u * (3.0 - 2.0 * u)  # smooth start and stop: no velocity step at the surface
        z_ref = self.surface_top + self.tip_radius - self.reference_depth
        goal = self.start_pos + np.array([s * self.sweep_length, 0.0, 0.0])
        goal[2] = z_ref
        self.core.goal_pos = goal
        self.core.arm.set_reference(goal)

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        if policy_step:
            self.core.arm.state.peak_wrench = np.zeros(6)
            if not self._params_fixed:
                self._apply_params(action[: self.SPEC.n_adapted])
                self._params_fixed = self.param_mode == "episode"
        self._set_reference()
        # the gains are set above and the pose reference here, so the robot's own goal update is skipped
        super()._pre_action(action, policy_step=False)
        self._t += self.model_timestep
        st = self.core.arm.state
        self._log["t"].append(self._t)
        self._log["f"].append(float(st.clean_wrench[2]))
        self._log["phase"].append(self.phase())
        self._log["err_xy"].append(float(np.linalg.norm(self.core.goal_pos[:2] - st.pos[:2])))

    # --- reward, observation, metrics ---------------------------------------------------------
    def contact_force(self) -> float:
        """Noise-free contact force along z (N, environment on robot: pressing down gives > 0)."""
        return float(self.core.arm.state.clean_wrench[2])

    def reward(self, action: Optional[np.ndarray] = None) -> float:
        st = self.core.arm.state
        f_err = float(st.last_wrench[2]) - self.desired_force
        return -float(force_tracking_cost(f_err, self.core.goal_pos[:2] - st.pos[:2], self.core.weights))

    def task_info(self) -> Dict[str, Any]:
        # the impedance statistics of the core do not apply: the force metrics come from the log
        info = self.core.step_info()
        arm = self.core.arm
        info.update(
            phase=self.phase(), f_contact=self.contact_force(), f_desired=self.desired_force,
            force_error=self.contact_force() - self.desired_force, gains=self.gains(),
        )
        if self.controller_name == "vic_force":
            info.update(stiffness_z=float(arm.law.K), damping_z=float(arm.law.D))
        return info

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation({"f_desired": [self.desired_force], "phase": [float(self.phase())]},
                                     action_values=self.gains())

    def episode_metrics(self) -> Dict[str, float]:
        t = np.asarray(self._log["t"])
        f = np.asarray(self._log["f"])
        ph = np.asarray(self._log["phase"])
        err = np.asarray(self._log["err_xy"])
        f_d = self.desired_force
        out: Dict[str, float] = {}
        if t.size == 0:
            return out
        sq = (f - f_d) ** 2
        out["force_mse"] = float(sq.mean())
        p1, p2 = ph == 1, ph == 2
        out["force_mse_phase1"] = float(sq[p1].mean()) if p1.any() else float("nan")
        out["force_mse_phase2"] = float(sq[p2].mean()) if p2.any() else float("nan")
        t_ss = steady_state_time(t, f, f_d, self.steady_band)
        out["time_to_steady_state_s"] = t_ss
        out["overshoot_n"] = float(max(0.0, f[p1].max() - f_d)) if p1.any() else 0.0
        steady = (t >= t_ss) | p2
        out["steady_state_variance"] = float(f[steady].var()) if steady.any() else float("nan")
        out["mean_force_n"] = float(f[steady].mean()) if steady.any() else float("nan")
        out["motion_rmse_m"] = float(np.sqrt((err[p2] ** 2).mean())) if p2.any() else float("nan")
        return out
