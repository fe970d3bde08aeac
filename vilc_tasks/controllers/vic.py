"""Force-based Cartesian variable impedance control with inertia shaping (SPEC 1.1).

Pure functions over arrays; leading batch dimensions broadcast, so a planner
can evaluate many stiffness candidates in one call. Works on numpy arrays and,
where only arithmetic is involved, on torch tensors. The unbatched pieces of one
arm's control update (task inertia, pose error, torques) are numpy-only kernels
compiled with numba (:data:`vilc_tasks.controllers.linalg.kernel`, which also holds the
small-matrix linear algebra they use).

Sign convention (as in the thesis and SPEC 1.1): ``f_ext`` in these formulas
is the wrench the *robot exerts on the environment*, i.e. minus the push it
receives. At rest ``K (x_r - x) = f_ext``, so a push of +f along x moves the
end-effector by +f / K. The public API reports the opposite sign (force of the
environment on the robot); the laws of :mod:`vilc_tasks.controllers.laws` convert once,
through :func:`vilc_tasks.controllers.sensing.to_control_convention`.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vilc_tasks.controllers.linalg import cholesky, cholesky_solve, cross3, kernel, mm, mv

Array = Any  # numpy array or torch tensor


def critical_damping(K: Array, M: Array) -> Array:
    """Damping D = 2 sqrt(K M) (N s/m) for stiffness K (N/m) and mass M (kg)."""
    return 2.0 * (K * M) ** 0.5


def action_to_stiffness(action: Array, k_min: Array, k_max: Array) -> Array:
    """Map a normalised action in [-1, 1] linearly to stiffness in [k_min, k_max] (N/m).

    Values outside [-1, 1] are clipped (the clip is part of the map, so the
    planner and the environment agree on out-of-range samples).
    """
    if isinstance(action, np.ndarray) or np.isscalar(action):
        a = np.clip(action, -1.0, 1.0)
    else:
        a = action.clamp(-1.0, 1.0)
    return k_min + 0.5 * (a + 1.0) * (k_max - k_min)


def action_to_log_range(action: Array, low: float, high: float) -> Array:
    """Map a normalised action in [-1, 1] log-uniformly to [low, high] (gains spanning decades)."""
    a = np.clip(action, -1.0, 1.0) if isinstance(action, np.ndarray) or np.isscalar(action) else action.clamp(-1, 1)
    return low * (high / low) ** (0.5 * (a + 1.0))


def log_range_to_action(value: Array, low: Array, high: Array) -> Array:
    """Inverse of :func:`action_to_log_range` (numpy), clipped to [-1, 1]."""
    a = 2.0 * np.log(np.asarray(value, dtype=float) / low) / np.log(np.asarray(high) / low) - 1.0
    return np.clip(a, -1.0, 1.0)


def stiffness_to_action(K: Array, k_min: Array, k_max: Array) -> Array:
    """Inverse of :func:`action_to_stiffness` (bounds with k_max == k_min map to 0)."""
    span = np.where(np.asarray(k_max) > np.asarray(k_min), np.asarray(k_max) - np.asarray(k_min), 1.0)
    return np.clip(2.0 * (np.asarray(K) - k_min) / span - 1.0, -1.0, 1.0)


def impedance_acceleration(
    pose_err: Array,
    vel_err: Array,
    K: Array,
    D: Array,
    M: Array,
    f_ext: Array,
    acc_ref: Array = 0.0,
) -> Array:
    """Commanded task acceleration alpha (thesis eq. 6.6).

    alpha = ddx_r + M^-1 (D d(dx)/dt + K dx - f_ext), all diagonal.

    Args:
        pose_err: x_r - x (m, or rad for orientation entries), shape (..., n).
        vel_err: dx_r/dt - dx/dt (m/s, rad/s), shape (..., n).
        K, D, M: diagonal stiffness (N/m), damping (N s/m), inertia (kg), shape (..., n).
        f_ext: wrench the robot exerts on the environment (N, N m), shape (..., n).
        acc_ref: reference acceleration (m/s^2).
    """
    return acc_ref + (D * vel_err + K * pose_err - f_ext) / M


#: :func:`impedance_acceleration` compiled, for the kernels below (the function itself stays generic)
_impedance_acceleration = kernel(impedance_acceleration)


@kernel
def task_wrench(Lambda: np.ndarray, alpha: np.ndarray, f_ext: np.ndarray) -> np.ndarray:
    """Task-space control wrench without bias terms: Lambda alpha + f_ext (eq. 6.4).

    Args:
        Lambda: task-space inertia (6, 6).
        alpha: commanded acceleration (6,).
        f_ext: wrench the robot exerts on the environment (6,) (zero disables inertia shaping).
    """
    return mv(Lambda, alpha) + f_ext


@kernel
def joint_torque(
    J: np.ndarray, Lambda: np.ndarray, alpha: np.ndarray, f_ext: np.ndarray, bias: np.ndarray,
    H: np.ndarray, Jbar: np.ndarray, q0: np.ndarray, q: np.ndarray, qd: np.ndarray, kp: float,
) -> np.ndarray:
    """Joint torques (N m) of a commanded task acceleration: J^T (Lambda alpha + f_ext) + bias, plus
    the nullspace posture torque towards ``q0`` (:func:`nullspace_torque`) when ``kp`` > 0.

    Args:
        J: Jacobian (6, n); Lambda: task inertia (6, 6); H: joint inertia (n, n); Jbar: (n, 6).
        alpha: commanded task acceleration (6,); f_ext: robot-on-environment wrench (6,).
        bias: gravity + Coriolis torques (n,); q0, q, qd: posture target, joint state (n,).
        kp: posture stiffness (1/s^2).
    """
    tau = mv(J.T, task_wrench(Lambda, alpha, f_ext)) + bias
    if kp > 0:
        tau = tau + nullspace_torque(H, J, Jbar, q0, q, qd, kp)
    return tau


@kernel
def task_space_inertia(H: np.ndarray, J: np.ndarray, rcond: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Task-space inertia Lambda = (J H^-1 J^T)^-1 and the dynamically consistent J-bar.

    One arm's small matrices (n <= 7, 6 rows), unbatched. Near a singular configuration
    the directions of J H^-1 J^T with eigenvalues below ``rcond`` times the largest are
    dropped (its pseudo-inverse, through symmetric eigendecompositions). Elsewhere, which a
    Cholesky factorisation certifies (smallest eigenvalue >= 1 / ||inverse||_F > rcond x
    trace >= rcond x largest), the same result comes from Cholesky solves, 5x faster.
    Returns (Lambda (6, 6), Jbar (n, 6)) with Jbar = H^-1 J^T Lambda. (LAPACK's general
    solvers were measured 100x slower on a loaded 2-core machine: multithreaded OpenBLAS
    waits for busy cores.)
    """
    L, ok = cholesky(H)
    if ok:
        HinvJT = cholesky_solve(L, np.ascontiguousarray(J.T))
        Lam_inv = mm(J, HinvJT)
        Lam_inv = 0.5 * (Lam_inv + Lam_inv.T)
        La, ok = cholesky(Lam_inv)
        if ok:
            Lam = cholesky_solve(La, np.eye(Lam_inv.shape[0]))
            if 1.0 / np.sqrt(np.sum(Lam * Lam)) > rcond * np.trace(Lam_inv):
                return Lam, mm(HinvJT, Lam)
    w, V = np.linalg.eigh(H)
    HinvJT = V @ ((V.T @ J.T) / w.reshape(-1, 1))
    Lam_inv = J @ HinvJT
    mu, U = np.linalg.eigh(0.5 * (Lam_inv + Lam_inv.T))
    keep = mu > rcond * mu[-1]
    Lam = (U[:, keep] / mu[keep]) @ U[:, keep].T
    return Lam, HinvJT @ Lam


@kernel
def nullspace_torque(
    H: np.ndarray, J: np.ndarray, Jbar: np.ndarray, q0: np.ndarray, q: np.ndarray, qd: np.ndarray, kp: float
) -> np.ndarray:
    """Posture torque projected into the nullspace of the task (N m).

    tau = (I - J^T Jbar^T) H (kp (q0 - q) - 2 sqrt(kp) qd).
    """
    tau0 = mv(H, kp * (q0 - q) - 2.0 * np.sqrt(kp) * qd)
    return tau0 - mv(J.T, mv(Jbar.T, tau0))


@kernel
def orientation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle-like orientation error (rad, world frame) driving R towards R_des."""
    return 0.5 * (cross3(R[:, 0], R_des[:, 0]) + cross3(R[:, 1], R_des[:, 1]) + cross3(R[:, 2], R_des[:, 2]))


@kernel
def pose_error(pos_des: np.ndarray, R_des: np.ndarray, pos: np.ndarray, R: np.ndarray) -> np.ndarray:
    """[x_r - x (m), orientation error (rad, :func:`orientation_error`)], world frame, (6,)."""
    err = np.empty(6)
    err[:3] = pos_des - pos
    err[3:] = orientation_error(R_des, R)
    return err


@kernel
def twist_and_error(
    J: np.ndarray, qd: np.ndarray, pos_des: np.ndarray, R_des: np.ndarray, pos: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """End-effector twist J qd [v (m/s), w (rad/s)] and :func:`pose_error`, world frame, (6,) each."""
    return mv(J, qd), pose_error(pos_des, R_des, pos, R)


@kernel
def impedance_torque(
    pose_err: np.ndarray, twist: np.ndarray, K: np.ndarray, D: np.ndarray, M: np.ndarray, f_ext: np.ndarray,
    J: np.ndarray, Lambda: np.ndarray, bias: np.ndarray, H: np.ndarray, Jbar: np.ndarray,
    q0: np.ndarray, q: np.ndarray, qd: np.ndarray, kp: float,
) -> np.ndarray:
    """Joint torques (N m) of the impedance law: :func:`impedance_acceleration` towards a fixed
    reference (zero reference twist) through :func:`joint_torque`; arguments as there, (6,) task vectors."""
    alpha = _impedance_acceleration(pose_err, -twist, K, D, M, f_ext)
    return joint_torque(J, Lambda, alpha, f_ext, bias, H, Jbar, q0, q, qd, kp)


@kernel
def impedance_law_torque(
    pose_err: np.ndarray, twist: np.ndarray, K: np.ndarray, ori_stiffness: float, M: np.ndarray,
    wrench: np.ndarray, fext_feedback: bool, J: np.ndarray, Lambda: np.ndarray, bias: np.ndarray, H: np.ndarray,
    Jbar: np.ndarray, q0: np.ndarray, q: np.ndarray, qd: np.ndarray, kp: float,
) -> np.ndarray:
    """Joint torques (N m) of the VIC law at one control update, in one call: translational
    stiffness ``K`` (3,) (N/m), the fixed ``ori_stiffness`` (N m/rad) on the orientation, critical
    damping D = 2 sqrt(K M) (``M`` (6,)), and with ``fext_feedback`` the sensed env-on-robot
    ``wrench`` (6,) fed back on the translation (inertia shaping; the orientation gets none);
    the rest as :func:`impedance_torque`."""
    f_robot = np.zeros(6)
    if fext_feedback:
        f_robot[:3] = -wrench[:3]
    K6 = np.full(6, ori_stiffness)
    K6[:3] = K
    D6 = 2.0 * np.sqrt(K6 * M)
    return impedance_torque(pose_err, twist, K6, D6, M, f_robot, J, Lambda, bias, H, Jbar, q0, q, qd, kp)
