"""External wrench at the end-effector from a wrist force/torque sensor.

Convention of the public API: ``f_ext`` is the force the *environment exerts
on the robot*, in the world frame (a push along +x reads +x), with the weight
and the inertial force of everything rigidly attached below the sensor (the
gripper or cup, its fingers) removed. The control laws use the opposite sign;
:func:`to_control_convention` is the one place the sign flips.
"""
from __future__ import annotations

import numpy as np

from vilc_tasks.controllers.linalg import cross3, kernel, mv

GRAVITY = np.array([0.0, 0.0, -9.81])


@kernel
def external_wrench(
    sensor_force: np.ndarray,
    sensor_torque: np.ndarray,
    R_site: np.ndarray,
    p_site: np.ndarray,
    mass: float,
    com: np.ndarray,
    com_acc: np.ndarray,
    p_ref: np.ndarray,
    gravity: np.ndarray = GRAVITY,
) -> tuple[np.ndarray, np.ndarray]:
    """Wrench of the environment on the sensed subtree, world frame, torque about ``p_ref``.

    Newton-Euler on the subtree below the sensor (mass m, centre of mass c):
    the parent exerts (R F_s, R T_s) at the sensor site, gravity m g acts at c, and
    the environment exerts (F, T). Then F = m a_c - R F_s - m g and, about the
    site, T = -R T_s + (c - p_site) x m (a_c - g) (rotational inertia of the
    attachment neglected).

    Args:
        sensor_force, sensor_torque: readings in the site frame: force (N) and torque about
            the site (N m) that the parent body exerts on the subtree.
        R_site: site orientation (3, 3), site -> world.
        p_site: site position (m, world).
        mass: subtree mass (kg).
        com: subtree centre of mass (m, world).
        com_acc: linear acceleration of the centre of mass (m/s^2, world); zeros for static compensation.
        p_ref: point about which the returned torque is expressed (the end-effector site).
    Returns:
        (force (3,), torque (3,)) in N and N m, world frame.
    """
    f_parent = mv(R_site, sensor_force)
    t_parent = mv(R_site, sensor_torque)
    force = mass * (com_acc - gravity) - f_parent
    torque_site = -t_parent + cross3(com - p_site, mass * (com_acc - gravity))
    torque = torque_site + cross3(p_site - p_ref, force)
    return force, torque


def to_control_convention(wrench_env_on_robot: np.ndarray) -> np.ndarray:
    """Flip a wrench from env-on-robot (public API) to robot-on-env (control laws)."""
    return -wrench_env_on_robot
