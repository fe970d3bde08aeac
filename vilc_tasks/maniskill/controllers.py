"""ManiSkill glue for the VIC / VIC-force / HFMC control laws: a torque-level ``BaseController``.

The laws are the backend-neutral objects of :mod:`vilc_tasks.controllers.laws`, the same
ones the robosuite arm parts run. This module reads SAPIEN (CPU backend only): joint state,
SAPIEN's pinocchio model for the end-effector Jacobian and the mass matrix,
``compute_passive_force`` for gravity + Coriolis, and the hand's incoming joint force for
the external wrench; it writes joint torques with ``set_qf`` at every control update (PhysX
keeps applying them over the substeps in between; the joint drives are switched off). The
arithmetic runs in numba kernels.

External wrench estimate (``f_ext``, env-on-robot, world frame, the attachment's weight and
linear inertial force removed, as on robosuite): the incoming joint force of the sensor link
(``panda_hand``) is the wrench its parent exerts on the hand subtree (hand, TCP, fingers or
tool, anything rigidly attached); Newton-Euler on that subtree with its centre-of-mass
acceleration (finite difference of its links' velocities between substeps) gives the
environment's share. It sees friction and costs about 7 us per substep; contact sums would
miss friction (PhysX reports normal impulses only).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import torch
from gymnasium import spaces
from mani_skill.agents.controllers.base_controller import BaseController, ControllerConfig

from vilc_tasks.controllers.laws import ArmStateBase, LawFacade, Snapshot, optional_entry, optional_value
from vilc_tasks.controllers.linalg import kernel, mm, mv
from vilc_tasks.controllers.registry import make_law
from vilc_tasks.controllers.sensing import GRAVITY, external_wrench
from vilc_tasks.controllers.vic import task_space_inertia
from vilc_tasks.maniskill.state import from_tensors, to_tensors

#: Franka Emika Panda joint torque limits (N m), joints 1-7
PANDA_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


#: links lighter than this (kg; SAPIEN gives empty links 1e-6 kg) are left out of the wrench estimate
_MIN_LINK_MASS = 1e-4


class SapienArmState(ArmStateBase):
    """SAPIEN reads for one arm on the CPU backend (see :class:`ArmStateBase`).

    Args:
        articulation: the robot (ManiSkill ``Articulation``, one sub-scene).
        joint_index: active-joint indices of the arm joints, in order.
        ee_link: name of the end-effector link (the controlled point), e.g. ``"panda_hand_tcp"``.
        sensor_link: link whose incoming joint force is the wrist reading, e.g. ``"panda_hand"``.
        sim_dt: physics step (s). control_rate: control-update rate (Hz).
    """

    def __init__(self, articulation: Any, joint_index: Sequence[int], ee_link: str, sensor_link: str,
                 sim_dt: float, control_rate: float) -> None:
        self.px = articulation._objs[0]
        self.idx = np.asarray(joint_index, dtype=int)
        self.sim_dt = float(sim_dt)
        for name in (ee_link, sensor_link):
            if name not in articulation.links_map:
                raise ValueError(f"link {name!r} not in the robot; its links are {sorted(articulation.links_map)}")
        self.ee = articulation.links_map[ee_link]._objs[0]
        self.ee_index = self.ee.index
        self.sensor = articulation.links_map[sensor_link]._objs[0]
        self.sensor_index = self.sensor.index
        self.subtree = [link for link in _subtree(self.px.get_links(), self.sensor) if link.mass > _MIN_LINK_MASS]
        self.sub_masses = np.array([link.mass for link in self.subtree])
        self.sub_mass = float(self.sub_masses.sum())
        self._com_local = np.array([link.cmass_local_pose.p for link in self.subtree], dtype=float)
        jc = self.sensor.joint.get_pose_in_child()  # the incoming joint's frame on the sensor link
        self._R_jc, self._p_jc = quat_matrix(jc.q), np.asarray(jc.p, dtype=float)
        self._torque = np.zeros(3)
        #: whether the next control update also estimates the torque (:meth:`external_wrench`)
        self.torque_due = True
        self.pin = articulation.create_pinocchio_model()
        self._prev_vel: Optional[np.ndarray] = None
        #: the incoming joint force of a restored snapshot, read instead of PhysX's (whose
        #: joint forces come from the last physics step simulated, not the restored one)
        self._restored_force: Optional[np.ndarray] = None
        self._restored_vel: Optional[np.ndarray] = None
        super().__init__(sim_dt, control_rate)

    # --- ArmReads ------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.px.get_qpos()[self.idx].astype(float)

    @property
    def qd(self) -> np.ndarray:
        return self.px.get_qvel()[self.idx].astype(float)

    @property
    def pos(self) -> np.ndarray:
        return np.asarray(self.ee.entity_pose.p, dtype=float)

    @property
    def rot(self) -> np.ndarray:
        return quat_matrix(self.ee.entity_pose.q)

    @property
    def bias(self) -> np.ndarray:
        """Gravity + Coriolis joint torques (N m) of the arm joints, at the last model refresh."""
        return self.passive[self.idx]

    def refresh_model(self) -> None:
        self.passive = self.px.compute_passive_force(True, True).astype(float)  # every active joint
        qpos = self.px.get_qpos().astype(float)
        self.J, self.H, self.Lambda, self.Jbar = _arm_model(
            self.pin.compute_single_link_local_jacobian(qpos, self.ee_index),
            self.pin.compute_generalized_mass_matrix(qpos), self.idx, self.ee.entity_pose.q)

    #: the model of the last control update (what the law and the observation's twist use)
    _MODEL = ("passive", "J", "H", "Lambda", "Jbar")

    def snapshot(self) -> Snapshot:
        """The base readings plus the model of the last control update and the wrench
        estimator's state (previous link velocities, last torque, whether the torque is due)."""
        snap = super().snapshot()
        for name in self._MODEL:
            snap[name] = np.array(getattr(self, name), dtype=float)
        snap["torque"] = np.array(self._torque, dtype=float)
        snap["torque_due"] = np.array(float(self.torque_due))
        snap["stale"] = np.array(float(self._stale))
        snap["prev_vel_set"], snap["prev_vel"] = optional_entry(self._prev_vel, (len(self.subtree), 3))
        restored = self._restored_force is not None
        snap["joint_force"] = np.array(self._restored_force if restored else
                                       self.px.get_link_incoming_joint_forces()[self.sensor_index], dtype=float)
        snap["link_vel"] = np.array(self._restored_vel if restored else self._link_velocities(), dtype=float)
        return snap

    def restore(self, snap: Snapshot) -> None:
        super().restore(snap)
        for name in self._MODEL:
            setattr(self, name, np.array(snap[name], dtype=float).reshape(np.shape(getattr(self, name))))
        self._torque = np.array(snap["torque"], dtype=float).reshape(3)
        self.torque_due = bool(float(snap["torque_due"]) > 0.5)
        self._stale = bool(float(snap["stale"]) > 0.5)
        self._prev_vel = optional_value(snap["prev_vel_set"], snap["prev_vel"], (len(self.subtree), 3))
        self._restored_force = np.array(snap["joint_force"], dtype=np.float32).reshape(6)
        self._restored_vel = np.array(snap["link_vel"], dtype=float).reshape(len(self.subtree), 3)

    def _link_velocities(self) -> np.ndarray:
        return np.array([link.linear_velocity for link in self.subtree], dtype=float)

    def reset_readings(self) -> None:
        super().reset_readings()
        self._prev_vel = None
        self._stale = True  # the joint forces still come from the physics step before the reset

    def external_wrench(self) -> np.ndarray:
        """Env-on-robot wrench at the end-effector (N, N m; world), attachment weight and linear
        inertial force removed (Newton-Euler on the sensor link's subtree). The force is read
        every substep. The torque (not used by the laws) is estimated at control updates while
        ``torque_due``: :class:`VILCController` asks for it at the last update of each control
        step, so an observation reads the same torque as with one estimate per update."""
        if self._stale:
            self._stale = False
            return np.zeros(6)
        if self._restored_force is not None:  # PhysX's readings of the snapshotted step (see restore)
            F, vel = self._restored_force, self._restored_vel
            self._restored_force = self._restored_vel = None
        else:
            F = self.px.get_link_incoming_joint_forces()[self.sensor_index]
            vel = self._link_velocities()
        hand = self.sensor.entity_pose
        prev = vel if self._prev_vel is None else self._prev_vel  # first reading: no acceleration
        self._prev_vel = vel
        wrench, a_com = _subtree_force(F, hand.q, self._R_jc, vel, prev, self.sub_masses, self.sim_dt, self._torque)
        if self.due and self.torque_due:
            poses = [link.entity_pose for link in self.subtree]
            self._torque = wrench[3:] = _subtree_torque(
                F, wrench[:3], a_com, hand.p, hand.q, self._R_jc, self._p_jc, self.sub_masses,
                np.array([p.p for p in poses]), np.array([p.q for p in poses]), self._com_local, self.ee.entity_pose.p)
        return wrench


@kernel
def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z), SAPIEN's order."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@kernel
def _arm_model(J_local: np.ndarray, H_full: np.ndarray, idx: np.ndarray, ee_quat: np.ndarray):
    """World-frame Jacobian (6, n) of the arm joints ``idx`` from pinocchio's local one (rows
    [v; w] in the link frame), their mass matrix (n, n), and the task inertia and J-bar."""
    R = quat_matrix(ee_quat)
    n = idx.shape[0]
    J = np.zeros((6, n))
    H = np.empty((n, n))
    for j in range(n):
        c = idx[j]
        for r in range(3):
            for k in range(3):
                J[r, j] += R[r, k] * J_local[k, c]
                J[3 + r, j] += R[r, k] * J_local[3 + k, c]
        for i in range(n):
            H[i, j] = H_full[idx[i], c]
    Lam, Jbar = task_space_inertia(H, J)
    return J, H, Lam, Jbar


@kernel
def _subtree_force(F, q_hand, R_jc, vel, prev_vel, masses, dt, torque):
    """Env-on-robot wrench [force (N), ``torque``] (world) on the sensor link's subtree and the
    subtree's centre-of-mass acceleration (m/s^2), from the link's incoming joint force F
    ([force; torque] in the joint frame, ``R_jc`` on the link; hand orientation ``q_hand``) and
    the links' centre-of-mass velocities now and one step ``dt`` earlier (see
    :meth:`SapienArmState.external_wrench`)."""
    m = masses.sum()
    a_com = np.zeros(3)
    for i in range(masses.shape[0]):
        a_com += masses[i] * (vel[i] - prev_vel[i])
    a_com /= dt * m
    wrench = np.empty(6)
    wrench[:3] = m * (a_com - GRAVITY) - mv(mm(quat_matrix(q_hand), R_jc), F[:3])
    wrench[3:] = torque
    return wrench, a_com


@kernel
def _subtree_torque(F, force, a_com, p_hand, q_hand, R_jc, p_jc, masses, link_pos, link_quat, com_local, p_ref):
    """Torque (N m, world, about ``p_ref``) of the wrench of :func:`_subtree_force`; link_pos,
    link_quat, com_local: the subtree links' poses and local centres of mass."""
    m = masses.sum()
    com = np.zeros(3)
    for i in range(masses.shape[0]):
        com += masses[i] * (link_pos[i] + mv(quat_matrix(link_quat[i]), com_local[i]))
    R_hand = quat_matrix(q_hand)
    p_joint = p_hand + mv(R_hand, p_jc)
    _, torque = external_wrench(F[:3].astype(np.float64), F[3:].astype(np.float64), mm(R_hand, R_jc), p_joint, m,
                                com / m, a_com, p_ref.astype(np.float64), GRAVITY)
    return torque


def _subtree(links: List[Any], root: Any) -> List[Any]:
    """``root`` and every link below it."""
    out = [root]
    for link in links:
        p = link
        while p.joint is not None and p.joint.parent_link is not None:
            p = p.joint.parent_link
            if p is root:
                out.append(link)
                break
    return out


class VILCController(LawFacade, BaseController):
    """Our control laws as a ManiSkill control mode (:class:`VILCControllerConfig`).

    Action: ``[pose increment (6, "delta" reference), law parameters]`` normalised in [-1, 1]
    (the law's :attr:`control_dim`); a NaN or inf entry raises ``ValueError``. CPU backend,
    one env per scene.
    """

    config: "VILCControllerConfig"
    sets_target_qpos = False
    sets_target_qvel = False

    def __init__(self, config: "VILCControllerConfig", articulation: Any, control_freq: int,
                 sim_freq: Optional[int] = None, scene: Any = None) -> None:
        self.ctrl = make_law(config.law, dict(config.settings))
        super().__init__(config, articulation, control_freq, sim_freq=sim_freq, scene=scene)
        if self.scene.num_envs != 1 or self.scene.gpu_sim_enabled:
            raise ValueError("the VILC control modes run on ManiSkill's CPU backend with num_envs=1 "
                             "(pinocchio dynamics are CPU-only); use several processes for parallel rollouts")
        self.px = articulation._objs[0]
        sim_dt = 1.0 / (self._sim_steps * control_freq)
        self.state = SapienArmState(articulation, self.active_joint_indices.cpu().numpy(), config.ee_link,
                                    config.sensor_link, sim_dt, self.ctrl.config.control_rate)
        n = len(self.joints)
        self.torque_limits = np.broadcast_to(np.asarray(config.torque_limits, dtype=float), (n,)).copy()
        self.q0 = self.state.q
        self.torques: Optional[np.ndarray] = None
        self._substeps = self._sim_steps  # physics steps since the last action

    def _initialize_action_space(self) -> None:
        n = self.ctrl.control_dim
        self.single_action_space = spaces.Box(-np.ones(n, np.float32), np.ones(n, np.float32), dtype=np.float32)

    def set_drive_property(self) -> None:
        for joint in self.joints:
            joint.set_drive_properties(0.0, 0.0, force_limit=1e10)
            joint.set_friction(0.0)

    def reset(self) -> None:
        """Hold the current pose with the configured initial gains; readings forgotten."""
        st = self.state
        self.px.set_qacc(np.zeros(self.px.dof, dtype=np.float32))
        self.q0 = st.q
        st.refresh_model()
        self.ctrl.hold(st.pos, st.rot)
        self.ctrl.reset_gains()
        st.reset_readings()
        self.torques = None
        self._substeps = self._sim_steps

    # --- state (ManiSkill's state dict; see vilc_tasks.maniskill.state) --------------------------
    def snapshot(self) -> Dict[str, Snapshot]:
        """Everything this control mode carries between physics steps (numpy copies): the law
        (:meth:`~vilc_tasks.controllers.laws.VICLaw.snapshot`), the readings and cached model
        (:meth:`SapienArmState.snapshot`), the posture target, the joint torques being applied
        and the substep count of the control step."""
        flag, torques = optional_entry(self.torques, (len(self.joints),))
        return {"law": self.ctrl.snapshot(), "readings": self.state.snapshot(),
                "mode": {"q0": np.array(self.q0, dtype=float), "torques_set": flag, "torques": torques,
                         "substeps": np.array(float(self._substeps))}}

    def restore(self, snap: Dict[str, Snapshot]) -> None:
        """Take back a :meth:`snapshot` (after the robot's joint state is set): the joint torques
        are written to PhysX again, so the next physics step is the snapshotted one's."""
        self.ctrl.restore(snap["law"])
        self.state.restore(snap["readings"])
        mode = snap["mode"]
        self.q0 = np.array(mode["q0"], dtype=float).reshape(len(self.joints))
        self.torques = optional_value(mode["torques_set"], mode["torques"], (len(self.joints),))
        self._substeps = int(round(float(mode["substeps"])))
        if self.torques is not None:
            qf = self.state.passive.copy()
            qf[self.state.idx] = self.torques
            self.px.set_qf(qf.astype(np.float32))

    def get_vilc_state(self) -> Dict[str, Any]:
        """:meth:`snapshot` as ManiSkill state tensors (float64, ``(1, D)`` leaves)."""
        return to_tensors(self.snapshot())

    def set_vilc_state(self, state: Dict[str, Any]) -> None:
        """Take back :meth:`get_vilc_state` (of this controller or one of an env built alike)."""
        self.restore(from_tensors(state, self.snapshot()))

    def set_action(self, action: Any) -> None:
        a = action.detach().cpu().numpy() if isinstance(action, torch.Tensor) else np.asarray(action)
        a = a.reshape(-1) if a.ndim == 2 and a.shape[0] == 1 else a
        self.state.reset_peak()
        self.ctrl.command(self.ctrl.begin_action(a))
        self._substeps = 0

    def before_simulation_step(self) -> None:
        st = self.state
        # the torque estimate only at the control step's last update (and whenever the physics
        # is stepped without a new action): nothing reads it in between
        st.torque_due = self._substeps >= self._sim_steps - st.refresh_every
        self._substeps += 1
        if st.step() or self.torques is None:
            self.torques = np.clip(self.ctrl.torque(st, self.q0), -self.torque_limits, self.torque_limits)
            qf = st.passive.copy()  # gravity + Coriolis of every joint (the fingers'), the arm's from the law
            qf[st.idx] = self.torques
            self.px.set_qf(qf.astype(np.float32))  # PhysX keeps applying it until the next update


@dataclass
class VILCControllerConfig(ControllerConfig):
    """Config of a VILC control mode.

    Attributes:
        joint_names: the arm joints, in order.
        law: "VIC", "VIC_FORCE" or "HFMC".
        settings: fields of the law's config dataclass (:class:`~vilc_tasks.controllers.VICConfig`,
            :class:`~vilc_tasks.controllers.VICForceConfig`, :class:`~vilc_tasks.controllers.HFMCConfig`);
            an unknown field raises ``ConfigError`` when the config is made.
        ee_link: the controlled end-effector link.
        sensor_link: the link whose incoming joint force is the wrist reading.
        torque_limits: joint torque limits (N m), one per joint or one for all.
    """

    law: str = "VIC"
    settings: Dict[str, Any] = field(default_factory=dict)
    ee_link: str = "panda_hand_tcp"
    sensor_link: str = "panda_hand"
    torque_limits: Any = PANDA_TORQUE_LIMITS
    controller_cls = VILCController

    def __post_init__(self) -> None:
        make_law(self.law, dict(self.settings))  # validates: unknown or out-of-range fields raise here
