"""Hybrid force/motion control (HFMC), thesis eq. 9.5-9.14 (SPEC 1.3).

Backend-neutral math only: the simulator adapter supplies the task-space
inertia Lambda, the Jacobian, pose errors and the sensed wrench, and turns the
commanded task acceleration ``alpha`` into joint torques with
``f_c = Lambda alpha + mu + eta + f_ext`` (thesis eq. 6.4).

Frames and ordering: every 6-vector is a twist/wrench in the robot base frame,
ordered ``(x, y, z, rx, ry, rz)`` (translation first, as in robosuite's
``[J_pos; J_ori]``). Force is controlled along z, motion on the other five DoFs.

Force multiplier ``lambda``: the wrench the ROBOT exerts on the ENVIRONMENT is
``h = S_f lambda``. This module's default ``S_f = -e_z`` makes ``lambda`` the
magnitude (N) of the push the robot applies to a surface below it, i.e.
``lambda = -f_ext_z >= 0`` while pressing down, with ``f_ext`` the
robot-on-environment wrench (minus what the robot's force sensor reports as the
push it receives). With that choice a larger ``f_lambda`` commands an
acceleration along -z (into the surface), and the deformation model of
eq. 9.6 (``v_e = S_v v + C' S_f dlambda``) holds with ``C`` the positive
compliance of the surface. ``force_sign=+1`` gives the thesis's literal
``S_f = e_z`` (then ``lambda = f_ext_z`` is negative while pushing down).
"""
from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

from vilc_tasks.controllers.config import HFMCConfig
from vilc_tasks.controllers.linalg import cholesky, cholesky_solve

ArrayLike = Any
MOTION_AXES: Tuple[int, ...] = (0, 1, 3, 4, 5)
FORCE_AXIS: int = 2


def selection_matrices(force_axis: int = FORCE_AXIS, force_sign: float = -1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Selection matrices of eq. 9.5 for force control along one task axis.

    Args:
        force_axis: index (0..5) of the force-controlled task DoF; 2 = z.
        force_sign: +1 or -1, the direction of positive ``lambda`` along that axis
            for the robot-on-environment wrench (-1: pushing along -z).

    Returns:
        ``(S_v, S_f)``: S_v (6 x 5) has one unit column per motion DoF, in
        increasing axis order; S_f (6 x 1) is ``force_sign * e_axis``.
    """
    if force_sign not in (-1.0, 1.0):
        raise ValueError(f"force_sign must be +1 or -1, got {force_sign}")
    if not 0 <= force_axis < 6:
        raise ValueError(f"force_axis must be in 0..5, got {force_axis}")
    eye = np.eye(6)
    motion = [i for i in range(6) if i != force_axis]
    S_v = eye[:, motion]
    S_f = force_sign * eye[:, [force_axis]]
    return S_v, S_f


def weighted_pinv(S: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Weighted pseudo-inverse ``S^+ = (S^T W S)^-1 S^T W`` (eq. 9.7).

    Solves the small symmetric positive definite system by Cholesky for one matrix, by its
    eigendecomposition for a batch or if Cholesky fails (LAPACK's general solver was measured
    100x slower on a loaded 2-core machine, see :func:`vilc_tasks.controllers.vic.task_space_inertia`).

    Args:
        S: (..., 6, k) selection matrix with full column rank.
        W: (..., 6, 6) symmetric weight, positive definite on the range of S
            (the task-space inertia Lambda, kg / kg m^2, for S_v).

    Returns:
        (..., k, 6) matrix with ``S^+ S = I_k``.
    """
    St = np.swapaxes(S, -1, -2)
    StW = St @ W
    A = StW @ S
    A = 0.5 * (A + np.swapaxes(A, -1, -2))
    if A.ndim == 2:
        L, ok = cholesky(A)
        if ok:
            return cholesky_solve(L, StW)
    w, V = np.linalg.eigh(A)
    return V @ ((np.swapaxes(V, -1, -2) @ StW) / w[..., :, None])


def motion_projector(S_v: np.ndarray, Lambda: np.ndarray) -> np.ndarray:
    """Projector ``P_v = S_v S_v^+`` onto the motion subspace, inertia-weighted.

    Args:
        S_v: (6, 5) motion selection matrix.
        Lambda: (..., 6, 6) task-space inertia (kg, kg m, kg m^2 blocks).

    Returns:
        (..., 6, 6) idempotent matrix; ``I - P_v`` removes the motion-subspace
        part of a twist in the kinetic-energy metric.
    """
    return S_v @ weighted_pinv(S_v, Lambda)


def compliance_matrix(env_stiffness: float, force_axis: int = FORCE_AXIS) -> np.ndarray:
    """Constant 6 x 6 environment compliance C with only the force-axis entry set.

    Args:
        env_stiffness: assumed environment stiffness along the force axis (N/m), > 0.
        force_axis: task index of the force-controlled DoF.

    Returns:
        C with ``C[axis, axis] = 1 / env_stiffness`` (m/N), zero elsewhere.
    """
    if not env_stiffness > 0:
        raise ValueError(f"env_stiffness must be > 0 N/m, got {env_stiffness}")
    C = np.zeros((6, 6))
    C[force_axis, force_axis] = 1.0 / env_stiffness
    return C


def projected_compliance(S_v: np.ndarray, Lambda: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``C' = (I - P_v) C`` (eq. 9.8), in m/N.

    Args:
        S_v: (6, 5) motion selection matrix.
        Lambda: (..., 6, 6) task-space inertia used as weight W.
        C: (6, 6) environment compliance (m/N).

    Returns:
        (..., 6, 6) projected compliance. ``S_v^T Lambda C' = 0``: the
        force-control acceleration does no work on the motion subspace in the
        kinetic-energy metric.
    """
    P_v = motion_projector(S_v, Lambda)
    return (np.eye(6) - P_v) @ C


def motion_acceleration(
    r_err: ArrayLike,
    v_err: ArrayLike,
    K_r: ArrayLike,
    D_r: ArrayLike,
    ddr_d: ArrayLike = 0.0,
) -> np.ndarray:
    """Motion PD acceleration ``alpha_v = ddr_d + D_r (dr_d - v) + K_r (r_d - r)`` (eq. 9.11).

    Args:
        r_err: (..., 5) pose error ``r_d - r`` on (x, y, rx, ry, rz) (m, rad); the
            orientation part is an axis-angle error computed by the adapter.
        v_err: (..., 5) velocity error ``dr_d - v`` (m/s, rad/s).
        K_r: (5,) diagonal stiffness gains (1/s^2).
        D_r: (5,) diagonal damping gains (1/s).
        ddr_d: (..., 5) desired acceleration (m/s^2, rad/s^2).

    Returns:
        (..., 5) motion acceleration (m/s^2, rad/s^2).
    """
    return np.asarray(ddr_d) + np.asarray(D_r) * np.asarray(v_err) + np.asarray(K_r) * np.asarray(r_err)


def force_command(
    lambda_d: ArrayLike,
    lam: ArrayLike,
    dlambda_d: ArrayLike,
    dlam: ArrayLike,
    K_lambda: ArrayLike,
    D_lambda: ArrayLike,
    ddlambda_d: ArrayLike = 0.0,
    k_i: ArrayLike = 0.0,
    integral: ArrayLike = 0.0,
) -> ArrayLike:
    """Force PD(+I) law ``f_lambda`` of eq. 9.12, optionally with integral action.

    ``f_lambda = ddlambda_d + D_lambda (dlambda_d - dlam) + K_lambda (lambda_d - lam)
    + k_i * integral``, where ``integral`` is the time integral of
    ``lambda_d - lam``. ``k_i = 0`` is the thesis's faithful law.

    Args:
        lambda_d: desired force multiplier (N).
        lam: measured force multiplier (N), see the module docstring.
        dlambda_d: desired rate (N/s).
        dlam: measured or estimated rate (N/s), e.g. :func:`force_rate_estimate`.
        K_lambda: force stiffness gain (1/s^2).
        D_lambda: force damping gain (1/s).
        ddlambda_d: desired second derivative (N/s^2).
        k_i: integral gain (1/s^3).
        integral: integral of the force error (N s).

    Returns:
        ``f_lambda`` (N/s^2); multiplied by the compliance (m/N) it is an acceleration.
    """
    return ddlambda_d + D_lambda * (dlambda_d - dlam) + K_lambda * (lambda_d - lam) + k_i * integral


def hfmc_acceleration(
    S_v: np.ndarray,
    S_f: np.ndarray,
    C_prime: np.ndarray,
    alpha_v: ArrayLike,
    f_lambda: ArrayLike,
) -> np.ndarray:
    """Commanded task acceleration ``alpha = S_v alpha_v + C' S_f f_lambda`` (eq. 9.10).

    Args:
        S_v: (6, 5) motion selection matrix.
        S_f: (6, 1) force selection matrix.
        C_prime: (..., 6, 6) projected compliance (m/N).
        alpha_v: (..., 5) motion acceleration (m/s^2, rad/s^2).
        f_lambda: (...) force command (N/s^2).

    Returns:
        (..., 6) task acceleration (m/s^2, rad/s^2), base frame.
    """
    alpha_v = np.asarray(alpha_v, dtype=float)
    f = np.asarray(f_lambda, dtype=float)[..., None, None]
    motion = (S_v @ alpha_v[..., None])[..., 0]
    force = (C_prime @ S_f @ f)[..., 0]
    return motion + force


def force_multiplier(f_ext: ArrayLike, S_f: np.ndarray) -> np.ndarray:
    """Force multiplier ``lambda = S_f^+ f_ext`` from the robot-on-environment wrench.

    Args:
        f_ext: (..., 6) wrench the robot exerts on the environment (N, N m), base frame.
        S_f: (6, 1) force selection matrix (axis-aligned).

    Returns:
        (...) ``lambda`` (N); with the default ``S_f = -e_z`` this is ``-f_ext_z``.
    """
    S_f_pinv = weighted_pinv(S_f, np.eye(6))
    return (S_f_pinv @ np.asarray(f_ext, dtype=float)[..., None])[..., 0, 0]


def force_rate_estimate(
    J: np.ndarray,
    qdot: np.ndarray,
    S_f: np.ndarray,
    K_env: np.ndarray,
    W: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Estimate ``dlambda`` from joint velocities (eq. 9.14), avoiding noisy force derivatives.

    ``dlambda = S_f^+ K' J qdot`` with ``K' = P_f K_env`` and ``P_f = S_f S_f^+``.
    The environment deflects with the end-effector, so with ``S_f = -e_z`` and
    ``K_env = diag(..., k_env, ...)`` this is ``-k_env * v_z``: moving down into
    the surface increases the push.

    Args:
        J: (..., 6, n) geometric Jacobian in the base frame (rows x, y, z, rx, ry, rz).
        qdot: (..., n) joint velocities (rad/s).
        S_f: (6, 1) force selection matrix.
        K_env: (6, 6) assumed environment stiffness (N/m on the force axis).
        W: (6, 6) weight for ``S_f^+``; the thesis uses the compliance C. For an
            axis-aligned S_f and any diagonal W with a nonzero force-axis entry the
            result is the same; ``None`` uses the identity.

    Returns:
        (...) estimated ``dlambda`` (N/s).
    """
    weight = np.eye(6) if W is None else W
    S_f_pinv = weighted_pinv(S_f, weight)
    P_f = S_f @ S_f_pinv
    twist = (J @ np.asarray(qdot, dtype=float)[..., None])
    return (S_f_pinv @ P_f @ K_env @ twist)[..., 0, 0]


class HFMC:
    """Stateful HFMC built from :class:`HFMCConfig`; holds the force-error integral.

    Motion gains: ``K_r = (motion_stiffness, motion_stiffness, ori_stiffness x 3)``
    (1/s^2) with critical damping ``D_r = 2 sqrt(K_r)`` (1/s), since the config
    sets no motion damping. ``lambda`` follows the module convention (N pushing
    along -z).

    Args:
        config: controller configuration.
        integral_limit: optional anti-windup bound on ``|integral|`` (N s);
            ``None`` leaves the integral unbounded.
    """

    def __init__(self, config: HFMCConfig, integral_limit: Optional[float] = None) -> None:
        self.config = config
        self.S_v, self.S_f = selection_matrices(FORCE_AXIS, -1.0)
        self.C = compliance_matrix(config.env_stiffness, FORCE_AXIS)
        self.K_env = np.zeros((6, 6))
        self.K_env[FORCE_AXIS, FORCE_AXIS] = config.env_stiffness
        self.K_r = np.array([config.motion_stiffness] * 2 + [config.ori_stiffness] * 3, dtype=float)
        self.D_r = 2.0 * np.sqrt(self.K_r)
        self.k_lambda = float(config.k_lambda)
        self.d_lambda = float(config.d_lambda)
        self.k_i = float(config.k_i)
        if integral_limit is not None and not integral_limit > 0:
            raise ValueError(f"integral_limit must be > 0 N s, got {integral_limit}")
        self.integral_limit = integral_limit
        self.integral = 0.0
        # lambda and its rate are linear in the wrench and the twist, with constant S_f, K_env, C:
        # their (6,) rows, from the functions themselves applied to the unit vectors
        eye = np.eye(6)
        self._lambda_row = force_multiplier(eye, self.S_f)
        self._rate_row = force_rate_estimate(eye, eye, self.S_f, self.K_env, self.C)

    def reset(self) -> None:
        """Clear the force-error integral (N s)."""
        self.integral = 0.0

    def set_force_gains(self, k_lambda: float, d_lambda: float) -> None:
        """Set K_lambda (1/s^2) and D_lambda (1/s), e.g. from a denormalised action."""
        if not (k_lambda > 0 and d_lambda > 0):
            raise ValueError(f"force gains must be > 0, got {k_lambda}, {d_lambda}")
        self.k_lambda = float(k_lambda)
        self.d_lambda = float(d_lambda)

    def force_multiplier(self, f_ext: ArrayLike) -> float:
        """``lambda`` (N) from the robot-on-environment wrench ``f_ext`` (6,) in the base frame
        (:func:`force_multiplier`)."""
        return float(self._lambda_row @ np.asarray(f_ext, dtype=float))

    def force_rate(self, J: np.ndarray, qdot: np.ndarray) -> float:
        """Estimated ``dlambda`` (N/s) from the Jacobian (6 x n) and joint velocities (rad/s)
        (:func:`force_rate_estimate`)."""
        return float(self._rate_row @ (J @ np.asarray(qdot, dtype=float)))

    def step(
        self,
        Lambda: np.ndarray,
        r_err: ArrayLike,
        v_err: ArrayLike,
        lam: float,
        dlam: float,
        dt: float,
        lambda_d: Optional[float] = None,
        dlambda_d: float = 0.0,
        ddlambda_d: float = 0.0,
        ddr_d: ArrayLike = 0.0,
    ) -> np.ndarray:
        """Commanded task acceleration for one control step.

        Args:
            Lambda: (6, 6) task-space inertia.
            r_err: (5,) pose error ``r_d - r`` on (x, y, rx, ry, rz) (m, rad).
            v_err: (5,) velocity error ``dr_d - v`` (m/s, rad/s).
            lam: measured force multiplier (N), pushing along -z.
            dlam: its rate (N/s), e.g. from :meth:`force_rate`.
            dt: control period (s), used to integrate the force error.
            lambda_d: desired push (N); defaults to ``config.desired_force``.
            dlambda_d: desired push rate (N/s).
            ddlambda_d: desired push second derivative (N/s^2).
            ddr_d: (5,) desired motion acceleration (m/s^2, rad/s^2).

        Returns:
            (6,) task acceleration ``alpha`` (m/s^2, rad/s^2), base frame.
        """
        lam_d = self.config.desired_force if lambda_d is None else lambda_d
        if self.k_i > 0.0:
            self.integral += (lam_d - lam) * dt
            if self.integral_limit is not None:
                self.integral = float(np.clip(self.integral, -self.integral_limit, self.integral_limit))
        alpha_v = motion_acceleration(r_err, v_err, self.K_r, self.D_r, ddr_d)
        f_lambda = force_command(
            lam_d, lam, dlambda_d, dlam, self.k_lambda, self.d_lambda, ddlambda_d, self.k_i, self.integral
        )
        C_prime = projected_compliance(self.S_v, Lambda, self.C)
        return hfmc_acceleration(self.S_v, self.S_f, C_prime, alpha_v, f_lambda)
