"""VIC math and configs: no simulator."""
import json

import numpy as np
import pytest

from vilc_tasks.controllers import ConfigError, VICConfig, config_path, load_config, vic


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match="stifness_max"):
        VICConfig.from_dict({"stifness_max": 100.0})


def test_negative_bound_and_inverted_bounds_rejected():
    with pytest.raises(ConfigError, match="stiffness_min"):
        VICConfig(stiffness_min=-1.0, stiffness=10.0)
    with pytest.raises(ConfigError, match="exceeds"):
        VICConfig(stiffness_min=500.0, stiffness_max=100.0, stiffness=200.0)


def test_load_config_names_and_overrides():
    cfg = load_config("vic", stiffness_max=1500.0)
    arm = cfg["body_parts"]["right"]
    assert cfg["type"] == "VILC" and arm["type"] == "VIC" and arm["stiffness_max"] == [1500.0] * 3
    with pytest.raises(ConfigError, match="valid names"):
        load_config("osc")
    with pytest.raises(ConfigError, match="unknown key"):
        load_config("vic", stiffnes=3.0)
    for name in ("vic", "vic_force", "hfmc"):
        with open(config_path(name)) as f:
            raw = json.load(f)
        assert "arms" in raw["body_parts"]  # robosuite's own file layout


def test_action_stiffness_map_roundtrip_and_clip():
    lo, hi = np.array([20.0, 50.0]), np.array([2000.0, 500.0])
    K = np.array([700.0, 123.0])
    assert np.allclose(vic.action_to_stiffness(vic.stiffness_to_action(K, lo, hi), lo, hi), K)
    assert np.allclose(vic.action_to_stiffness(np.array([-3.0, 3.0]), lo, hi), [20.0, 500.0])


def test_equilibrium_is_hookes_law_with_thesis_sign():
    """At rest alpha = 0 gives K (x_r - x) = f_ext: a push of +f (f_ext = -f) moves x by +f/K."""
    K, M = np.array([300.0, 800.0, 1500.0]), np.ones(3)
    push = np.array([10.0, -5.0, 3.0])
    f_ext = -push  # robot-on-environment
    x_r = np.zeros(3)
    x = x_r + push / K
    alpha = vic.impedance_acceleration(x_r - x, np.zeros(3), K, vic.critical_damping(K, M), M, f_ext)
    assert np.allclose(alpha, 0.0)


def test_closed_loop_critical_damping_no_overshoot():
    """Integrating ddx = alpha for a reference step shows no overshoot (batched over K)."""
    K = np.array([50.0, 500.0, 2000.0])
    M = np.ones(3)
    D = vic.critical_damping(K, M)
    x, v, dt = np.zeros(3), np.zeros(3), 1e-4
    peak = np.zeros(3)
    for _ in range(20000):
        a = vic.impedance_acceleration(0.05 - x, -v, K, D, M, 0.0)
        v = v + dt * a
        x = x + dt * v
        peak = np.maximum(peak, x)
    assert np.all(peak < 0.05 * 1.001) and np.allclose(x, 0.05, atol=1e-4)


def test_task_space_inertia_matches_definition():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(7, 7))
    H = A @ A.T + 7 * np.eye(7)
    J = rng.normal(size=(6, 7))
    Lam, Jbar = vic.task_space_inertia(H, J)
    assert np.allclose(Lam, np.linalg.inv(J @ np.linalg.inv(H) @ J.T), rtol=1e-8, atol=1e-10)
    assert np.allclose(J @ Jbar, np.eye(6), atol=1e-8)
    # the nullspace torque produces no task-space acceleration
    tau = vic.nullspace_torque(H, J, Jbar, np.zeros(7), rng.normal(size=7), rng.normal(size=7), 10.0)
    assert np.allclose(J @ np.linalg.solve(H, tau), 0.0, atol=1e-9)



@pytest.mark.parametrize("gap", [0.0, 1e-6])
def test_task_space_inertia_near_a_singularity_is_the_pseudo_inverse(gap):
    """Two task rows (nearly) aligned: the Cholesky route cannot certify the inverse (gap 1e-6
    leaves J H^-1 J^T positive definite but with an eigenvalue far below rcond x the largest),
    and the result is the pseudo-inverse that drops that direction."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(7, 7))
    H = A @ A.T + 7 * np.eye(7)
    J = rng.normal(size=(6, 7))
    J[5] = J[4] + gap * rng.normal(size=7)
    Lam, Jbar = vic.task_space_inertia(H, J)
    M = J @ np.linalg.solve(H, J.T)
    expected = np.linalg.pinv(0.5 * (M + M.T), rcond=1e-6, hermitian=True)
    assert np.allclose(Lam, expected, rtol=1e-6, atol=1e-8)
    assert np.all(np.isfinite(Jbar))  # the plain inverse would reach 1e12 here


def test_compiled_law_kernels_match_the_equations():
    """The compiled update (pose error, twist, eq. 6.6 acceleration, eq. 6.4 wrench, J^T, nullspace)
    equals the same equations written out in numpy."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    H = A @ A.T + 7 * np.eye(7)
    J = rng.normal(size=(6, 7))
    Lam, Jbar = vic.task_space_inertia(H, J)
    q0, q, qd, bias = (rng.normal(size=7) for _ in range(4))
    R_des, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    p_des, p = rng.normal(size=3), rng.normal(size=3)
    K = np.array([300.0, 800.0, 1500.0, 50.0, 50.0, 50.0])
    M = np.array([1.0, 2.0, 3.0, 0.1, 0.1, 0.1])
    D = 2.0 * np.sqrt(K * M)
    f = rng.normal(size=6)

    twist, err = vic.twist_and_error(J, qd, p_des, R_des, p, R)
    ori = 0.5 * sum(np.cross(R[:, i], R_des[:, i]) for i in range(3))
    assert np.allclose(twist, J @ qd, atol=1e-12)
    assert np.allclose(err, np.concatenate([p_des - p, ori]), atol=1e-12)

    alpha = (D * -twist + K * err - f) / M
    tau0 = H @ (10.0 * (q0 - q) - 2.0 * np.sqrt(10.0) * qd)
    expected = J.T @ (Lam @ alpha + f) + bias + tau0 - J.T @ (Jbar.T @ tau0)
    tau = vic.impedance_torque(err, twist, K, D, M, f, J, Lam, bias, H, Jbar, q0, q, qd, 10.0)
    assert np.allclose(tau, expected, rtol=1e-10, atol=1e-9)
    no_posture = vic.impedance_torque(err, twist, K, D, M, f, J, Lam, bias, H, Jbar, q0, q, qd, 0.0)
    assert np.allclose(no_posture, J.T @ (Lam @ alpha + f) + bias, rtol=1e-10, atol=1e-9)
