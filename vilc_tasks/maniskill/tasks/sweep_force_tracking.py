"""SweepForceTracking on ManiSkill: press a spherical tip on a compliant surface with 3 N, then sweep 5 cm."""
from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.types import SceneConfig

from vilc_tasks.controllers.vic import log_range_to_action
from vilc_tasks.maniskill.agents import PandaSweepTip
from vilc_tasks.maniskill.scene import VilcManiSkillEnv
from vilc_tasks.specs.base import TaskSpec, force_tracking_cost
from vilc_tasks.specs.tasks import SPEC_VARIANTS, SWEEP_VIC_FORCE

CONTROLLERS = tuple(SPEC_VARIANTS["SweepForceTracking"])
PARAM_MODES = ("episode", "step")
#: hand-set gamma_P of the adaptive law on this task (m^2 s), as on robosuite
SWEEP_GAMMA_P = 1.5e-4
#: the spring-mounted plate (``spring_surface.xml``): half sizes (m), mass (kg), principal inertia
#: (kg m^2), joint range of the vertical slide (m, positive up), stand half sizes (visual only)
PLATE_HALF = (0.15, 0.15, 0.005)
PLATE_MASS = 0.2
PLATE_INERTIA = (0.0015, 0.0015, 0.003)
PRESS_RANGE = (-0.05, 0.01)
STAND_HALF = (0.16, 0.16, 0.04)
#: contact skin of the plate: a 10 g layer on a stiff, damped slide (N/m, N s/m; travel in m) in
#: place of MuJoCo's soft tip-plate contact (solref 0.02 s, critically damped: about 10 N/mm
#: statically, about 20 N s/m at impact); with a rigid PhysX contact the tip's impact on the
#: light plate gives a one-substep 5-9 N force spike (robosuite: about 2 N)
SKIN_MASS = 0.01
SKIN_DRIVE = (1.0e4, 20.0)
SKIN_RANGE = (-0.01, 0.01)
#: the slide joint frame: its x axis (PhysX's prismatic axis) along world z
_X_TO_Z = sapien.Pose(q=[np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0])
#: collision group-2 bit shared by the plate and the table: they never touch (on robosuite the
#: plate collides with the tip only)
_NO_TABLE_BIT = 27


def steady_state_time(t: np.ndarray, f: np.ndarray, f_d: float, band: float) -> float:
    """First time after which ``|f - f_d| <= band`` holds to the end of the samples (s); inf if never
    (the same definition as the robosuite task's)."""
    outside = np.flatnonzero(np.abs(f - f_d) > band)
    if outside.size == 0:
        return float(t[0]) if t.size else float("inf")
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("inf")


@register_env("VILC-SweepForceTracking-v1", max_episode_steps=SWEEP_VIC_FORCE.horizon)
class SweepForceTrackingEnv(VilcManiSkillEnv):
    """**Task card - SweepForceTracking** (thesis ch. 9; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.SweepForceTracking`): the
    Panda carries a rod with a 15 mm spherical tip (agent ``vilc_panda_sweep``) 5 mm above a flat
    compliant surface. Phase 1 (0 - ``contact_time`` s): establish contact and reach the desired
    force f_d = 3 N along z. Phase 2: sweep 5 cm along +x (smooth cubic profile: 2 cm/s on
    average, 3 cm/s at most) while tracking f_d and holding y and the orientation; then hold.

    **Surface**: a 0.3 x 0.3 x 0.01 m, 0.2 kg plate, gravity off (robosuite: ``gravcomp``), on
    a vertical prismatic joint of a fixed-base SAPIEN articulation; the joint drive (target 0 =
    rest height) is the spring-damper of stiffness ``surface_stiffness`` (N/m, default 1000) and
    damping ``surface_damping`` (N s/m, default 5): the normal force is k * deflection + d *
    deflection rate (``surface_deflection()`` is that joint's). The tip touches a 10 g contact
    skin on a stiff damped slide on the plate (1e4 N/m, 20 N s/m: MuJoCo's soft contact, about
    0.3 mm at 3 N; a rigid PhysX contact makes a 5-9 N one-substep spike at impact), which
    collides with the robot only (not the table); tip-skin Coulomb friction ``friction`` (0.1;
    both materials set to it, PhysX averages). The scene runs PhysX's PGS solver (TGS biases
    the contact velocities by about 0.6 mm/s, a 0.2 N offset of HFMC's force).

    **Controller** (``controller=``): ``"vic_force"`` (control mode ``vic_force``: VIC with the
    adaptive law on z, the z reference ``reference_depth`` (2 cm) below the resting surface;
    gamma_P = 1.5e-4 m^2 s, gamma_D = 5e-2 m^2/s; the action sets (gamma_P, gamma_D)
    log-uniformly over [1e-5, 1e-1] x [1e-3, 1]) or ``"hfmc"`` (control mode ``hfmc``, told the
    surface stiffness; K_lambda = 100 1/s^2, D_lambda = 20 1/s; the action sets them
    log-uniformly over [1, 2000] x [0.5, 200]). Registered as ``VILC-SweepForceTracking-v1``
    (VIC-force) and ``VILC-SweepForceTracking-HFMC-v1`` (``controller="hfmc"``).

    **Parameter mode** (``param_mode=``): ``"episode"`` holds the first action of the episode,
    ``"step"`` applies every action.

    **Sensing**: Gaussian noise of variance ``force_noise_var`` (0.015 N^2) on each sensed force
    component (controller and observation); metrics use the noise-free force.

    **Episode**: 5 s at 10 Hz (50 steps): 2 s contact, 2.5 s sweep, 0.5 s hold; physics at 500
    Hz. As on robosuite, the episode starts from the initial joints without the leveling settle.

    **Metrics**: ``force_mse`` (all, ``_phase1``, ``_phase2``; N^2), ``time_to_steady_state_s``
    (|F - f_d| within ``steady_band`` = 0.3 N from then on), ``overshoot_n``,
    ``steady_state_variance`` (N^2), ``mean_force_n``, ``motion_rmse_m`` (phase 2), from the
    per-substep log, as on robosuite. **Reward**: -force_tracking_cost. No success criterion.

    **Measured** (default gains, seeds 0 / 1; robosuite in brackets): phase-2 force MSE
    VIC-force 0.0031 / 0.0016 (0.0041 / 0.0022) N^2, HFMC 0.011 / 0.0074 (0.0017 / 0.0020) N^2
    (HFMC has no integral action: its ~0.05 N offset differs between the simulators); time to
    steady state 1.13 / 1.04 (1.13 / 1.01) s and 0.88 / 0.82 (0.75 / 0.72) s; about 120 env steps/s.
    """

    AGENT = PandaSweepTip
    CONTROLLER = "vic_force"
    SPEC: TaskSpec = SWEEP_VIC_FORCE

    def __init__(self, *args: Any, controller: str = "vic_force", param_mode: str = "episode",
                 desired_force: float = 3.0, surface_stiffness: float = 1000.0, surface_damping: float = 5.0,
                 friction: float = 0.1, force_noise_var: float = 0.015, approach_gap: float = 0.005,
                 reference_depth: float = 0.02, contact_time: float = 2.0, sweep_length: float = 0.05,
                 sweep_time: float = 2.5, steady_band: float = 0.3,
                 controller_overrides: Optional[Dict[str, Any]] = None, **kwargs: Any) -> None:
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
        self.CONTROLLER = controller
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
        self._params_fixed = False
        self._held = np.zeros(self.SPEC.n_adapted)
        self._log: Dict[str, list] = {"t": [], "f": [], "phase": [], "err_xy": []}
        self.surface_top = 0.0
        self.start_pos = np.zeros(3)
        super().__init__(*args, controller_overrides=overrides, **kwargs)

    def task_spec(self) -> TaskSpec:
        return self.SPEC

    # --- scene ----------------------------------------------------------------------------------
    def _scene_config(self) -> SceneConfig:
        # PGS: with TGS the velocities of the tip pressed on the plate carry a bias of about
        # +0.6 mm/s (position correction), which HFMC's force-rate estimate turns into a 0.2 N offset
        return SceneConfig(enable_tgs=False)

    def _load_objects(self, options: dict) -> None:
        mat = sapien.pysapien.physx.PhysxMaterial(self.friction, self.friction, 0.0)
        b = self.scene.create_articulation_builder()
        stand = b.create_link_builder()
        stand.set_name("surface_stand")
        stand.add_box_visual(pose=sapien.Pose(p=[0, 0, -0.05]), half_size=list(STAND_HALF),
                             material=sapien.render.RenderMaterial(base_color=[0.35, 0.35, 0.35, 1]))
        stand.set_mass_and_inertia(1.0, sapien.Pose(), [0.01, 0.01, 0.01])
        box = sapien.Pose(p=[0, 0, -PLATE_HALF[2]])
        plate = b.create_link_builder(stand)
        plate.set_name("surface_plate")
        plate.set_joint_name("surface_press")
        plate.set_joint_properties("prismatic", limits=[list(PRESS_RANGE)], pose_in_parent=_X_TO_Z,
                                   pose_in_child=_X_TO_Z)
        plate.add_box_visual(pose=box, half_size=list(PLATE_HALF),
                             material=sapien.render.RenderMaterial(base_color=[0.55, 0.7, 0.55, 1]))
        plate.set_mass_and_inertia(PLATE_MASS, box, list(PLATE_INERTIA))
        skin = b.create_link_builder(plate)
        skin.set_name("surface_skin")
        skin.set_joint_name("surface_skin")
        skin.set_joint_properties("prismatic", limits=[list(SKIN_RANGE)], pose_in_parent=_X_TO_Z,
                                  pose_in_child=_X_TO_Z)
        skin.add_box_collision(pose=box, half_size=list(PLATE_HALF), material=mat)
        skin.set_mass_and_inertia(SKIN_MASS, box, [SKIN_MASS * 1e-2] * 3)
        skin.collision_groups[2] |= 1 << _NO_TABLE_BIT
        b.initial_pose = sapien.Pose(p=[0.0, 0.0, 1.0])
        self.surface = b.build(name="spring_surface", fix_root_link=True)
        self.table.set_collision_group_bit(2, _NO_TABLE_BIT, 1)
        px = self.surface._objs[0]
        self._surface_px = px
        for link in px.get_links()[1:]:
            link.disable_gravity = True  # robosuite: gravcomp="1", the spring rests at 0
            link.linear_damping = 0.0
            link.angular_damping = 0.0
        press, contact = px.get_active_joints()
        for joint, k, d in ((press, self.surface_stiffness, self.surface_damping), (contact, *SKIN_DRIVE)):
            joint.set_drive_properties(k, d, mode="force")
            joint.set_drive_target(0.0)
            joint.set_friction(0.0)
            joint.set_armature(np.zeros(1, dtype=np.float32))
        # the tip's material: friction ``friction`` with the plate (PhysX averages the two)
        tip = self.agent.robot.links_map["vilc_sweep_tip"]._objs[0]
        shapes = tip.get_collision_shapes()
        for shape in shapes:
            shape.set_physical_material(mat)
        self.tip_radius = float(shapes[0].radius)

    def _init_objects(self, options: dict) -> None:
        self._surface_px.set_qpos(np.zeros(2, dtype=np.float32))
        self._surface_px.set_qvel(np.zeros(2, dtype=np.float32))

    def surface_deflection(self) -> float:
        """How far the surface is pressed in (m, positive down)."""
        return -float(self._surface_px.get_qpos()[0])

    def surface_rate(self) -> float:
        """Deflection rate (m/s, positive pressing in)."""
        return -float(self._surface_px.get_qvel()[0])

    def _place_surface(self) -> None:
        """Put the resting surface top ``approach_gap`` below the tip's lowest point."""
        tip = self.core.arm.state.pos
        top = tip[2] - self.tip_radius - self.approach_gap
        self._surface_px.set_root_pose(sapien.Pose(p=[tip[0] + 0.05, tip[1], top]))
        self._init_objects({})
        self.surface_top = float(top)

    def reset(self, seed: Any = None, options: Optional[dict] = None):
        # robosuite's task starts from the initial joints without the leveling settle: the
        # settle is replaced by holding the start pose (and, with HFMC, a settle would press down)
        self.core.settle = self._hold_start
        return super().reset(seed=seed, options=options)

    def _hold_start(self, seconds: float = 0.0, target: Any = None, yaw: float = 0.0) -> None:
        self.core.take_home()

    def _episode_start(self) -> None:
        arm, core = self.core.arm, self.core
        arm.reset()  # robosuite's reset_goal at the initial joints: hold the pose, initial gains
        self._place_surface()
        arm.state.set_force_noise(self.force_noise_std, core.rng)
        self.start_pos = arm.state.pos.copy()
        core.home_pos = self.start_pos.copy()
        self._apply_params(self.default_action())
        self._params_fixed = False
        self._set_reference(0.0)
        self._log = {"t": [], "f": [], "phase": [], "err_xy": []}

    # --- actions --------------------------------------------------------------------------------
    def default_action(self) -> np.ndarray:
        """Normalised action of the controller's default gains (the hand-set parameters)."""
        cfg = self.core.arm.ctrl.config
        values = (cfg.gamma_p, cfg.gamma_d) if self.controller_name == "vic_force" else (cfg.k_lambda, cfg.d_lambda)
        return log_range_to_action(np.array(values), self.SPEC.action_low, self.SPEC.action_high).astype(np.float32)

    def gains(self) -> np.ndarray:
        """Currently applied controller parameters ((gamma_P, gamma_D) or (K_lambda, D_lambda))."""
        arm = self.core.arm
        if self.controller_name == "vic_force":
            return np.array([arm.law.gamma_p, arm.law.gamma_d], dtype=float)
        return np.array([arm.hfmc.k_lambda, arm.hfmc.d_lambda], dtype=float)

    def _apply_params(self, a: np.ndarray) -> None:
        a = np.asarray(a, dtype=float)
        self.core.arm.set_action(a)
        self.core.set_action(a)
        self._held = a.copy()

    def step(self, action: Any):
        a = action.detach().cpu().numpy() if isinstance(action, torch.Tensor) else np.asarray(action, dtype=float)
        a = np.array(a, dtype=np.float32).reshape(-1)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a}")
        n = self.SPEC.n_adapted
        if self._params_fixed:
            a[:n] = self._held  # "episode" mode: the first action's gains stay
        else:
            self._held = a[:n].astype(float)
            self._params_fixed = self.param_mode == "episode"
        return super().step(a)

    def phase(self, t: Optional[float] = None) -> int:
        """1 while establishing contact, 2 from the start of the sweep on."""
        return 1 if (self._t if t is None else t) < self.contact_time else 2

    def _set_reference(self, t: float) -> None:
        u = np.clip((t - self.contact_time) / self.sweep_time, 0.0, 1.0)
        s = u * u * (3.0 - 2.0 * u)  # smooth start and stop: no velocity step at the surface
        z_ref = self.surface_top + self.tip_radius - self.reference_depth
        goal = self.start_pos + np.array([s * self.sweep_length, 0.0, 0.0])
        goal[2] = z_ref
        self.core.goal_pos = goal
        self.core.arm.set_reference(goal)

    def _substep_hook(self) -> None:
        # the controller has just sensed and acted with the reference of time _t; log as robosuite
        # does (time _t + dt), then set the reference of the next substep
        t = self._t + 1.0 / self.sim_freq
        st = self.core.arm.state
        log = self._log
        log["t"].append(t)
        log["f"].append(float(st.clean_wrench[2]))
        log["phase"].append(self.phase(t))
        log["err_xy"].append(float(np.linalg.norm(self.core.goal_pos[:2] - st.pos[:2])))
        self._set_reference(t)

    # --- reward, observation, metrics -----------------------------------------------------------
    def contact_force(self) -> float:
        """Noise-free contact force along z (N, environment on robot: pressing down gives > 0)."""
        return float(self.core.arm.state.clean_wrench[2])

    def reward(self) -> float:
        st = self.core.arm.state
        f_err = float(st.last_wrench[2]) - self.desired_force
        return -float(force_tracking_cost(f_err, self.core.goal_pos[:2] - st.pos[:2], self.core.weights))

    def compute_dense_reward(self, obs: Any, action: Any, info: dict) -> torch.Tensor:
        return torch.tensor([self.reward()], dtype=torch.float32)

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


register_env("VILC-SweepForceTracking-HFMC-v1", max_episode_steps=SWEEP_VIC_FORCE.horizon,
             controller="hfmc")(SweepForceTrackingEnv)
