"""Energy tank for passive variable stiffness (SPEC 1.4).

A virtual spring ``f = K dx`` with diagonal, time-varying K stores
``V = 1/2 dx^T K dx`` (J). Changing K by ``dK`` at a fixed deflection ``dx``
changes V by ``1/2 dx^T dK dx``: a stiffness increase injects energy into the
closed loop, which is how a learned stiffness profile can break passivity.

The tank keeps the books:

* it is filled by the power the controller's damper dissipates,
  ``v^T D v`` (W), and never holds more than ``ceiling`` (J);
* every stiffness increase is paid from it; a stiffness decrease returns
  ``1/2 dx^T |dK| dx`` to it (capped at ``ceiling``) and is always applied;
* if paying for the requested increases would take it below ``floor`` (J), the
  increases (the axes whose change costs energy) are scaled by a common factor
  in [0, 1] so that the tank lands exactly at the floor.

So the energy the spring gains from stiffness changes never exceeds what the
tank received from the damper plus its initial excess over the floor.

Conventions: ``dx = x_r - x`` is the spring deflection (m) and ``v`` the velocity
across the damper (m/s), both per stiffness axis in the same frame as the
diagonal stiffness vector (N/m) and damping vector (N s/m). Arrays broadcast
over leading (batch) dimensions; the last axis indexes the stiffness axes and
the energy has the batch shape.
"""
from __future__ import annotations

from typing import Any, List, Optional, Tuple

import numpy as np

from vilc_tasks.controllers.config import TankConfig

ArrayLike = Any


def spring_energy(K: ArrayLike, dx: ArrayLike) -> np.ndarray:
    """Energy ``1/2 sum_i K_i dx_i^2`` (J) of a diagonal spring, K in N/m and dx in m."""
    K = np.asarray(K, dtype=float)
    dx = np.asarray(dx, dtype=float)
    return 0.5 * np.sum(K * dx * dx, axis=-1)


def damper_power(D: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Power ``sum_i D_i v_i^2`` (W) dissipated by a diagonal damper, D in N s/m and v in m/s."""
    D = np.asarray(D, dtype=float)
    v = np.asarray(v, dtype=float)
    return np.sum(D * v * v, axis=-1)


def tank_step(
    energy: ArrayLike,
    K_prev: ArrayLike,
    K_des: ArrayLike,
    dx: ArrayLike,
    v: ArrayLike,
    D: ArrayLike,
    dt: float,
    floor: float,
    ceiling: float,
) -> Tuple[np.ndarray, np.ndarray]:
    """One step of the tank: harvest damping, then pay for (or limit) the stiffness change.

    Args:
        energy: (...) tank energy before the step (J).
        K_prev: (..., n) stiffness applied in the previous step (N/m), >= 0.
        K_des: (..., n) requested stiffness (N/m), >= 0.
        dx: (..., n) current spring deflection ``x_r - x`` (m).
        v: (..., n) velocity across the damper over the last step (m/s).
        D: (..., n) damping that acted over the last step (N s/m), >= 0.
        dt: step length (s).
        floor: energy the tank may never go below (J).
        ceiling: maximum stored energy (J).

    Returns:
        ``(K_applied, energy_new)``: the stiffness to apply (N/m), equal to
        ``K_des`` on every axis whose change costs no energy and to
        ``K_prev + s (K_des - K_prev)`` with a common ``s`` in [0, 1] on the
        others; and the tank energy after the step (J), in [floor, ceiling]
        whenever the input energy was at least ``floor``.
    """
    if floor > ceiling:
        raise ValueError(f"floor {floor} J exceeds ceiling {ceiling} J")
    K_prev = np.asarray(K_prev, dtype=float)
    K_des = np.asarray(K_des, dtype=float)
    dx = np.asarray(dx, dtype=float)
    harvested = np.maximum(damper_power(D, v), 0.0) * dt
    filled = np.minimum(np.asarray(energy, dtype=float) + harvested, ceiling)

    dK = K_des - K_prev
    cost = 0.5 * dK * dx * dx
    paid = np.where(cost > 0.0, cost, 0.0)
    refund = np.where(cost < 0.0, -cost, 0.0)
    need = np.sum(paid, axis=-1)
    back = np.sum(refund, axis=-1)
    budget = filled - floor + back
    safe_need = np.where(need > 0.0, need, 1.0)
    limited = need > budget
    scale = np.where(limited, np.clip(budget / safe_need, 0.0, 1.0), 1.0)

    dK_applied = np.where(cost > 0.0, scale[..., None] * dK, dK)
    K_applied = K_prev + dK_applied
    spent = scale * need - back
    energy_new = np.minimum(filled - spent, ceiling)
    energy_new = np.where(limited & (budget >= 0.0), floor, energy_new)
    return K_applied, energy_new


class EnergyTank:
    """Stateful energy tank built from :class:`TankConfig`; logs its energy.

    Args:
        config: tank settings (initial, floor, ceiling in J).
        K_init: (..., n) stiffness applied before the first step (N/m). ``None``
            takes the first requested stiffness as the initial condition: it is
            applied unchanged and costs nothing, since it sets the spring's
            initial energy rather than changing it.
    """

    def __init__(self, config: TankConfig, K_init: Optional[ArrayLike] = None) -> None:
        self.config = config
        self.reset(K_init)

    def reset(self, K_init: Optional[ArrayLike] = None) -> None:
        """Refill the tank to ``config.initial`` (J) and set the previous stiffness (N/m).

        With ``K_init=None`` the next requested stiffness is taken as the initial condition.
        """
        self.K: Optional[np.ndarray] = None if K_init is None else np.array(K_init, dtype=float)
        self.energy: Any = self._full(self.K)
        self.history: List[Any] = [self._copy(self.energy)]

    def _full(self, K: Optional[np.ndarray]) -> Any:
        if K is not None and K.ndim > 1:
            return np.full(K.shape[:-1], float(self.config.initial))
        return float(self.config.initial)

    @staticmethod
    def _copy(energy: Any) -> Any:
        return energy.copy() if isinstance(energy, np.ndarray) else float(energy)

    def step(self, K_des: ArrayLike, dx: ArrayLike, v: ArrayLike, D: ArrayLike, dt: float) -> np.ndarray:
        """Apply the tank to a requested stiffness; see :func:`tank_step`.

        Args:
            K_des: (..., n) requested diagonal stiffness (N/m).
            dx: (..., n) spring deflection ``x_r - x`` (m).
            v: (..., n) velocity across the damper (m/s); its sign does not matter.
            D: (..., n) damping that acted over the last step (N s/m).
            dt: step length (s).

        Returns:
            The stiffness to apply (N/m); the new energy (J) is in ``self.energy``
            and appended to ``self.history``.
        """
        if self.K is None:
            self.K = np.array(K_des, dtype=float)
            if self.K.ndim > 1 and not isinstance(self.energy, np.ndarray):
                self.energy = self._full(self.K)
        K_applied, energy = tank_step(
            self.energy, self.K, K_des, dx, v, D, dt, self.config.floor, self.config.ceiling
        )
        self.K = K_applied
        self.energy = energy if np.ndim(energy) else float(energy)
        self.history.append(self._copy(self.energy))
        return K_applied
