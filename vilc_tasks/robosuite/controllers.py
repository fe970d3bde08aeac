"""robosuite glue for the VIC / VIC-force / HFMC controllers.

robosuite has no registry for new arm part-controller types, so a composite
controller ``VILC`` (registered with ``register_composite_controller``) builds
our arm parts and hands every other part (the gripper) to robosuite's own
factory. The control laws live in :mod:`vilc_tasks.controllers.laws`; this module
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
from vilc_tasks.controllers.laws import make_law
from vilc_tasks.controllers.sensing import external_wrench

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


class _ArmPart(Controller):
    """A robosuite arm part around one backend-neutral law (:mod:`vilc_tasks.controllers.laws`):
    the simulator reads (:class:`ArmState`), the [-1, 1] action limits, the sensed wrench, the
    world-frame reference and the torques, held between control updates."""

    def __init__(self, **params: Any) -> None:
        rs, ours = _split_params(params)
        self.ctrl = make_law(params.get("type", "VIC"), ours)
        self.config = self.ctrl.config
        super().__init__(
            rs["sim"], rs["joint_indexes"], rs["actuator_range"], ref_name=rs["ref_name"],
            part_name=rs["part_name"], naming_prefix=rs["naming_prefix"], lite_physics=rs.get("lite_physics", True),
        )
        self.state = ArmState(self, self.config.control_rate)
        self.control_dim = self.ctrl.control_dim
        self.input_min, self.input_max = -1.0, 1.0
        self.reset_goal()

    @property
    def name(self) -> str:
        return self.ctrl.name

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

    @property
    def goal_pos(self) -> np.ndarray:
        return self.ctrl.goal_pos

    @property
    def goal_ori(self) -> np.ndarray:
        return self.ctrl.goal_ori

    @property
    def applied_stiffness(self) -> np.ndarray:
        return self.ctrl.applied_stiffness

    def set_reference(self, pos: np.ndarray, ori: Optional[np.ndarray] = None) -> None:
        """Set the world-frame pose reference (m, rotation matrix)."""
        self.ctrl.set_reference(pos, ori)

    def reset_goal(self) -> None:
        """Hold the current pose with the configured initial gains; readings and held torques forgotten."""
        self.ctrl.hold(self.state.pos, self.state.rot)
        self.ctrl.reset_gains()
        self.state.reset_readings()
        self.torques = None

    def set_goal(self, action: np.ndarray) -> None:
        self.state.peak_wrench = np.zeros(6)
        self.ctrl.command(self.ctrl.begin_action(action))

    def run_controller(self) -> np.ndarray:
        st = self.state
        if st.step() or self.torques is None:
            self.torques = self.clip_torques(self.ctrl.torque(st, self.initial_joint))
        super().run_controller()
        return self.torques  # held between control updates

    def update_initial_joints(self, initial_joints: np.ndarray) -> None:
        super().update_initial_joints(initial_joints)
        self.state.refresh_model()
        self.reset_goal()


class VICArm(_ArmPart):
    """Variable impedance arm controller, types ``"VIC"`` and ``"VIC_FORCE"`` (:class:`VICLaw`).

    ``"VIC"`` (:class:`VICConfig`): action ``[pose increment (6, "delta" mode only),
    normalised stiffness of the adapted axes]``; translational damping D = 2 sqrt(K M).

    ``"VIC_FORCE"`` (:class:`VICForceConfig`): force tracking along z with the adaptive
    law (SPEC 1.2) updating K_z and D_z at every control update; action ``[pose increment,
    gamma_P, gamma_D]`` with the gammas normalised log-uniformly over their bounds.
    The orientation impedance is fixed in both.
    """

    @property
    def force_mode(self) -> bool:
        return self.ctrl.force_mode

    @property
    def adapted(self) -> np.ndarray:
        return self.ctrl.adapted

    @property
    def k_min(self) -> np.ndarray:
        return self.ctrl.k_min

    @property
    def k_max(self) -> np.ndarray:
        return self.ctrl.k_max

    @property
    def stiffness(self) -> np.ndarray:
        """Commanded translational stiffness (N/m)."""
        return self.ctrl.stiffness

    @property
    def law(self) -> Any:
        """The adaptive law of the force-tracking mode."""
        return self.ctrl.law

    @property
    def tank(self) -> Any:
        return self.ctrl.tank

    def set_normalised_stiffness(self, a: np.ndarray) -> None:
        """Set the adapted axes' stiffness from a normalised action in [-1, 1]."""
        self.ctrl.set_normalised_stiffness(a)

    def set_stiffness(self, K: np.ndarray) -> None:
        """Set the full translational stiffness diagonal (N/m), clipped to the bounds."""
        self.ctrl.set_stiffness(K)


class HFMCArm(_ArmPart):
    """Hybrid force/motion arm controller (type ``"HFMC"``, :class:`HFMCLaw`), see :class:`HFMCConfig`.

    Force along -z (the push into a surface below), motion on x, y, rx, ry, rz.
    Action: ``[pose increment (6, "delta" mode only), K_lambda, D_lambda]``, the gains
    normalised log-uniformly over their bounds.
    """

    @property
    def hfmc(self) -> Any:
        return self.ctrl.hfmc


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
