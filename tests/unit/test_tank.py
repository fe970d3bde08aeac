"""Energy tank for variable stiffness: limits injection, respects its floor, passes what it can pay."""
from __future__ import annotations

import numpy as np
import pytest

from vilc_tasks.controllers.config import TankConfig
from vilc_tasks.controllers.tank import EnergyTank, damper_power, spring_energy, tank_step


def _ramp(K0: np.ndarray, K1: np.ndarray, n: int) -> np.ndarray:
    return K0 + (K1 - K0) * np.linspace(0.0, 1.0, n + 1)[1:, None]


def test_fast_stiffness_ramp_is_limited_and_tank_lands_on_floor():
    cfg = TankConfig(initial=1.0, floor=0.05, ceiling=5.0)
    K0 = np.array([100.0, 100.0, 100.0])
    K1 = np.array([2000.0, 2000.0, 100.0])
    dx = np.array([0.05, 0.0, 0.05])
    tank = EnergyTank(cfg, K0)
    for K_des in _ramp(K0, K1, 100):
        K = tank.step(K_des, dx, np.zeros(3), np.full(3, 20.0), 1e-3)
    requested_injection = float(spring_energy(K1, dx) - spring_energy(K0, dx))
    assert requested_injection > cfg.initial - cfg.floor
    # x is deflected and gets limited; y has no deflection, its increase is free; z is unchanged.
    assert K[0] < K1[0]
    assert K[1] == K1[1] and K[2] == K1[2]
    assert tank.energy == pytest.approx(cfg.floor, abs=1e-12)
    injected = float(spring_energy(K, dx) - spring_energy(K0, dx))
    assert injected == pytest.approx(cfg.initial - cfg.floor, rel=1e-9)
    assert K[0] == pytest.approx(K0[0] + (cfg.initial - cfg.floor) / (0.5 * dx[0] ** 2), rel=1e-9)
    assert min(tank.history) >= cfg.floor


def test_enough_energy_passes_requested_profile_unchanged():
    cfg = TankConfig(initial=5.0, floor=0.05, ceiling=5.0)
    K0 = np.array([100.0, 100.0, 100.0])
    K1 = np.array([1000.0, 800.0, 300.0])
    dx = np.array([0.05, -0.03, 0.02])
    tank = EnergyTank(cfg, K0)
    profile = _ramp(K0, K1, 50)
    for K_des in profile:
        K = tank.step(K_des, dx, np.zeros(3), np.zeros(3), 1e-3)
        np.testing.assert_array_equal(K, K_des)
    cost = float(spring_energy(K1, dx) - spring_energy(K0, dx))
    assert tank.energy == pytest.approx(cfg.initial - cost, rel=1e-12)


def test_decreases_are_always_allowed_and_refund_the_tank():
    cfg = TankConfig(initial=0.05, floor=0.05, ceiling=5.0)
    K0 = np.array([1500.0, 900.0, 400.0])
    dx = np.array([0.04, 0.02, -0.01])
    tank = EnergyTank(cfg, K0)
    K_up = tank.step(K0 + 500.0, dx, np.zeros(3), np.zeros(3), 1e-3)
    np.testing.assert_array_equal(K_up, K0)
    K_des = np.array([200.0, 100.0, 50.0])
    K = tank.step(K_des, dx, np.zeros(3), np.zeros(3), 1e-3)
    np.testing.assert_array_equal(K, K_des)
    refund = float(spring_energy(K0, dx) - spring_energy(K_des, dx))
    assert tank.energy == pytest.approx(cfg.floor + refund, rel=1e-12)


def test_damping_fills_the_tank_up_to_its_ceiling():
    cfg = TankConfig(initial=0.05, floor=0.05, ceiling=0.5)
    D = np.array([30.0, 30.0, 30.0])
    v = np.array([0.2, -0.1, 0.0])
    tank = EnergyTank(cfg, np.full(3, 300.0))
    tank.step(np.full(3, 300.0), np.zeros(3), v, D, 0.01)
    assert tank.energy == pytest.approx(0.05 + float(damper_power(D, v)) * 0.01, rel=1e-12)
    for _ in range(1000):
        tank.step(np.full(3, 300.0), np.zeros(3), v, D, 0.01)
    assert tank.energy == pytest.approx(cfg.ceiling)
    assert max(tank.history) <= cfg.ceiling


def test_long_random_profile_never_drops_below_floor_and_balances_energy():
    rng = np.random.default_rng(0)
    cfg = TankConfig(initial=0.5, floor=0.1, ceiling=2.0)
    n_steps, dt = 8000, 1e-3
    K_prev = np.full(3, 300.0)
    tank = EnergyTank(cfg, K_prev)
    K_des_all = rng.uniform(20.0, 2000.0, (n_steps, 3))
    dx_all = rng.normal(0.0, 0.03, (n_steps, 3))
    v_all = rng.normal(0.0, 0.05, (n_steps, 3))
    D_all = rng.uniform(0.0, 20.0, (n_steps, 3))
    limited = 0
    for K_des, dx, v, D in zip(K_des_all, dx_all, v_all, D_all):
        e_before = tank.energy
        K = tank.step(K_des, dx, v, D, dt)
        assert np.all(np.isfinite(K))
        # Applied changes go the requested way and never overshoot it.
        lo, hi = np.minimum(K_prev, K_des), np.maximum(K_prev, K_des)
        assert np.all((K >= lo - 1e-9) & (K <= hi + 1e-9))
        limited += int(np.any(np.abs(K - K_des) > 1e-9))
        # Bookkeeping: harvest above the ceiling is discarded, then the stiffness change is paid exactly.
        change = 0.5 * np.sum((K - K_prev) * dx * dx)
        filled = min(e_before + damper_power(D, v) * dt, cfg.ceiling)
        assert tank.energy == pytest.approx(min(filled - change, cfg.ceiling), abs=1e-9)
        K_prev = K
    history = np.array(tank.history)
    assert history.min() >= cfg.floor - 1e-12
    assert history.max() <= cfg.ceiling + 1e-12
    assert limited > 100


def test_tank_step_is_batched():
    rng = np.random.default_rng(1)
    energy = np.array([0.06, 1.0, 3.0, 0.5])
    K_prev = rng.uniform(100, 500, (4, 3))
    K_des = rng.uniform(100, 2000, (4, 3))
    dx = rng.normal(0, 0.05, (4, 3))
    v = rng.normal(0, 0.1, (4, 3))
    D = rng.uniform(0, 30, (4, 3))
    K_b, e_b = tank_step(energy, K_prev, K_des, dx, v, D, 1e-3, 0.05, 5.0)
    assert K_b.shape == (4, 3) and e_b.shape == (4,)
    for i in range(4):
        K_i, e_i = tank_step(energy[i], K_prev[i], K_des[i], dx[i], v[i], D[i], 1e-3, 0.05, 5.0)
        np.testing.assert_allclose(K_b[i], K_i, rtol=1e-12)
        assert e_b[i] == pytest.approx(float(e_i), rel=1e-12)
    assert np.all(e_b >= 0.05)


def _oscillator(use_tank: bool, T: float = 20.0, dt: float = 1e-3):
    """Unit mass on a virtual spring whose stiffness is switched to pump energy.

    Stiff while moving toward the reference (the spring does positive work),
    soft while moving away (it takes energy back): each switch to stiff at a
    turning point injects 1/2 x^2 (K_hi - K_lo). Returns the mechanical and
    tank energy histories (J) and the tank config.
    """
    m, K_lo, K_hi, D = 1.0, 50.0, 400.0, 0.05
    cfg = TankConfig(initial=0.2, floor=0.05, ceiling=1.0)
    tank = EnergyTank(cfg, np.array([K_lo]))
    x, v, K = np.array([0.05]), np.array([0.0]), np.array([K_lo])
    energies, stored = [], []
    for _ in range(int(T / dt)):
        K_des = np.where(x * v < 0.0, K_hi, K_lo)
        K = tank.step(K_des, -x, v, np.array([D]), dt) if use_tank else K_des
        a = (-K * x - D * v) / m
        v = v + a * dt
        x = x + v * dt
        energies.append(float(0.5 * m * v[0] ** 2 + 0.5 * K[0] * x[0] ** 2))
        stored.append(float(tank.energy))
    return np.array(energies), np.array(stored), cfg


def test_tank_keeps_a_stiffness_pumping_oscillator_passive():
    e_free, _, _ = _oscillator(use_tank=False, T=10.0)
    e_mech, e_tank, cfg = _oscillator(use_tank=True, T=10.0)
    e0 = 0.5 * 50.0 * 0.05 ** 2
    # Without the tank the switching profile pumps energy without bound.
    assert e_free.max() > 1e3 * e0
    # With it, mechanical plus tank energy never exceeds what was there at the start:
    # the damper only moves energy from the oscillator into the tank. The 2 % slack is
    # the O(dt) energy error of semi-implicit Euler (about 1.5 % here, halving with dt).
    assert np.max(e_mech + e_tank) <= 1.02 * (e0 + cfg.initial)
    # The tank's budget did reach the oscillator.
    assert e_mech.max() > 2.0 * e0
    assert e_tank.min() >= cfg.floor - 1e-12
    # The pumping was really attempted and really limited: the tank hit its floor.
    assert e_tank.min() == pytest.approx(cfg.floor, abs=1e-9)


def test_tank_without_initial_stiffness_takes_first_request_as_initial_condition():
    cfg = TankConfig(initial=0.1, floor=0.05, ceiling=1.0)
    tank = EnergyTank(cfg)
    dx = np.array([0.1, 0.1, 0.1])
    K_first = tank.step(np.full(3, 1500.0), dx, np.zeros(3), np.zeros(3), 1e-3)
    np.testing.assert_array_equal(K_first, np.full(3, 1500.0))
    assert tank.energy == pytest.approx(cfg.initial)
    K_next = tank.step(np.full(3, 2000.0), dx, np.zeros(3), np.zeros(3), 1e-3)
    assert np.all(K_next < 2000.0)
    assert tank.energy == pytest.approx(cfg.floor, abs=1e-12)
    tank.reset()
    assert tank.energy == cfg.initial and tank.history == [cfg.initial] and tank.K is None
