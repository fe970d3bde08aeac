"""robosuite glue for the VIC / VIC-force / HFMC controllers.

robosuite has no registry for new arm part-controller types, so a composite
controller ``VILC`` (registered with ``register_composite_controller``) builds
our arm parts and hands every other part (the gripper) to robosuite's own
factory. The control math lives in :mod:`vilc_tasks.controllers`; this module
only reads the simulator (Jacobian, mass matrix, bias torques, wrist sensor)
and writes torques.
"""
from __future__ import annotations

from typing import Any, Dict, Optional

import mujoco
import numpy as np
from robosuite.controllers.composite.composite_controller import CompositeController, register_composite_controller
from robosuite.controllers.parts.controller import Controller
from robosuite.controllers.parts.controller_factory import controller_factory

from vilc_tasks.controllers import vic
from vilc_tasks.controllers.adaptive import AdaptiveLaw
from vilc_tasks.controllers.config import HFMCConfig, VICConfig, VICForceConfig
from vilc_tasks.controllers.hfmc import HFMC
from vilc_tasks.controllers.sensing import external_wrench
from vilc_tasks.controllers.tank import EnergyTank

# Motion-controlled task directions of HFMC: x, y, rx, ry, rz (z is force-controlled).
_HFMC_MOTION = np.array([0, 1, 3, 4, 5])

# Keys robosuite injects into every arm part config; they are not controller settings.
_ROBOSUITE_KEYS = {
    "type", "robot_name", "sim", "ref_name", "part_name", "naming_prefix", "eef_rot_offset", "ndim",
    "policy_freq", "lite_physics", "joint_indexes", "actuator_range", "load_urdf", "gripper",
}


class ArmState:
    """Simulator reads for one arm, shared by the part controllers (composition, not inheritance).

    The Jacobian, joint-space inertia H and task inertia Lambda are refreshed at
    the control rate (``due`` is True on those steps); the sensed wrench is read
    every simulation step.
    """

    def __init__(self, ctrl: Controller, control_rate: float) -> None:
        self.sim = ctrl.sim
        self.m = ctrl.sim.model._model
        self.d = ctrl.sim.data._data
        self.qpos_index = np.asarray(ctrl.qpos_index)
        self.qvel_index = np.asarray(ctrl.qvel_index)
        self.site_id = self.m.site(ctrl.ref_name).id
        sim_rate = 1.0 / self.m.opt.timestep
        self.refresh_every = max(1, int(round(sim_rate / control_rate)))
        self.period = self.refresh_every * self.m.opt.timestep  # control period (s)
        self._calls = 0
        self.due = True
        self._jacp = np.zeros((3, self.m.nv))
        self._jacr = np.zeros((3, self.m.nv))
        self._H_full = np.zeros((self.m.nv, self.m.nv))
        self._find_wrist_sensor(ctrl.ref_name)
        self.force_noise_std = 0.0
        self.noise_rng = np.random.default_rng()
        self.refresh_model()
        self.reset_readings()

    def set_force_noise(self, std: float, rng: Optional[np.random.Generator] = None) -> None:
        """Add zero-mean Gaussian noise of standard deviation ``std`` (N) to each sensed force
        component from now on (the controller and the observation see it; ``clean_wrench``
        keeps the noise-free value)."""
        if not (np.isfinite(std) and std >= 0):
            raise ValueError(f"force noise std must be >= 0 N, got {std}")
        self.force_noise_std = float(std)
        self.noise_rng = rng if rng is not None else np.random.default_rng()

    def reset_readings(self) -> None:
        """Forget the last wrench and its peak; the next step is a control update."""
        self._calls = 0
        self.last_wrench = np.zeros(6)
        self.clean_wrench = np.zeros(6)
        self.peak_wrench = np.zeros(6)  # largest-force wrench since the last action (impact spikes)

    def _find_wrist_sensor(self, ref_name: str) -> None:
        ft_name = ref_name.replace("grip_site", "ft_frame")
        try:
            ft_site = self.m.site(ft_name).id
        except KeyError:
            raise ValueError(f"end-effector {ref_name!r} has no wrist force/torque site {ft_name!r}") from None
        self.ft_site = ft_site
        self.force_adr = self.torque_adr = None
        for i in range(self.m.nsensor):
            if self.m.sensor_objid[i] != ft_site or self.m.sensor_objtype[i] != mujoco.mjtObj.mjOBJ_SITE:
                continue
            if self.m.sensor_type[i] == mujoco.mjtSensor.mjSENS_FORCE:
                self.force_adr = int(self.m.sensor_adr[i])
            elif self.m.sensor_type[i] == mujoco.mjtSensor.mjSENS_TORQUE:
                self.torque_adr = int(self.m.sensor_adr[i])
        if self.force_adr is None or self.torque_adr is None:
            raise ValueError(f"no force and torque sensors on site {ft_name!r}")
        self.ft_body = int(self.m.site_bodyid[ft_site])
        self.sub_mass = float(self.m.body_subtreemass[self.ft_body])
        self._acc6 = np.zeros(6)

    def refresh_model(self) -> None:
        m, d = self.m, self.d
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site_id)
        self.J = np.vstack([self._jacp[:, self.qvel_index], self._jacr[:, self.qvel_index]])
        mujoco.mj_fullM(m, self._H_full, d.qM)
        self.H = self._H_full[np.ix_(self.qvel_index, self.qvel_index)]
        self.Lambda, self.Jbar = vic.task_space_inertia(self.H, self.J)

    def step(self) -> bool:
        """Call once per simulation step: reads the wrench and, when a control update is due,
        refreshes the model. Returns whether the update is due."""
        self.due = self._calls % self.refresh_every == 0
        if self.due:
            self.refresh_model()
        self._calls += 1
        self.sense()
        return self.due

    @property
    def q(self) -> np.ndarray:
        return self.d.qpos[self.qpos_index]

    @property
    def qd(self) -> np.ndarray:
        return self.d.qvel[self.qvel_index]

    @property
    def pos(self) -> np.ndarray:
        return self.d.site_xpos[self.site_id].copy()

    @property
    def rot(self) -> np.ndarray:
        return self.d.site_xmat[self.site_id].reshape(3, 3).copy()

    def twist(self) -> np.ndarray:
        """End-effector twist [v (m/s), w (rad/s)], world frame."""
        return self.J @ self.qd

    @property
    def bias(self) -> np.ndarray:
        """Gravity + Coriolis joint torques (N m)."""
        return self.d.qfrc_bias[self.qvel_index]

    def sense(self) -> np.ndarray:
        """Read the external wrench (see :meth:`external_wrench`) and track its peak since the last action."""
        w = self.external_wrench()
        self.clean_wrench = w
        if self.force_noise_std > 0:
            w = w.copy()
            w[:3] += self.noise_rng.normal(0.0, self.force_noise_std, 3)
        self.last_wrench = w
        if w[:3] @ w[:3] > self.peak_wrench[:3] @ self.peak_wrench[:3]:
            self.peak_wrench = w
        return w

    def posture_torque(self, q0: np.ndarray, kp: float) -> np.ndarray | float:
        """Nullspace posture torque (N m)."""
        return vic.nullspace_torque(self.H, self.J, self.Jbar, q0, self.q, self.qd, kp) if kp > 0 else 0.0

    def external_wrench(self) -> np.ndarray:
        """Env-on-robot wrench at the end-effector site (N, N m; world), attachment weight removed."""
        m, d = self.m, self.d
        R = d.site_xmat[self.ft_site].reshape(3, 3)
        p_site = d.site_xpos[self.ft_site]
        com = d.subtree_com[self.ft_body]
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, self.ft_body, self._acc6, 0)
        # linear acceleration of the attachment (MuJoCo's accelerations carry the gravity offset: the
        # world accelerates at -g); the rotational terms are left out: they made the estimate worse
        a_com = self._acc6[3:] + m.opt.gravity
        force, torque = external_wrench(
            d.sensordata[self.force_adr : self.force_adr + 3],
            d.sensordata[self.torque_adr : self.torque_adr + 3],
            R, p_site, self.sub_mass, com, a_com, d.site_xpos[self.site_id], m.opt.gravity,
        )
        return np.concatenate([force, torque])


def _split_params(params: Dict[str, Any]) -> tuple[Dict[str, Any], Dict[str, Any]]:
    robosuite_params = {k: v for k, v in params.items() if k in _ROBOSUITE_KEYS}
    ours = {k: v for k, v in params.items() if k not in _ROBOSUITE_KEYS}
    return robosuite_params, ours


def _checked_action(action: np.ndarray, dim: int, name: str) -> np.ndarray:
    action = np.asarray(action, dtype=float)
    if action.shape != (dim,):
        raise ValueError(f"{name} action must have shape ({dim},), got {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ValueError(f"{name} action contains NaN or inf: {action}")
    return action


def _increment_pose(
    pos: np.ndarray, ori: np.ndarray, a: np.ndarray, delta_scale: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Apply a normalised world-frame pose increment [dx, dy, dz, drx, dry, drz] to a held reference."""
    a = np.clip(a, -1.0, 1.0)
    lin, ang = delta_scale
    return pos + lin * a[:3], _rotvec_to_mat(ang * a[3:6]) @ ori


def _rotvec_to_mat(rv: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.eye(3)
    k = rv / angle
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


class _ArmPart(Controller):
    """What our arm parts share: their config, the simulator reads (:class:`ArmState`), the
    [-1, 1] action limits, the sensed wrench, the world-frame reference and the start of an
    action (checks, peak reset, pose increment in "delta" mode)."""

    name_ = ""

    def __init__(self, config: Any, rs: Dict[str, Any], control_dim: int) -> None:
        self.config = config
        super().__init__(
            rs["sim"], rs["joint_indexes"], rs["actuator_range"], ref_name=rs["ref_name"],
            part_name=rs["part_name"], naming_prefix=rs["naming_prefix"], lite_physics=rs.get("lite_physics", True),
        )
        self.state = ArmState(self, config.control_rate)
        self.control_dim = config.pose_dim + control_dim
        self.input_min, self.input_max = -1.0, 1.0

    @property
    def name(self) -> str:
        return self.name_

    @property
    def control_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return -np.ones(self.control_dim), np.ones(self.control_dim)

    @property
    def last_wrench(self) -> np.ndarray:
        """Env-on-robot wrench (N, N m; world) sensed at the last simulation step."""
        return self.state.last_wrench

    @property
    def peak_wrench(self) -> np.ndarray:
        """Largest-force wrench sensed since the last action."""
        return self.state.peak_wrench

    def _hold_current_pose(self) -> None:
        """Reference = the current pose; readings and held torques forgotten."""
        self.goal_pos = self.state.pos
        self.goal_ori = self.state.rot
        self.state.reset_readings()
        self.torques = None

    def set_reference(self, pos: np.ndarray, ori: Optional[np.ndarray] = None) -> None:
        """Set the world-frame pose reference (m, rotation matrix)."""
        self.goal_pos = np.array(pos, dtype=float)
        if ori is not None:
            self.goal_ori = np.array(ori, dtype=float)

    def _begin_action(self, action: np.ndarray) -> np.ndarray:
        """Check an action, reset the peak wrench, apply its pose increment; returns the part
        after the pose increment."""
        action = _checked_action(action, self.control_dim, self.name_)
        self.state.peak_wrench = np.zeros(6)
        n_pose = self.config.pose_dim
        if n_pose:
            self.goal_pos, self.goal_ori = _increment_pose(self.goal_pos, self.goal_ori, action[:6],
                                                           self.config.delta_scale)
        return action[n_pose:]

    def update_initial_joints(self, initial_joints: np.ndarray) -> None:
        super().update_initial_joints(initial_joints)
        self.state.refresh_model()
        self.reset_goal()


class VICArm(_ArmPart):
    """Variable impedance arm controller, types ``"VIC"`` and ``"VIC_FORCE"``.

    ``"VIC"`` (:class:`VICConfig`): action ``[pose increment (6, "delta" mode only),
    normalised stiffness of the adapted axes]``; translational damping D = 2 sqrt(K M).

    ``"VIC_FORCE"`` (:class:`VICForceConfig`): force tracking along z with the adaptive
    law (SPEC 1.2) updating K_z and D_z every simulation step; action ``[pose increment,
    gamma_P, gamma_D]`` with the gammas normalised log-uniformly over their bounds.
    The orientation impedance is fixed in both.
    """

    name_ = "VIC"

    def __init__(self, **params: Any) -> None:
        rs, ours = _split_params(params)
        kind = params.get("type", "VIC")
        cfg: VICConfig = (VICForceConfig if kind == "VIC_FORCE" else VICConfig).from_dict(ours)
        self.force_mode = isinstance(cfg, VICForceConfig)
        self.adapted = np.array(cfg.adapted_index, dtype=int)
        super().__init__(cfg, rs, 2 if self.force_mode else len(self.adapted))
        self.k_min = np.array(cfg.stiffness_min)
        self.k_max = np.array(cfg.stiffness_max)
        self.mass6 = np.array([*cfg.mass, cfg.ori_inertia, cfg.ori_inertia, cfg.ori_inertia])
        self.tank = EnergyTank(cfg.tank) if cfg.tank is not None else None
        self.reset_goal()

    # --- robosuite part-controller interface -------------------------------------------------
    def reset_goal(self) -> None:
        """Hold the current pose with the configured initial stiffness."""
        self._hold_current_pose()
        self.stiffness = np.array(self.config.stiffness, dtype=float)
        self.applied_stiffness = self.stiffness.copy()
        if self.force_mode:
            cfg = self.config
            K0 = self.stiffness[2]
            D0 = float(np.clip(vic.critical_damping(K0, self.mass6[2]), *cfg.damping_bounds))
            self.law = AdaptiveLaw(K0, D0, cfg.gamma_p, cfg.gamma_d,
                                   (self.k_min[2], self.k_max[2]), cfg.damping_bounds)

    def set_goal(self, action: np.ndarray) -> None:
        rest = self._begin_action(action)
        if self.force_mode:
            cfg = self.config
            self.law.set_gammas(vic.action_to_log_range(rest[0], *cfg.gamma_p_bounds),
                                vic.action_to_log_range(rest[1], *cfg.gamma_d_bounds))
        else:
            self.set_normalised_stiffness(rest)

    def set_normalised_stiffness(self, a: np.ndarray) -> None:
        """Set the adapted axes' stiffness from a normalised action in [-1, 1]."""
        idx = self.adapted
        self.stiffness[idx] = vic.action_to_stiffness(np.asarray(a, dtype=float), self.k_min[idx], self.k_max[idx])

    def set_stiffness(self, K: np.ndarray) -> None:
        """Set the full translational stiffness diagonal (N/m), clipped to the bounds."""
        self.stiffness = np.clip(np.asarray(K, dtype=float), self.k_min, self.k_max)

    def run_controller(self) -> np.ndarray:
        st = self.state
        if not st.step() and self.torques is not None:
            super().run_controller()
            return self.torques  # held between control updates
        cfg = self.config
        pos, rot, twist = st.pos, st.rot, st.twist()
        pose_err = np.concatenate([self.goal_pos - pos, vic.orientation_error(self.goal_ori, rot)])
        wrench = st.last_wrench
        K_cmd = self.stiffness
        if self.tank is not None:
            # the tank is filled by the damping that acted, i.e. that of the last applied stiffness
            D_prev = vic.critical_damping(self.applied_stiffness, self.mass6[:3])
            K_cmd = self.tank.step(K_cmd, pose_err[:3], twist[:3], D_prev, st.period)
        self.applied_stiffness = K_cmd
        # force feedback only: orientation keeps a fixed-gain impedance without torque shaping
        f_robot = np.zeros(6)
        if cfg.fext_feedback:
            f_robot[:3] = -wrench[:3]
        if self.force_mode:
            # E = z - z_r, E_f = f_z - f_d in the robot-on-environment convention (pushing down: f_d < 0);
            # the law always uses the sensed force, with or without force feedback in the impedance
            K_z, D_z = self.law.step(-pose_err[2], twist[2], cfg.desired_force - wrench[2], st.period)
            self.stiffness[2] = K_cmd[2] = float(K_z)
        K6 = np.array([*K_cmd, cfg.ori_stiffness, cfg.ori_stiffness, cfg.ori_stiffness])
        D6 = vic.critical_damping(K6, self.mass6)
        if self.force_mode:
            D6[2] = float(D_z)
        alpha = vic.impedance_acceleration(pose_err, -twist, K6, D6, self.mass6, f_robot)
        f_c = vic.task_wrench(st.Lambda, alpha, f_robot)
        tau = st.J.T @ f_c + st.bias + st.posture_torque(self.initial_joint, cfg.nullspace_kp)
        self.torques = self.clip_torques(tau)
        super().run_controller()
        return self.torques

class HFMCArm(_ArmPart):
    """Hybrid force/motion arm controller (type ``"HFMC"``), see :class:`HFMCConfig`.

    Force along -z (the push into a surface below), motion on x, y, rx, ry, rz.
    Action: ``[pose increment (6, "delta" mode only), K_lambda, D_lambda]``, the gains
    normalised log-uniformly over their bounds.
    """

    name_ = "HFMC"

    def __init__(self, **params: Any) -> None:
        rs, ours = _split_params(params)
        cfg: HFMCConfig = HFMCConfig.from_dict(ours)
        super().__init__(cfg, rs, 2)
        self.hfmc = HFMC(cfg)
        self.reset_goal()

    def reset_goal(self) -> None:
        """Hold the current pose (z is force-controlled) with the force controller reset."""
        self._hold_current_pose()
        self.hfmc.reset()

    @property
    def applied_stiffness(self) -> np.ndarray:
        """Translational gains: the motion PD stiffness on x, y (1/s^2: HFMC shapes accelerations),
        0 on the force-controlled z."""
        k = self.config.motion_stiffness
        return np.array([k, k, 0.0])

    def set_goal(self, action: np.ndarray) -> None:
        rest, cfg = self._begin_action(action), self.config
        self.hfmc.set_force_gains(vic.action_to_log_range(rest[0], *cfg.k_lambda_bounds),
                                  vic.action_to_log_range(rest[1], *cfg.d_lambda_bounds))

    def run_controller(self) -> np.ndarray:
        st = self.state
        if not st.step() and self.torques is not None:
            super().run_controller()
            return self.torques  # held between control updates
        pos, rot, twist = st.pos, st.rot, st.twist()
        err6 = np.concatenate([self.goal_pos - pos, vic.orientation_error(self.goal_ori, rot)])
        wrench = st.last_wrench
        f_robot = np.zeros(6)
        f_robot[:3] = -wrench[:3]
        lam = self.hfmc.force_multiplier(f_robot)
        dlam = self.hfmc.force_rate(st.J, st.qd)
        m = _HFMC_MOTION
        alpha = self.hfmc.step(st.Lambda, err6[m], -twist[m], lam, dlam, st.period)
        f_c = vic.task_wrench(st.Lambda, alpha, f_robot)
        tau = st.J.T @ f_c + st.bias + st.posture_torque(self.initial_joint, self.config.nullspace_kp)
        self.torques = self.clip_torques(tau)
        super().run_controller()
        return self.torques


PART_CONTROLLERS: Dict[str, type] = {"VIC": VICArm, "VIC_FORCE": VICArm, "HFMC": HFMCArm}


@register_composite_controller
class VILC(CompositeController):
    """Composite controller: our arm parts (VIC, VIC_FORCE, HFMC), robosuite's factory for the rest."""

    name = "VILC"

    def _init_controllers(self) -> None:
        for part_name, params in self.part_controller_config.items():
            kind = params["type"]
            if part_name in self.arms and kind in PART_CONTROLLERS:
                self.part_controllers[part_name] = PART_CONTROLLERS[kind](**params)
            else:
                self.part_controllers[part_name] = controller_factory(
                    part_name=part_name, controller_type=kind, controller_params=params
                )
