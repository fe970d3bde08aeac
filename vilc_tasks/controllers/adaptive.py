"""Adaptive stiffness and damping law for force tracking along one axis (SPEC 1.2).

Thesis eq. 9.1 reduced to one axis (eq. 9.17-9.18), with M constant::

    d(Delta D)/dt = gamma_D^-1 * dE/dt * E_f
    d(Delta K)/dt = gamma_P^-1 * E     * E_f

Sign conventions (the same as the control law of SPEC 1.1):

* ``E = x - x_r`` is the position error (m) of the end-effector with respect to
  its impedance reference on the adapted axis, ``dE/dt = v - v_r`` (m/s).
* ``E_f = f_ext - f_d`` (N), where ``f_ext`` is the force the ROBOT exerts on the
  ENVIRONMENT (thesis convention, minus what a force sensor on the robot reads
  as the push it receives) and ``f_d`` the desired value of that same quantity.
  A robot pressing down on a surface has ``f_ext_z < 0``, so tracking a 3 N push
  means ``f_d = -3 N``. The simulator adapter converts the public
  environment-on-robot force once, before calling this module.

Why the signs converge: at rest the impedance law gives ``K (x_r - x) = f_ext``,
i.e. ``f_ext = -K E``. When pushing down the reference lies below the contact,
so ``E > 0``. Too weak a push (``|f_ext| < |f_d|``) gives ``E_f > 0`` and hence
``dK/dt > 0``: the spring stiffens and pushes harder; too strong a push gives
``E_f < 0`` and the stiffness decreases. The fixed point is ``E_f = 0``.

Units: with K in N/m and D in N s/m, gamma_P is in m^2 s and gamma_D in m^2 / s
(larger gamma = slower adaptation).

All functions are pure, use only arithmetic operators plus a clip, and
broadcast over arrays of any leading shape (numpy arrays or torch tensors).
"""
from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

ArrayLike = Any
Bounds = Tuple[ArrayLike, ArrayLike]


def _clip(x: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> ArrayLike:
    """Clip ``x`` to ``[lo, hi]`` elementwise for numpy values or torch tensors."""
    if hasattr(x, "clamp"):
        as_tensor = getattr(x, "new_tensor")
        lo_t = lo if hasattr(lo, "clamp") else as_tensor(lo)
        hi_t = hi if hasattr(hi, "clamp") else as_tensor(hi)
        return x.clamp(min=lo_t, max=hi_t)
    return np.clip(x, lo, hi)


def adaptive_rates(
    e: ArrayLike,
    de: ArrayLike,
    e_f: ArrayLike,
    gamma_p: ArrayLike,
    gamma_d: ArrayLike,
) -> Tuple[ArrayLike, ArrayLike]:
    """Right-hand side of the adaptive law (thesis eq. 9.18).

    Args:
        e: position error ``E = x - x_r`` on the adapted axis (m).
        de: its rate ``dE/dt = v - v_r`` (m/s).
        e_f: force error ``E_f = f_ext - f_d`` (N), with ``f_ext`` and ``f_d``
            the force the robot exerts on the environment.
        gamma_p: stiffness adaptation constant gamma_P (m^2 s), > 0.
        gamma_d: damping adaptation constant gamma_D (m^2 / s), > 0.

    Returns:
        ``(dK/dt, dD/dt)`` in N/(m s) and N/m, broadcast to a common shape.
    """
    dk = e * e_f / gamma_p
    dd = de * e_f / gamma_d
    return dk, dd


def adaptive_update(
    K: ArrayLike,
    D: ArrayLike,
    e: ArrayLike,
    de: ArrayLike,
    e_f: ArrayLike,
    gamma_p: ArrayLike,
    gamma_d: ArrayLike,
    dt: float,
    k_bounds: Bounds,
    d_bounds: Bounds,
) -> Tuple[ArrayLike, ArrayLike]:
    """One explicit-Euler step of the adaptive law, clipped to the bounds.

    Unbounded adaptation can drive K and D to values where the closed loop goes
    unstable (thesis section 9.2), so both are clipped after every step.

    Args:
        K: current stiffness on the adapted axis (N/m), any shape.
        D: current damping on the adapted axis (N s/m), broadcastable with ``K``.
        e: position error ``E = x - x_r`` (m).
        de: position-error rate ``dE/dt`` (m/s).
        e_f: force error ``E_f = f_ext - f_d`` (N), robot-on-environment convention.
        gamma_p: gamma_P (m^2 s), > 0.
        gamma_d: gamma_D (m^2 / s), > 0.
        dt: step length (s).
        k_bounds: ``(K_min, K_max)`` (N/m), scalars or broadcastable arrays.
        d_bounds: ``(D_min, D_max)`` (N s/m), scalars or broadcastable arrays.

    Returns:
        ``(K_new, D_new)`` with the same array type as the inputs.
    """
    dk, dd = adaptive_rates(e, de, e_f, gamma_p, gamma_d)
    K_new = _clip(K + dt * dk, k_bounds[0], k_bounds[1])
    D_new = _clip(D + dt * dd, d_bounds[0], d_bounds[1])
    return K_new, D_new


class AdaptiveLaw:
    """Holds the adapted stiffness and damping of one axis (or a batch of them).

    Args:
        K0: initial stiffness (N/m).
        D0: initial damping (N s/m).
        gamma_p: gamma_P (m^2 s).
        gamma_d: gamma_D (m^2 / s).
        k_bounds: stiffness bounds (N/m).
        d_bounds: damping bounds (N s/m).
    """

    def __init__(
        self,
        K0: ArrayLike,
        D0: ArrayLike,
        gamma_p: ArrayLike,
        gamma_d: ArrayLike,
        k_bounds: Bounds,
        d_bounds: Bounds,
    ) -> None:
        for name, (lo, hi) in (("k_bounds", k_bounds), ("d_bounds", d_bounds)):
            if np.any(np.asarray(lo) > np.asarray(hi)):
                raise ValueError(f"{name}: lower bound {lo} exceeds upper bound {hi}")
        if np.any(np.asarray(gamma_p) <= 0) or np.any(np.asarray(gamma_d) <= 0):
            raise ValueError(f"gamma_p and gamma_d must be > 0, got {gamma_p}, {gamma_d}")
        self.k_bounds = k_bounds
        self.d_bounds = d_bounds
        self.gamma_p = gamma_p
        self.gamma_d = gamma_d
        self.K = _clip(np.asarray(K0, dtype=float) if not hasattr(K0, "clamp") else K0, *k_bounds)
        self.D = _clip(np.asarray(D0, dtype=float) if not hasattr(D0, "clamp") else D0, *d_bounds)

    def set_gammas(self, gamma_p: ArrayLike, gamma_d: ArrayLike) -> None:
        """Change the adaptation constants gamma_P (m^2 s) and gamma_D (m^2 / s)."""
        if np.any(np.asarray(gamma_p) <= 0) or np.any(np.asarray(gamma_d) <= 0):
            raise ValueError(f"gamma_p and gamma_d must be > 0, got {gamma_p}, {gamma_d}")
        self.gamma_p = gamma_p
        self.gamma_d = gamma_d

    def step(
        self,
        e: ArrayLike,
        de: ArrayLike,
        e_f: ArrayLike,
        dt: float,
        gamma_p: Optional[ArrayLike] = None,
        gamma_d: Optional[ArrayLike] = None,
    ) -> Tuple[ArrayLike, ArrayLike]:
        """Advance K and D by ``dt`` (s); see :func:`adaptive_update` for the arguments.

        Returns:
            The new ``(K, D)`` (N/m, N s/m), also stored on the instance.
        """
        gp = self.gamma_p if gamma_p is None else gamma_p
        gd = self.gamma_d if gamma_d is None else gamma_d
        self.K, self.D = adaptive_update(
            self.K, self.D, e, de, e_f, gp, gd, dt, self.k_bounds, self.d_bounds
        )
        return self.K, self.D
