"""Force-tracking control laws on a 1-D point mass pressing on a compliant wall.

Plant: a mass ``m`` (kg) moving along z, a wall occupying z < 0 that pushes back
with ``F_w = max(k_w * pen - d_w * v, 0)`` (N, upward) while penetrating
(``pen = -z`` m), gravity, and a controller realising ``f_c = m alpha + m g + f_ext``
(thesis eq. 6.4 in 1-D) so that the mass follows the commanded acceleration
``alpha``. ``f_ext = -F_w`` is the force the robot exerts on the wall (negative
while pushing down). Semi-implicit Euler at 1 kHz.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vilc_tasks.controllers.adaptive import AdaptiveLaw, adaptive_rates, adaptive_update
from vilc_tasks.controllers.config import HFMCConfig
from vilc_tasks.controllers.hfmc import (
    HFMC,
    compliance_matrix,
    force_multiplier,
    force_rate_estimate,
    hfmc_acceleration,
    motion_projector,
    projected_compliance,
    selection_matrices,
    weighted_pinv,
)

DT = 1e-3
G = 9.81
F_DESIRED = 3.0


def wall_force(z: np.ndarray, v: np.ndarray, k_w: np.ndarray, d_w: np.ndarray) -> np.ndarray:
    """Upward force (N) of the wall on the mass; zero when not in contact or when it would pull."""
    pen = -z
    return np.where(pen > 0.0, np.maximum(k_w * pen - d_w * v, 0.0), 0.0)


def plant_step(z, v, alpha, F_w, m_model, m_true):
    """Advance the mass one step under the model-based controller; returns (z, v)."""
    f_ext = -F_w
    f_c = m_model * alpha + m_model * G + f_ext
    a = (f_c - m_true * G + F_w) / m_true
    v = v + a * DT
    z = z + v * DT
    return z, v


def simulate_adaptive_vic(k_w, d_w, gamma_p, gamma_d, T=5.0, z_ref=-0.02, K0=20.0, M=1.0, z0=0.002):
    """VIC along z (thesis eq. 6.6) with the adaptive law; vectorised over walls.

    The impedance reference sits ``|z_ref|`` below the undeformed surface and
    starts a soft spring K0 (N/m) just above it. Returns force, K and D histories.
    """
    k_w = np.asarray(k_w, dtype=float)
    shape = k_w.shape
    law = AdaptiveLaw(
        np.full(shape, K0), np.full(shape, 2.0 * np.sqrt(K0 * M)), gamma_p, gamma_d, (20.0, 2000.0), (1.0, 200.0)
    )
    z = np.full(shape, z0)
    v = np.zeros(shape)
    forces, Ks, Ds = [], [], []
    for _ in range(int(round(T / DT))):
        F_w = wall_force(z, v, k_w, d_w)
        f_ext = -F_w
        dx = z_ref - z
        alpha = (law.D * (-v) + law.K * dx - f_ext) / M
        law.step(z - z_ref, v, f_ext - (-F_DESIRED), DT)
        z, v = plant_step(z, v, alpha, F_w, 1.0, 1.0)
        forces.append(F_w)
        Ks.append(law.K)
        Ds.append(law.D)
    return np.array(forces), np.array(Ks), np.array(Ds)


def simulate_hfmc(cfg: HFMCConfig, k_w: float, d_w: float, T: float, payload: float = 0.0, m: float = 1.0):
    """HFMC (full 6-D law, only z moving) on the wall; returns the contact force history (N).

    ``payload`` (kg) is mass the controller's model does not know about: an
    unmodelled constant downward force ``payload * g``.
    """
    ctrl = HFMC(cfg)
    Lam = np.diag([m, m, m, 0.05, 0.05, 0.05])
    J = np.eye(6)
    z, v = 0.0, 0.0
    forces = []
    for _ in range(int(round(T / DT))):
        F_w = float(wall_force(np.array(z), np.array(v), k_w, d_w))
        f_ext = np.array([0.0, 0.0, -F_w, 0.0, 0.0, 0.0])
        lam = ctrl.force_multiplier(f_ext)
        dlam = ctrl.force_rate(J, np.array([0.0, 0.0, v, 0.0, 0.0, 0.0]))
        alpha = ctrl.step(Lam, np.zeros(5), np.zeros(5), lam, dlam, DT)
        assert np.allclose(alpha[[0, 1, 3, 4, 5]], 0.0)
        z, v = plant_step(z, v, alpha[2], F_w, m, m + payload)
        forces.append(F_w)
    return np.array(forces)


# (a) adaptive VIC ------------------------------------------------------------


def test_adaptive_vic_reaches_and_holds_desired_force_on_soft_and_stiff_walls():
    k_w = np.array([500.0, 5000.0])
    d_w = np.array([5.0, 20.0])
    F, K, D = simulate_adaptive_vic(k_w, d_w, gamma_p=1e-4, gamma_d=5e-2, T=5.0)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(K)) and np.all(np.isfinite(D))
    last = F[-1000:]
    assert np.all(np.abs(last - F_DESIRED) < 0.1), (last.min(axis=0), last.max(axis=0))
    assert np.all((K >= 20.0) & (K <= 2000.0))
    assert np.all((D >= 1.0) & (D <= 200.0))
    # The initial 20 N/m spring pushes well under 1 N: the stiffness had to grow several-fold.
    assert np.all(K[-1] > 5.0 * 20.0)
    # At the fixed point K (x_r - x) = f_ext: K matches the deflection the wall allows.
    pen = F_DESIRED / k_w
    K_expected = F_DESIRED / (0.02 - pen)
    assert np.allclose(K[-1], K_expected, rtol=0.02)


def test_adaptive_vic_without_adaptation_misses_the_force():
    F, K, _ = simulate_adaptive_vic([500.0], [5.0], gamma_p=1e6, gamma_d=1e6, T=2.0)
    assert abs(F[-1, 0] - F_DESIRED) > 1.0
    assert K[-1, 0] == pytest.approx(20.0, rel=1e-3)


def test_adaptive_vic_batched_run_matches_single_runs():
    F_batch, K_batch, _ = simulate_adaptive_vic([500.0, 5000.0], [5.0, 20.0], 1e-4, 5e-2, T=1.0)
    F_soft, K_soft, _ = simulate_adaptive_vic([500.0], [5.0], 1e-4, 5e-2, T=1.0)
    np.testing.assert_allclose(F_batch[:, 0], F_soft[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(K_batch[:, 0], K_soft[:, 0], rtol=1e-12, atol=1e-12)


# (b) HFMC --------------------------------------------------------------------


@pytest.mark.parametrize("k_w,d_w", [(500.0, 5.0), (5000.0, 20.0)])
def test_hfmc_reaches_and_holds_force_with_correct_compliance(k_w, d_w):
    cfg = HFMCConfig(env_stiffness=k_w)
    F = simulate_hfmc(cfg, k_w, d_w, T=3.0)
    assert np.all(np.isfinite(F))
    assert np.all(np.abs(F[-1000:] - F_DESIRED) < 0.1)
    assert np.all(np.abs(F[1500:] - F_DESIRED) < 0.1)


def test_hfmc_steady_state_error_on_soft_surface_and_integral_removes_it():
    """Soft wall (500 N/m) but the default assumed stiffness (5000 N/m), and a 5 g
    payload the model ignores. Without integral action the equilibrium of
    ``alpha_z = 0`` with the disturbance predicts an error
    ``lambda - lambda_d = k_assumed * m_p g / (m K_lambda)``, amplified by the
    wrong (too stiff) compliance; the integral gain drives it to zero.
    """
    k_w, d_w, payload = 500.0, 5.0, 0.005
    base = dict(k_lambda=400.0, d_lambda=20.0)
    cfg_pd = HFMCConfig(**base)
    F_pd = simulate_hfmc(cfg_pd, k_w, d_w, T=8.0, payload=payload)
    predicted = cfg_pd.env_stiffness * payload * G / (1.0 * cfg_pd.k_lambda)
    err_pd = F_pd[-1000:] - F_DESIRED
    assert predicted > 0.3
    assert np.all(np.abs(err_pd - predicted) < 0.05 * predicted)

    F_pid = simulate_hfmc(HFMCConfig(k_i=400.0, **base), k_w, d_w, T=8.0, payload=payload)
    assert np.all(np.isfinite(F_pid))
    assert np.all(np.abs(F_pid[-1000:] - F_DESIRED) < 0.05)

    # With the right compliance the same payload error shrinks by k_assumed / k_w.
    F_right = simulate_hfmc(HFMCConfig(env_stiffness=k_w, **base), k_w, d_w, T=4.0, payload=payload)
    err_right = np.mean(F_right[-500:]) - F_DESIRED
    assert err_right == pytest.approx(predicted * k_w / cfg_pd.env_stiffness, rel=0.05)


# (c) selection and projection math ---------------------------------------------


def _random_inertia(rng: np.random.Generator, batch=()) -> np.ndarray:
    A = rng.normal(size=batch + (6, 6))
    return A @ np.swapaxes(A, -1, -2) + 0.5 * np.eye(6)


def test_selection_matrices_and_weighted_pseudo_inverse():
    S_v, S_f = selection_matrices()
    assert S_v.shape == (6, 5) and S_f.shape == (6, 1)
    np.testing.assert_array_equal(S_v[2], np.zeros(5))
    np.testing.assert_array_equal(S_f[:, 0], [0, 0, -1, 0, 0, 0])
    np.testing.assert_array_equal(S_v.T @ S_f, np.zeros((5, 1)))
    rng = np.random.default_rng(0)
    Lam = _random_inertia(rng)
    S_v_pinv = weighted_pinv(S_v, Lam)
    np.testing.assert_allclose(S_v_pinv @ S_v, np.eye(5), atol=1e-12)
    P_v = motion_projector(S_v, Lam)
    np.testing.assert_allclose(P_v @ P_v, P_v, atol=1e-12)
    np.testing.assert_allclose(P_v @ S_v, S_v, atol=1e-12)
    np.testing.assert_allclose(np.trace(P_v), 5.0, atol=1e-12)


def test_commanded_acceleration_separates_motion_and_force():
    rng = np.random.default_rng(1)
    S_v, S_f = selection_matrices()
    Lam = _random_inertia(rng)
    k_env = 2500.0
    C = compliance_matrix(k_env)
    Cp = projected_compliance(S_v, Lam, C)
    alpha_v = rng.normal(size=5)

    only_motion = hfmc_acceleration(S_v, S_f, Cp, alpha_v, 0.0)
    assert only_motion[2] == 0.0
    np.testing.assert_allclose(only_motion[[0, 1, 3, 4, 5]], alpha_v, atol=1e-15)

    f_lambda = 7.0
    only_force = hfmc_acceleration(S_v, S_f, Cp, np.zeros(5), f_lambda)
    # A larger push command accelerates into the surface (-z) by f_lambda / k_env.
    assert only_force[2] == pytest.approx(-f_lambda / k_env, rel=1e-12)
    # The force part is orthogonal to every motion direction in the kinetic-energy metric.
    np.testing.assert_allclose(S_v.T @ Lam @ only_force, np.zeros(5), atol=1e-12)
    both = hfmc_acceleration(S_v, S_f, Cp, alpha_v, f_lambda)
    np.testing.assert_allclose(both, only_motion + only_force, atol=1e-14)


def test_projection_math_is_batched():
    rng = np.random.default_rng(2)
    S_v, S_f = selection_matrices()
    Lam = _random_inertia(rng, (4,))
    C = compliance_matrix(1000.0)
    Cp = projected_compliance(S_v, Lam, C)
    alpha_v = rng.normal(size=(4, 5))
    f_lambda = rng.normal(size=4)
    alpha = hfmc_acceleration(S_v, S_f, Cp, alpha_v, f_lambda)
    assert alpha.shape == (4, 6)
    for i in range(4):
        single = hfmc_acceleration(S_v, S_f, projected_compliance(S_v, Lam[i], C), alpha_v[i], f_lambda[i])
        np.testing.assert_allclose(alpha[i], single, atol=1e-12)


def test_force_multiplier_and_rate_estimate_signs():
    rng = np.random.default_rng(3)
    _, S_f = selection_matrices()
    f_ext = np.array([0.4, -0.2, -3.0, 0.01, 0.0, 0.02])
    assert force_multiplier(f_ext, S_f) == pytest.approx(3.0)
    k_env = 4000.0
    K_env = np.zeros((6, 6))
    K_env[2, 2] = k_env
    J = rng.normal(size=(6, 7))
    qdot = rng.normal(size=7)
    v_z = (J @ qdot)[2]
    est = force_rate_estimate(J, qdot, S_f, K_env)
    assert est == pytest.approx(-k_env * v_z, rel=1e-12)
    assert force_rate_estimate(J, qdot, S_f, K_env, W=compliance_matrix(k_env)) == pytest.approx(est, rel=1e-12)
    batched = force_rate_estimate(np.stack([J, 2 * J]), np.stack([qdot, qdot]), S_f, K_env)
    np.testing.assert_allclose(batched, [est, 2 * est], rtol=1e-12)



def test_hfmc_multiplier_and_rate_rows_match_the_functions():
    """The controller's precomputed rows give the functions' lambda and dlambda (with its C weight)."""
    rng = np.random.default_rng(4)
    ctrl = HFMC(HFMCConfig(env_stiffness=2500.0))
    for _ in range(3):
        f_ext, J, qdot = rng.normal(size=6), rng.normal(size=(6, 7)), rng.normal(size=7)
        assert ctrl.force_multiplier(f_ext) == pytest.approx(float(force_multiplier(f_ext, ctrl.S_f)), rel=1e-12)
        expected = float(force_rate_estimate(J, qdot, ctrl.S_f, ctrl.K_env, ctrl.C))
        assert ctrl.force_rate(J, qdot) == pytest.approx(expected, rel=1e-12)


# (d) adaptive update: bounds, signs, batching --------------------------------


def test_adaptive_rates_signs_drive_force_toward_target():
    # Pushing down too weakly: reference below the contact (E > 0), f_ext = -1 N, f_d = -3 N.
    dk, _ = adaptive_rates(0.01, 0.0, -1.0 - (-3.0), 1e-3, 1e-2)
    assert dk > 0.0
    # Pushing too hard: the stiffness must relax.
    dk, _ = adaptive_rates(0.01, 0.0, -5.0 - (-3.0), 1e-3, 1e-2)
    assert dk < 0.0


def test_adaptive_update_is_clipped_to_bounds():
    K, D = adaptive_update(100.0, 10.0, 1.0, 1.0, 1e3, 1e-4, 1e-4, 0.01, (20.0, 2000.0), (1.0, 200.0))
    assert K == 2000.0 and D == 200.0
    K, D = adaptive_update(100.0, 10.0, 1.0, 1.0, -1e3, 1e-4, 1e-4, 0.01, (20.0, 2000.0), (1.0, 200.0))
    assert K == 20.0 and D == 1.0


def test_adaptive_update_batched_numpy_and_torch():
    rng = np.random.default_rng(4)
    shape = (5, 3)
    K = rng.uniform(50, 500, shape)
    D = rng.uniform(5, 50, shape)
    e = rng.normal(0, 0.02, shape)
    de = rng.normal(0, 0.1, shape)
    e_f = rng.normal(0, 5, shape)
    gamma_p = np.array([1e-4, 1e-3, 1e-2])
    k_lo = np.array([20.0, 30.0, 40.0])
    dt = 1.0
    args = (1e-2, dt, (k_lo, 1000.0), (1.0, 60.0))
    K_new, D_new = adaptive_update(K, D, e, de, e_f, gamma_p, *args)
    assert K_new.shape == shape and D_new.shape == shape
    for i in range(shape[0]):
        for j in range(shape[1]):
            k1, d1 = adaptive_update(
                K[i, j], D[i, j], e[i, j], de[i, j], e_f[i, j], gamma_p[j], 1e-2, dt, (k_lo[j], 1000.0), (1.0, 60.0)
            )
            assert K_new[i, j] == pytest.approx(k1, rel=1e-12)
            assert D_new[i, j] == pytest.approx(d1, rel=1e-12)
    assert np.all(K_new >= k_lo) and np.all(K_new <= 1000.0)
    assert np.any(K_new == 1000.0) and np.any(K_new == k_lo)
    assert np.any(D_new == 60.0) and np.any(D_new == 1.0)

    t = [torch.as_tensor(a, dtype=torch.float64) for a in (K, D, e, de, e_f, gamma_p, k_lo)]
    K_t, D_t = adaptive_update(t[0], t[1], t[2], t[3], t[4], t[5], 1e-2, dt, (t[6], 1000.0), (1.0, 60.0))
    assert isinstance(K_t, torch.Tensor) and isinstance(D_t, torch.Tensor)
    np.testing.assert_allclose(K_t.numpy(), K_new, rtol=1e-12)
    np.testing.assert_allclose(D_t.numpy(), D_new, rtol=1e-12)


def test_adaptive_law_rejects_inverted_bounds_and_nonpositive_gammas():
    with pytest.raises(ValueError):
        AdaptiveLaw(100.0, 10.0, 1e-3, 1e-2, (200.0, 100.0), (1.0, 10.0))
    with pytest.raises(ValueError):
        AdaptiveLaw(100.0, 10.0, 0.0, 1e-2, (20.0, 100.0), (1.0, 10.0))
