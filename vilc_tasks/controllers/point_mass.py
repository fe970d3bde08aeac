"""The ideal closed loop of the impedance law: a point mass per world axis.

Per axis the end-effector obeys the impedance law of thesis eq. 6.5,

    M a = K (x_goal - x) - D v + f_ext,    D = 2 sqrt(K M)  (critical damping),

with f_ext the force the environment exerts on the end-effector (N, world frame: the sign
of the public API, not that of :mod:`vilc_tasks.controllers.vic`). It is what the laws
achieve when the inertia shaping is exact: the model MPVIC plans with when told the
dynamics, and the dynamics of :class:`~vilc_tasks.toys.impedance.ImpedanceToy`.
"""
from __future__ import annotations

from typing import Any, Tuple

from vilc_tasks.controllers.vic import critical_damping

Array = Any  # numpy array or torch tensor


def impedance_step(
    pos: Array,
    vel: Array,
    f_ext: Array,
    goal: Array,
    K: Array,
    mass: float = 1.0,
    dt: float = 0.1,
    substeps: int = 10,
) -> Tuple[Array, Array]:
    """Advance the critically damped impedance loop by ``dt`` seconds, f_ext and K held.

    All arrays broadcast over leading batch dimensions, axes last (numpy or torch).

    Args:
        pos: end-effector position x (m), (..., d).
        vel: end-effector velocity v (m/s), (..., d).
        f_ext: force of the environment on the end-effector (N), (..., d).
        goal: impedance reference x_goal (m), (..., d).
        K: diagonal stiffness (N/m), (..., d).
        mass: apparent mass M (kg), the same on every axis.
        dt: step length (s).
        substeps: semi-implicit Euler substeps per step.

    Returns:
        (pos, vel) after ``dt``.
    """
    h = dt / substeps
    D = critical_damping(K, mass)
    for _ in range(substeps):
        acc = (K * (goal - pos) - D * vel + f_ext) / mass
        vel = vel + h * acc
        pos = pos + h * vel
    return pos, vel
