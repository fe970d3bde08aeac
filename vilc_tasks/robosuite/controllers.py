"""robosuite glue for the VIC / VIC-force / HFMC controllers.

robosuite has no registry for new arm part-controller types, so a composite
controller ``VILC`` (registered with ``register_composite_controller``) builds
our arm parts and hands every other part (the gripper) to robosuite's own
factory. The control laws live in :mod:`vilc_tasks.controllers.laws`; this module
only reads the simulator (Jacobian, mass matrix, bias torques, wrist sensor)
and writes torques.
"""
from __future__ import annotations

from typing import Any, Dict

import mujoco
import numpy as np
from robosuite.controllers.composite.composite_controller import CompositeController, register_composite_controller
from robosuite.controllers.parts.controller import Controller
from robosuite.controllers.parts.controller_factory import controller_factory
from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController

from vilc_tasks.controllers import vic
from vilc_tasks.controllers.laws import ArmStateBase, LawFacade
from vilc_tasks.controllers.linalg import cross3, kernel
from vilc_tasks.controllers.registry import controller_for_law, law_types, make_law
from vilc_tasks.controllers.sensing import external_wrench

# Keys robosuite injects into every arm part config; they are not controller settings.
_ROBOSUITE_KEYS = {
    "type", "robot_name", "sim", "ref_name", "part_name", "naming_prefix", "eef_rot_offset", "ndim",
    "policy_freq", "lite_physics", "joint_indexes", "actuator_range", "load_urdf", "gripper",
}


class ArmState(ArmStateBase):
    """MuJoCo reads for one arm: site pose, Jacobian, mass matrix, bias torques and the wrist
    force/torque sensor (see :class:`~vilc_tasks.controllers.laws.ArmStateBase`)."""

    def __init__(self, ctrl: Controller, control_rate: float) -> None:
        self.sim = ctrl.sim
        self.m = ctrl.sim.model._model
        self.d = ctrl.sim.data._data
        self.qpos_index = np.asarray(ctrl.qpos_index)
        self.qvel_index = np.asarray(ctrl.qvel_index)
        self.site_id = self.m.site(ctrl.ref_name).id
        self._jacp = np.zeros((3, self.m.nv))
        self._jacr = np.zeros((3, self.m.nv))
        self._H_full = np.zeros((self.m.nv, self.m.nv))
        self._find_wrist_sensor(ctrl.ref_name)
        super().__init__(self.m.opt.timestep, control_rate)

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
        mujoco.mj_fullM(m, self._H_full, d.qM)
        self.J, self.H, self.Lambda, self.Jbar = _arm_model(self._jacp, self._jacr, self._H_full, self.qvel_index)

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

    @property
    def bias(self) -> np.ndarray:
        """Gravity + Coriolis joint torques (N m)."""
        return self.d.qfrc_bias[self.qvel_index]

    def external_wrench(self) -> np.ndarray:
        """Env-on-robot wrench at the end-effector site (N, N m; world), attachment weight removed."""
        m, d = self.m, self.d
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, self.ft_body, self._acc6, 0)
        return _site_wrench(d.sensordata, self.force_adr, self.torque_adr, d.site_xmat, d.site_xpos, self.ft_site,
                            self.site_id, d.subtree_com, self.ft_body, self._acc6, self.sub_mass, m.opt.gravity)


@kernel
def _arm_model(jacp: np.ndarray, jacr: np.ndarray, H_full: np.ndarray,
               index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arm's (J (6, n), H (n, n), Lambda, Jbar) from MuJoCo's site Jacobian (3, nv) x 2 and full
    inertia (nv, nv), over the arm's dofs ``index`` (:func:`vic.task_space_inertia`)."""
    n = index.shape[0]
    J = np.empty((n, 6)).T  # Fortran order, as robosuite's stacked Jacobian: the law's kernels compile alike
    H = np.empty((n, n))
    for j in range(n):
        for i in range(3):
            J[i, j] = jacp[i, index[j]]
            J[3 + i, j] = jacr[i, index[j]]
        for i in range(n):
            H[i, j] = H_full[index[i], index[j]]
    Lam, Jbar = vic.task_space_inertia(H, J)
    return J, H, Lam, Jbar


@kernel
def _site_wrench(sensordata: np.ndarray, force_adr: int, torque_adr: int, site_xmat: np.ndarray,
                 site_xpos: np.ndarray, ft_site: int, ee_site: int, subtree_com: np.ndarray, ft_body: int,
                 acc6: np.ndarray, mass: float, gravity: np.ndarray) -> np.ndarray:
    """:func:`~vilc_tasks.controllers.sensing.external_wrench` on MuJoCo's arrays, [force, torque] (6,):
    the wrist sensor's readings, the site's pose, the attachment's centre of mass and its linear
    acceleration ``acc6[3:]`` (``mj_objectAcceleration``, which carries the gravity offset: the
    world accelerates at -g); the rotational terms are left out: they made the estimate worse."""
    out = np.empty(6)
    force, torque = external_wrench(
        sensordata[force_adr: force_adr + 3], sensordata[torque_adr: torque_adr + 3],
        site_xmat[ft_site].reshape(3, 3), site_xpos[ft_site], mass, subtree_com[ft_body], acc6[3:] + gravity,
        site_xpos[ee_site], gravity,
    )
    out[:3] = force
    out[3:] = torque
    return out


@kernel
def apply_point_force(xfrc_applied: np.ndarray, xipos: np.ndarray, site_xpos: np.ndarray, body: int, site: int,
                      force: np.ndarray) -> None:
    """Write ``force`` (N, world) acting at site ``site`` into ``xfrc_applied`` of ``body``: the force
    and its torque about the body's centre of mass."""
    xfrc_applied[body, :3] = force
    xfrc_applied[body, 3:] = cross3(site_xpos[site] - xipos[body], force)


def _split_params(params: Dict[str, Any]) -> tuple[Dict[str, Any], Dict[str, Any]]:
    robosuite_params = {k: v for k, v in params.items() if k in _ROBOSUITE_KEYS}
    ours = {k: v for k, v in params.items() if k not in _ROBOSUITE_KEYS}
    return robosuite_params, ours


class _ArmPart(LawFacade, Controller):
    """A robosuite arm part around one backend-neutral law (:mod:`vilc_tasks.controllers.laws`):
    the simulator reads (:class:`ArmState`), the [-1, 1] action limits and the torques, held
    between control updates; readings, reference and gains through :class:`LawFacade`."""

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

    def reset_goal(self) -> None:
        """Hold the current pose with the configured initial gains; readings and held torques forgotten."""
        self.ctrl.hold(self.state.pos, self.state.rot)
        self.ctrl.reset_gains()
        self.state.reset_readings()
        self.torques = None

    def set_goal(self, action: np.ndarray) -> None:
        self.state.reset_peak()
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


class HFMCArm(_ArmPart):
    """Hybrid force/motion arm controller (type ``"HFMC"``, :class:`HFMCLaw`), see :class:`HFMCConfig`.

    Force along -z (the push into a surface below), motion on x, y, rx, ry, rz.
    Action: ``[pose increment (6, "delta" mode only), K_lambda, D_lambda]``, the gains
    normalised log-uniformly over their bounds.
    """


_UNSET = object()


class HeldSubstep:
    """The controllers' work on a physics substep between policy steps, without robosuite's
    per-substep bookkeeping (action checks, limit arrays, origin updates), for a robot whose
    enabled parts are our arm parts and robosuite's simple gripper parts (none interpolated).

    It writes what ``robot.control(action, policy_step=False)`` would write into ``data.ctrl``,
    bit for bit: an arm part runs its law (:meth:`_ArmPart.run_controller`: the wrench sensed
    every substep, the torques recomputed at the law's control rate and held between) and its
    torques are clipped to the actuators' range; a simple gripper's output depends only on its
    goal, so it is computed again only when the goal has been set since (robosuite's
    ``set_goal`` replaces the goal array) and ``data.ctrl`` keeps it otherwise.

    :meth:`build` returns None for any other robot; the env then keeps robosuite's own path.
    """

    def __init__(self, robot: Any, arms: list, grippers: list) -> None:
        self.ctrl = robot.sim.data.ctrl
        ranges = robot.sim.model.actuator_ctrlrange
        index = robot._ref_actuators_indexes_dict

        def entry(name: str, part: Any) -> tuple:
            idx = np.asarray(index[name], dtype=int)
            return part, idx, ranges[idx, 0].copy(), ranges[idx, 1].copy()

        self.arms = [entry(n, p) for n, p in arms]
        self.grippers = [entry(n, p) + (_UNSET,) for n, p in grippers]
        self._written: list = [None] * len(self.arms)

    @classmethod
    def build(cls, robot: Any) -> "HeldSubstep | None":
        composite = robot.composite_controller
        if type(composite) is not VILC:
            return None
        arms, grippers = [], []
        for name, part in composite.part_controllers.items():
            if not robot._enabled_parts.get(name, False):
                continue
            if isinstance(part, _ArmPart):
                arms.append((name, part))
            elif type(part) is SimpleGripController and part.interpolator is None:
                grippers.append((name, part))
            else:
                return None
        return cls(robot, arms, grippers)

    def __call__(self) -> None:
        ctrl = self.ctrl
        for i, (part, idx, lo, hi) in enumerate(self.arms):
            torques = part.run_controller()
            if torques is not self._written[i]:
                ctrl[idx] = np.clip(torques, lo, hi)
                self._written[i] = torques
        for j, (part, idx, lo, hi, goal) in enumerate(self.grippers):
            if part.goal_qvel is not goal:
                ctrl[idx] = np.clip(part.run_controller(), lo, hi)
                self.grippers[j] = (part, idx, lo, hi, part.goal_qvel)


def part_class(kind: str) -> type:
    """robosuite's arm part class of law type ``kind`` ("VIC", "VIC_FORCE", "HFMC"), as the
    controllers' table (:data:`~vilc_tasks.controllers.registry.CONTROLLERS`) declares it."""
    return controller_for_law(kind).robosuite_part_class()


@register_composite_controller
class VILC(CompositeController):
    """Composite controller: our arm parts (VIC, VIC_FORCE, HFMC), robosuite's factory for the rest."""

    name = "VILC"

    def _init_controllers(self) -> None:
        for part_name, params in self.part_controller_config.items():
            kind = params["type"]
            if part_name in self.arms and kind in law_types():
                self.part_controllers[part_name] = part_class(kind)(**params)
            else:
                self.part_controllers[part_name] = controller_factory(
                    part_name=part_name, controller_type=kind, controller_params=params
                )
