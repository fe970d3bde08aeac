"""The arm control laws as stateful objects shared by every simulator backend.

A law holds what persists between control updates (the world-frame pose reference,
the commanded stiffness or force gains, the adaptive law, the energy tank) and
turns one control update's simulator reads into joint torques. The backends only
fill an :class:`ArmReads`-like object (any object with these attributes) and write
the torques: robosuite from MuJoCo, ManiSkill from SAPIEN's pinocchio model.

Actions are normalised in [-1, 1]: ``[pose increment (6, "delta" reference only),
law parameters]`` where the parameters are the adapted axes' stiffness (VIC),
(gamma_P, gamma_D) (VIC-force) or (K_lambda, D_lambda) (HFMC).

Sign: the backends report ``last_wrench`` in the public convention (the environment on the
robot); the laws compute with the robot-on-environment wrench, flipped by
:func:`~vilc_tasks.controllers.sensing.to_control_convention`. The laws are declared with their
configs in :data:`~vilc_tasks.controllers.registry.CONTROLLERS`.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Protocol, Tuple

import numpy as np

from vilc_tasks.checks import finite_action
from vilc_tasks.controllers import vic
from vilc_tasks.controllers.adaptive import AdaptiveLaw
from vilc_tasks.controllers.config import HFMCConfig, VICConfig, VICForceConfig
from vilc_tasks.controllers.hfmc import HFMC
from vilc_tasks.controllers.sensing import to_control_convention
from vilc_tasks.controllers.tank import EnergyTank
from vilc_tasks.forwarding import Forwarded

# Motion-controlled task directions of HFMC: x, y, rx, ry, rz (z is force-controlled).
HFMC_MOTION = np.array([0, 1, 3, 4, 5])

#: A snapshot (``snapshot()`` of a law or of an :class:`ArmStateBase`): entry name -> a numpy
#: array whose shape depends only on the configuration (never None, never a growing list), so
#: that a backend can store it as fixed-size records; ``restore()`` takes it back.
Snapshot = Dict[str, np.ndarray]


def rng_words(rng: np.random.Generator) -> np.ndarray:
    """The state of a PCG64 generator (numpy's ``default_rng``) as 10 float64 values (32-bit
    words: state (4), increment (4), has_uint32, uinteger), exact in float64."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise TypeError(f"only PCG64 generators can be saved, got {st['bit_generator']}")
    words = []
    for v in (st["state"]["state"], st["state"]["inc"]):
        words += [(int(v) >> (32 * i)) & 0xFFFFFFFF for i in range(4)]
    words += [int(st["has_uint32"]), int(st["uinteger"])]
    return np.array(words, dtype=np.float64)


def set_rng_words(rng: np.random.Generator, words: Any) -> None:
    """Put the state of :func:`rng_words` back into ``rng`` (in place: whoever shares the
    generator sees it)."""
    w = [int(round(float(x))) for x in np.asarray(words, dtype=np.float64).reshape(-1)]
    if len(w) != 10:
        raise ValueError(f"a generator state has 10 words, got {len(w)}")

    def join(part: list) -> int:
        return sum(v << (32 * i) for i, v in enumerate(part))

    rng.bit_generator.state = {"bit_generator": "PCG64", "state": {"state": join(w[0:4]), "inc": join(w[4:8])},
                               "has_uint32": w[8], "uinteger": w[9]}


def optional_entry(value: Optional[np.ndarray], shape: Tuple[int, ...]) -> Tuple[np.ndarray, np.ndarray]:
    """(flag, value) of a value that may be None, with a fixed shape: (0, zeros) for None."""
    if value is None:
        return np.array(0.0), np.zeros(shape)
    return np.array(1.0), np.array(value, dtype=float).reshape(shape)


def optional_value(flag: Any, value: Any, shape: Tuple[int, ...]) -> Optional[np.ndarray]:
    """Inverse of :func:`optional_entry`."""
    return np.array(value, dtype=float).reshape(shape) if float(np.asarray(flag)) > 0.5 else None


class ArmReads(Protocol):
    """What a law reads from the simulator at a control update (world frame, SI units).

    Attributes:
        pos: end-effector position (m), (3,).
        rot: end-effector orientation, rotation matrix (3, 3).
        J: end-effector Jacobian [J_pos; J_rot] over the arm joints (6, n).
        H: joint-space inertia (n, n). Lambda (6, 6), Jbar (n, 6): task inertia and the
            dynamically consistent inverse (:func:`vic.task_space_inertia`).
        bias: gravity + Coriolis joint torques (N m), (n,).
        q, qd: joint positions (rad) and velocities (rad/s), (n,).
        last_wrench: env-on-robot wrench at the end-effector (N, N m), (6,).
        period: control period (s).
    """

    pos: np.ndarray
    rot: np.ndarray
    J: np.ndarray
    H: np.ndarray
    Lambda: np.ndarray
    Jbar: np.ndarray
    bias: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    last_wrench: np.ndarray
    period: float

    def twist(self) -> np.ndarray: ...


class ArmStateBase:
    """Simulator reads of one arm (the :class:`ArmReads` a law consumes), base of the backends'.

    A backend implements :meth:`refresh_model` (sets J, H, Lambda, Jbar from the current state)
    and :meth:`external_wrench`, and provides ``pos``, ``rot``, ``q``, ``qd`` and ``bias``. The
    model is refreshed at the control rate (``due`` is True on those simulation steps); the
    wrench is sensed every simulation step, and its peak since the last action is kept, so
    impact spikes are not missed.

    Args:
        sim_dt: simulation time step (s).
        control_rate: control-update rate (Hz); a rate at or above 1 / sim_dt updates every step.
    """

    J: np.ndarray
    qd: np.ndarray

    def __init__(self, sim_dt: float, control_rate: float) -> None:
        self.refresh_every = max(1, int(round(1.0 / (sim_dt * control_rate))))
        self.period = self.refresh_every * sim_dt  # control period (s)
        self._calls = 0
        self.due = True
        self.force_noise_std = 0.0
        self.noise_rng = np.random.default_rng()
        self.refresh_model()
        self.reset_readings()

    def refresh_model(self) -> None:
        raise NotImplementedError

    def snapshot(self) -> Snapshot:
        """What the readings carry between simulation steps (copies; see :data:`Snapshot`): the
        step counter, the last, noise-free and peak wrenches, the force noise and its generator.
        A backend adds its cached model and estimator state."""
        return {
            "calls": np.array(float(self._calls)), "due": np.array(float(self.due)),
            "last_wrench": np.array(self.last_wrench, dtype=float),
            "clean_wrench": np.array(self.clean_wrench, dtype=float),
            "peak_wrench": np.array(self.peak_wrench, dtype=float), "peak_sq": np.array(float(self._peak_sq)),
            "force_noise_std": np.array(float(self.force_noise_std)), "noise_rng": rng_words(self.noise_rng),
        }

    def restore(self, snap: Snapshot) -> None:
        """Take back a :meth:`snapshot` (of this object or one built alike); the noise generator
        is set in place."""
        self._calls = int(round(float(snap["calls"])))
        self.due = bool(float(snap["due"]) > 0.5)
        self.last_wrench = np.array(snap["last_wrench"], dtype=float).reshape(6)
        self.clean_wrench = np.array(snap["clean_wrench"], dtype=float).reshape(6)
        self.peak_wrench = np.array(snap["peak_wrench"], dtype=float).reshape(6)
        self._peak_sq = float(snap["peak_sq"])
        self.force_noise_std = float(snap["force_noise_std"])
        set_rng_words(self.noise_rng, snap["noise_rng"])

    def external_wrench(self) -> np.ndarray:
        """Env-on-robot wrench at the end-effector (N, N m; world), attachment weight removed."""
        raise NotImplementedError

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
        self.reset_peak()

    def reset_peak(self) -> None:
        """Start a new peak: ``peak_wrench``, the largest-force wrench sensed since (impact spikes)."""
        self.peak_wrench = np.zeros(6)
        self._peak_sq = 0.0

    def step(self) -> bool:
        """Call once per simulation step: reads the wrench and, when a control update is due,
        refreshes the model. Returns whether the update is due."""
        self.due = self._calls % self.refresh_every == 0
        if self.due:
            self.refresh_model()
        self._calls += 1
        self.sense()
        return self.due

    def twist(self) -> np.ndarray:
        """End-effector twist [v (m/s), w (rad/s)], world frame."""
        return self.J @ self.qd

    def sense(self) -> np.ndarray:
        """Read the external wrench (see :meth:`external_wrench`) and track its peak since the last action."""
        w = self.external_wrench()
        self.clean_wrench = w
        if self.force_noise_std > 0:
            w = w.copy()
            w[:3] += self.noise_rng.normal(0.0, self.force_noise_std, 3)
        self.last_wrench = w
        f_sq = float(w[:3] @ w[:3])
        if f_sq > self._peak_sq:
            self.peak_wrench, self._peak_sq = w, f_sq
        return w


def checked_action(action: Any, dim: int, name: str) -> np.ndarray:
    """The action as a float array of shape (dim,), refusing a wrong shape, NaN or inf."""
    return finite_action(action, dim, f"{name} action")


def rotvec_to_mat(rv: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad)."""
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.eye(3)
    k = rv / angle
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


def increment_pose(
    pos: np.ndarray, ori: np.ndarray, a: np.ndarray, delta_scale: Tuple[float, float]
) -> Tuple[np.ndarray, np.ndarray]:
    """Apply a normalised world-frame pose increment [dx, dy, dz, drx, dry, drz] to a held reference."""
    a = np.clip(a, -1.0, 1.0)
    lin, ang = delta_scale
    return pos + lin * a[:3], rotvec_to_mat(ang * a[3:6]) @ ori


def joint_torque(st: ArmReads, alpha: np.ndarray, f_robot: np.ndarray, q0: np.ndarray, kp: float) -> np.ndarray:
    """Joint torques (N m) of a commanded task acceleration, bias and nullspace posture torque
    towards ``q0`` included (:func:`vic.joint_torque`)."""
    return vic.joint_torque(st.J, st.Lambda, alpha, f_robot, st.bias, st.H, st.Jbar, q0, st.q, st.qd, float(kp))


class _Law:
    """Pose reference and action handling every law shares."""

    name = ""

    def __init__(self, config: Any, n_params: int) -> None:
        self.config = config
        self.control_dim = config.pose_dim + n_params
        self.goal_pos = np.zeros(3)
        self.goal_ori = np.eye(3)

    def snapshot(self) -> Snapshot:
        """What the law carries between control updates (copies; see :data:`Snapshot`): the pose
        reference here, the gains and their adaptive or energy state in the subclasses."""
        return {"goal_pos": np.array(self.goal_pos, dtype=float), "goal_ori": np.array(self.goal_ori, dtype=float)}

    def restore(self, snap: Snapshot) -> None:
        """Take back a :meth:`snapshot` of this law or of one built from the same config: the
        next control update is then the one the snapshotted law would have made."""
        self.goal_pos = np.array(snap["goal_pos"], dtype=float).reshape(3)
        self.goal_ori = np.array(snap["goal_ori"], dtype=float).reshape(3, 3)

    def hold(self, pos: np.ndarray, rot: np.ndarray) -> None:
        """Take the given pose (m, rotation matrix) as the reference."""
        self.goal_pos = np.array(pos, dtype=float)
        self.goal_ori = np.array(rot, dtype=float)

    def set_reference(self, pos: np.ndarray, ori: Optional[np.ndarray] = None) -> None:
        """Set the world-frame pose reference (m, rotation matrix)."""
        self.goal_pos = np.array(pos, dtype=float)
        if ori is not None:
            self.goal_ori = np.array(ori, dtype=float)

    def begin_action(self, action: Any) -> np.ndarray:
        """Check an action and apply its pose increment; returns the law-parameter part."""
        action = checked_action(action, self.control_dim, self.name)
        n_pose = self.config.pose_dim
        if n_pose:
            self.goal_pos, self.goal_ori = increment_pose(self.goal_pos, self.goal_ori, action[:6],
                                                          self.config.delta_scale)
        return action[n_pose:]

    def pose_error(self, st: ArmReads) -> np.ndarray:
        """[x_r - x (m), orientation error (rad)], world frame."""
        return vic.pose_error(self.goal_pos, self.goal_ori, st.pos, st.rot)

    def parameter_values(self) -> np.ndarray:
        """Current values of the law parameters the action sets: the adapted axes' stiffness
        (N/m) or the config's ``GAINS`` (their units)."""
        raise NotImplementedError


class VICLaw(_Law):
    """Force-based Cartesian VIC with inertia shaping (:class:`VICConfig`), or in force-tracking
    mode (:class:`VICForceConfig`) with the adaptive law updating K_z and D_z at every control
    update. Translational damping D = 2 sqrt(K M); the orientation impedance is fixed."""

    def __init__(self, config: VICConfig) -> None:
        self.force_mode = isinstance(config, VICForceConfig)
        self.adapted = np.array(config.adapted_index, dtype=int)
        super().__init__(config, 2 if self.force_mode else len(self.adapted))
        self.name = "VIC_FORCE" if self.force_mode else "VIC"
        self.k_min = np.array(config.stiffness_min)
        self.k_max = np.array(config.stiffness_max)
        self.mass6 = np.array([*config.mass, config.ori_inertia, config.ori_inertia, config.ori_inertia])
        self.tank = EnergyTank(config.tank) if config.tank is not None else None
        self.reset_gains()

    def reset_gains(self) -> None:
        """Back to the configured initial stiffness (and adaptive-law state)."""
        cfg = self.config
        self.stiffness = np.array(cfg.stiffness, dtype=float)
        self.applied_stiffness = self.stiffness.copy()
        if self.force_mode:
            K0 = self.stiffness[2]
            D0 = float(np.clip(vic.critical_damping(K0, self.mass6[2]), *cfg.damping_bounds))
            self.adaptive_law = AdaptiveLaw(K0, D0, cfg.gamma_p, cfg.gamma_d, (self.k_min[2], self.k_max[2]),
                                   cfg.damping_bounds)

    def snapshot(self) -> Snapshot:
        """The reference, the commanded and applied stiffness, the adaptive law's K, D and
        gammas (force mode) and the tank's energy and previous stiffness (with a tank)."""
        snap = super().snapshot()
        snap["stiffness"] = np.array(self.stiffness, dtype=float)
        snap["applied_stiffness"] = np.array(self.applied_stiffness, dtype=float)
        if self.force_mode:
            law = self.adaptive_law
            for name in ("K", "D", "gamma_p", "gamma_d"):
                snap[f"adaptive_{name}"] = np.array(getattr(law, name), dtype=float)
        if self.tank is not None:
            snap["tank_energy"] = np.array(self.tank.energy, dtype=float)
            snap["tank_K_set"], snap["tank_K"] = optional_entry(self.tank.K, (3,))
        return snap

    def restore(self, snap: Snapshot) -> None:
        """Take back a :meth:`snapshot` (the tank's energy log is not rewound)."""
        super().restore(snap)
        self.stiffness = np.array(snap["stiffness"], dtype=float).reshape(3)
        self.applied_stiffness = np.array(snap["applied_stiffness"], dtype=float).reshape(3)
        if self.force_mode:
            law = self.adaptive_law
            for name in ("K", "D", "gamma_p", "gamma_d"):
                setattr(law, name, np.float64(np.asarray(snap[f"adaptive_{name}"]).reshape(())))
        if self.tank is not None:
            self.tank.energy = float(np.asarray(snap["tank_energy"]).reshape(()))
            self.tank.K = optional_value(snap["tank_K_set"], snap["tank_K"], (3,))

    def command(self, params: np.ndarray) -> None:
        """Apply the law-parameter part of a normalised action."""
        if self.force_mode:
            cfg = self.config
            self.adaptive_law.set_gammas(vic.action_to_log_range(params[0], *cfg.gamma_p_bounds),
                                vic.action_to_log_range(params[1], *cfg.gamma_d_bounds))
        else:
            self.set_normalised_stiffness(params)

    def parameter_values(self) -> np.ndarray:
        """(gamma_P m^2 s, gamma_D m^2/s) of the adaptive law (force mode), else the adapted
        axes' commanded stiffness (N/m)."""
        if self.force_mode:
            return np.array([self.adaptive_law.gamma_p, self.adaptive_law.gamma_d], dtype=float)
        return np.array(self.stiffness[self.adapted], dtype=float)

    def set_normalised_stiffness(self, a: np.ndarray) -> None:
        """Set the adapted axes' stiffness from a normalised action in [-1, 1]."""
        idx = self.adapted
        self.stiffness[idx] = vic.action_to_stiffness(np.asarray(a, dtype=float), self.k_min[idx], self.k_max[idx])

    def set_stiffness(self, K: np.ndarray) -> None:
        """Set the full translational stiffness diagonal (N/m), clipped to the bounds."""
        self.stiffness = np.clip(np.asarray(K, dtype=float), self.k_min, self.k_max)

    def torque(self, st: ArmReads, q0: np.ndarray) -> np.ndarray:
        """Joint torques (N m) of one control update, bias included, before any clipping."""
        cfg = self.config
        qd = st.qd
        twist, pose_err = vic.twist_and_error(st.J, qd, self.goal_pos, self.goal_ori, st.pos, st.rot)
        wrench = st.last_wrench
        K_cmd = self.stiffness
        if self.tank is not None:
            # the tank is filled by the damping that acted, i.e. that of the last applied stiffness
            D_prev = vic.critical_damping(self.applied_stiffness, self.mass6[:3])
            K_cmd = self.tank.step(K_cmd, pose_err[:3], twist[:3], D_prev, st.period)
        self.applied_stiffness = K_cmd
        if not self.force_mode:
            return vic.impedance_law_torque(pose_err, twist, K_cmd, float(cfg.ori_stiffness), self.mass6, wrench,
                                            bool(cfg.fext_feedback), st.J, st.Lambda, st.bias, st.H, st.Jbar, q0,
                                            st.q, qd, float(cfg.nullspace_kp))
        f_ctrl = to_control_convention(wrench[:3])
        # force feedback only: orientation keeps a fixed-gain impedance without torque shaping
        f_robot = np.zeros(6)
        if cfg.fext_feedback:
            f_robot[:3] = f_ctrl
        K6 = np.full(6, float(cfg.ori_stiffness))
        K6[:3] = K_cmd
        # E = z - z_r, E_f = f_z - f_d in the robot-on-environment convention (pushing down: f_d < 0);
        # the law always uses the sensed force, with or without force feedback in the impedance
        K_z, D_z = self.adaptive_law.step(-pose_err[2], twist[2], f_ctrl[2] + cfg.desired_force, st.period)
        self.stiffness[2] = K_cmd[2] = K6[2] = float(K_z)
        D6 = vic.critical_damping(K6, self.mass6)
        D6[2] = float(D_z)
        return vic.impedance_torque(pose_err, twist, K6, D6, self.mass6, f_robot, st.J, st.Lambda, st.bias, st.H,
                                    st.Jbar, q0, st.q, qd, float(cfg.nullspace_kp))


class HFMCLaw(_Law):
    """Hybrid force/motion control (:class:`HFMCConfig`): force along -z (the push into a
    surface below), motion on x, y, rx, ry, rz."""

    name = "HFMC"

    def __init__(self, config: HFMCConfig) -> None:
        super().__init__(config, 2)
        self.hfmc = HFMC(config)

    def reset_gains(self) -> None:
        """Back to the configured force gains, integral state cleared."""
        self.hfmc.reset()

    def snapshot(self) -> Snapshot:
        """The reference, the force gains K_lambda, D_lambda and the force-error integral."""
        snap = super().snapshot()
        h = self.hfmc
        snap.update(k_lambda=np.array(h.k_lambda), d_lambda=np.array(h.d_lambda), integral=np.array(h.integral))
        return snap

    def restore(self, snap: Snapshot) -> None:
        super().restore(snap)
        h = self.hfmc
        h.k_lambda, h.d_lambda = float(snap["k_lambda"]), float(snap["d_lambda"])
        h.integral = float(snap["integral"])

    @property
    def applied_stiffness(self) -> np.ndarray:
        """Translational gains: the motion PD stiffness on x, y (1/s^2: HFMC shapes accelerations),
        0 on the force-controlled z."""
        k = self.config.motion_stiffness
        return np.array([k, k, 0.0])

    def parameter_values(self) -> np.ndarray:
        """(K_lambda 1/s^2, D_lambda 1/s), the force gains in use."""
        return np.array([self.hfmc.k_lambda, self.hfmc.d_lambda], dtype=float)

    def command(self, params: np.ndarray) -> None:
        cfg = self.config
        self.hfmc.set_force_gains(vic.action_to_log_range(params[0], *cfg.k_lambda_bounds),
                                  vic.action_to_log_range(params[1], *cfg.d_lambda_bounds))

    def torque(self, st: ArmReads, q0: np.ndarray) -> np.ndarray:
        """Joint torques (N m) of one control update, bias included, before any clipping."""
        twist = st.twist()
        err6 = self.pose_error(st)
        f_robot = np.zeros(6)
        f_robot[:3] = to_control_convention(st.last_wrench[:3])
        lam = self.hfmc.force_multiplier(f_robot)
        dlam = self.hfmc.force_rate(st.J, st.qd)
        m = HFMC_MOTION
        alpha = self.hfmc.step(st.Lambda, err6[m], -twist[m], lam, dlam, st.period)
        return joint_torque(st, alpha, f_robot, q0, self.config.nullspace_kp)


class LawFacade:
    """The arm interface tasks use, on any backend: an object with ``ctrl`` (a law) and
    ``state`` (an :class:`ArmStateBase`) gets the readings and the law's reference and gains."""

    ctrl: Any
    state: ArmStateBase

    last_wrench = Forwarded("state", "Env-on-robot wrench (N, N m; world) sensed at the last simulation step.")
    peak_wrench = Forwarded("state", "Largest-force wrench sensed since the last action.")
    goal_pos = Forwarded("ctrl", "Position reference (m, world).")
    goal_ori = Forwarded("ctrl", "Orientation reference (rotation matrix, world).")
    applied_stiffness = Forwarded("ctrl", "Translational stiffness acting now (N/m; HFMC: motion gains, 1/s^2).")
    stiffness = Forwarded("ctrl", "Commanded translational stiffness (N/m), VIC laws.")
    adapted = Forwarded("ctrl", "Which translational axes the action adapts (bool per x, y, z).")
    k_min = Forwarded("ctrl", "Lower stiffness bound per translational axis (N/m).")
    k_max = Forwarded("ctrl", "Upper stiffness bound per translational axis (N/m).")
    force_mode = Forwarded("ctrl", "Whether z tracks a force (the force-tracking VIC mode).", default=False)
    adaptive_law = Forwarded("ctrl", "The adaptive law of the force-tracking VIC mode.")
    tank = Forwarded("ctrl", "The energy tank of the VIC law.")
    hfmc = Forwarded("ctrl", "The HFMC state (gains, integral) of the HFMC law.")
    set_reference = Forwarded("ctrl", "``set_reference(pos, ori=None)``: the world-frame pose reference "
                              "(m, rotation matrix).")
    parameter_values = Forwarded("ctrl", "``parameter_values()``: current values of the law parameters the "
                                 "action sets (see the law's ``parameter_values``).")
    set_normalised_stiffness = Forwarded("ctrl", "``set_normalised_stiffness(a)``: the adapted axes' stiffness "
                                         "from a normalised action in [-1, 1].")
    set_stiffness = Forwarded("ctrl", "``set_stiffness(K)``: the full translational stiffness diagonal (N/m), "
                              "clipped to the bounds.")
