"""Exact GP regression: hyperparameter recovery, agreement with a direct implementation,
robustness to duplicate inputs, persistence and input validation."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from vilc_tasks.agents.gp import ExactGP, GPConfig, se_kernel, select_subset

DT = torch.float64


@pytest.fixture(autouse=True)
def one_thread():
    # One thread is faster than two for these small problems on a busy 2-core machine.
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _gp_prior_data(n: int, lengthscales: np.ndarray, signal_var: np.ndarray, noise_std: np.ndarray, seed: int):
    """Draws from a known GP prior (one column per output) plus Gaussian noise."""
    rng = np.random.default_rng(seed)
    D = lengthscales.shape[1]
    X = rng.uniform(-2.0, 2.0, (n, D))
    cols = []
    for e in range(lengthscales.shape[0]):
        d = (X[:, None, :] - X[None, :, :]) / lengthscales[e]
        K = signal_var[e] * np.exp(-0.5 * (d**2).sum(-1)) + 1e-8 * np.eye(n)
        f = np.linalg.cholesky(K) @ rng.standard_normal(n)
        cols.append(f + noise_std[e] * rng.standard_normal(n) + 3.0 * e)
    return X, np.stack(cols, 1)


@pytest.fixture(scope="module")
def fitted():
    ls = np.array([[0.5, 1.0, 2.0], [1.5, 0.7, 1.0]])
    sf2 = np.array([2.0, 1.0])
    sn = np.array([0.1, 0.2])
    X, Y = _gp_prior_data(400, ls, sf2, sn, seed=3)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    gp = ExactGP(iterations=200, lr=0.05).fit(torch.tensor(X), torch.tensor(Y))
    torch.set_num_threads(before)
    return gp, X, Y, ls, sf2, sn


def test_recovers_known_lengthscales_and_noise(fitted):
    gp, _, _, ls, sf2, sn = fitted
    got_ls = gp.lengthscales.numpy()
    np.testing.assert_allclose(got_ls, ls, rtol=0.25)
    np.testing.assert_allclose(gp.noise_var.numpy(), sn**2, rtol=0.3)
    # The signal variance of a 400-point draw is weakly identified: ask only for the scale.
    np.testing.assert_allclose(gp.signal_var.numpy(), sf2, rtol=0.6)
    # Folded-back raw units: y_mean is the data mean, not the standardised 0.
    np.testing.assert_allclose(gp.y_mean.numpy(), fitted[2].mean(0), rtol=1e-12)


def _direct_prediction(X, Y, Xs, ls, sf2, sn2, y_mean):
    """Textbook GP posterior for one output with scipy's Cholesky."""
    def k(a, b):
        d = (a[:, None, :] - b[None, :, :]) / ls
        return sf2 * np.exp(-0.5 * (d**2).sum(-1))

    factor = scipy.linalg.cho_factor(k(X, X) + sn2 * np.eye(len(X)), lower=True)
    ks = k(Xs, X)
    mean = y_mean + ks @ scipy.linalg.cho_solve(factor, Y - y_mean)
    var = sf2 - np.einsum("ij,ji->i", ks, scipy.linalg.cho_solve(factor, ks.T))
    return mean, var


def test_prediction_matches_direct_implementation(fitted):
    gp, X, Y, *_ = fitted
    Xs = np.random.default_rng(7).uniform(-2.5, 2.5, (60, 3))
    mean, var = gp.predict(torch.tensor(Xs))
    _, var_noisy = gp.predict(torch.tensor(Xs), include_noise=True)
    for e in range(2):
        m_ref, v_ref = _direct_prediction(
            X, Y[:, e], Xs, gp.lengthscales[e].numpy(), gp.signal_var[e].item(), gp.noise_var[e].item(),
            gp.y_mean[e].item(),
        )
        np.testing.assert_allclose(mean[:, e].numpy(), m_ref, atol=1e-6)
        np.testing.assert_allclose(var[:, e].numpy(), v_ref, atol=1e-6)
        np.testing.assert_allclose(var_noisy[:, e].numpy(), v_ref + gp.noise_var[e].item(), atol=1e-6)


def test_exposed_factors_are_raw_units(fitted):
    gp, X, Y, *_ = fitted
    n = len(X)
    K = se_kernel(gp.X_train, gp.X_train, gp.lengthscales, gp.signal_var).transpose(0, 1)
    K = K + gp.noise_var[:, None, None] * torch.eye(n, dtype=DT)
    torch.testing.assert_close(gp.chol @ gp.chol.transpose(-1, -2), K, rtol=1e-10, atol=1e-10)
    resid = torch.tensor(Y).T - gp.y_mean[:, None]
    torch.testing.assert_close(torch.einsum("enm,em->en", K, gp.beta), resid, rtol=1e-7, atol=1e-7)
    torch.testing.assert_close(gp.K_inv @ K, torch.eye(n, dtype=DT).expand(2, n, n), rtol=0, atol=1e-6)


def test_gpytorch_agrees(fitted):
    import gpytorch

    gp, X, Y, *_ = fitted
    Xs = torch.tensor(np.random.default_rng(8).uniform(-2, 2, (20, 3)))
    mean, var = gp.predict(Xs)
    for e in range(2):
        kernel = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=3)).double()
        kernel.base_kernel.lengthscale = gp.lengthscales[e]
        kernel.outputscale = gp.signal_var[e]
        K = kernel(torch.tensor(X)).to_dense() + gp.noise_var[e] * torch.eye(len(X), dtype=DT)
        ks = kernel(Xs, torch.tensor(X)).to_dense()
        L = torch.linalg.cholesky(K)
        m_ref = gp.y_mean[e] + ks @ torch.cholesky_solve((torch.tensor(Y[:, e]) - gp.y_mean[e])[:, None], L)[:, 0]
        torch.testing.assert_close(mean[:, e], m_ref, rtol=1e-6, atol=1e-6)
        assert bool((var[:, e] >= 0).all())


def test_predict_is_differentiable_in_x(fitted):
    gp = fitted[0]
    x = torch.tensor([[0.3, -0.2, 0.5]], dtype=DT, requires_grad=True)
    mean, var = gp.predict(x)
    (mean[0, 0] + var[0, 1]).backward()
    h = 1e-6
    fd = []
    for d in range(3):
        dx = torch.zeros(1, 3, dtype=DT)
        dx[0, d] = h
        mp, vp = gp.predict(x.detach() + dx)
        mm, vm = gp.predict(x.detach() - dx)
        fd.append(((mp[0, 0] + vp[0, 1]) - (mm[0, 0] + vm[0, 1])).item() / (2 * h))
    np.testing.assert_allclose(x.grad[0].numpy(), fd, rtol=1e-4, atol=1e-6)


def test_sampling_is_seeded_and_matches_the_predictive(fitted):
    gp = fitted[0]
    x = torch.tensor([[0.1, 0.2, -0.3]], dtype=DT).expand(20000, 3)
    a = gp.sample(x, torch.Generator().manual_seed(1), include_noise=True)
    b = gp.sample(x, torch.Generator().manual_seed(1), include_noise=True)
    assert a.shape == (20000, 2)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    mean, var = gp.predict(x[:1], include_noise=True)
    np.testing.assert_allclose(a.mean(0).numpy(), mean[0].numpy(), atol=4 * float(np.sqrt(var[0].max() / 20000)))
    np.testing.assert_allclose(a.var(0).numpy(), var[0].numpy(), rtol=0.05)


def test_state_dict_round_trip_is_exact(fitted):
    gp = fitted[0]
    state = gp.state_dict()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    other = ExactGP().load_state_dict(state)
    x = torch.tensor(np.random.default_rng(2).normal(size=(5, 3)))
    for a, b in zip(gp.predict(x), other.predict(x)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    broken = dict(state, beta=state["beta"][:, :-1])
    with pytest.raises(ValueError, match="inconsistent GP state"):
        ExactGP().load_state_dict(broken)
    with pytest.raises(ValueError, match="expected"):
        ExactGP().load_state_dict({k: v for k, v in state.items() if k != "chol"})


def test_duplicate_inputs_are_handled():
    rng = np.random.default_rng(0)
    X0 = rng.uniform(-1, 1, (40, 2))
    X = np.repeat(X0, 4, axis=0)  # every input four times
    Y = np.sin(3 * X[:, :1]) + X[:, 1:] ** 2  # noise-free: the noise goes to its floor
    gp = ExactGP(iterations=100).fit(X, Y)
    assert bool(torch.isfinite(gp.chol).all())
    mean, var = gp.predict(torch.tensor(X0))
    np.testing.assert_allclose(mean.numpy()[:, 0], (np.sin(3 * X0[:, :1]) + X0[:, 1:] ** 2)[:, 0], atol=1e-3)
    assert bool((var >= 0).all())
    assert float(gp.noise_var[0]) < 1e-3 * float(gp.signal_var[0])


def test_subset_of_data_is_deterministic_and_spread():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (300, 2))
    Y = np.cos(2 * X[:, :1])
    a = ExactGP(iterations=20, max_points=60, seed=4).fit(X, Y)
    b = ExactGP(iterations=20, max_points=60, seed=4).fit(X, Y)
    assert a.X_train.shape == (60, 2) and a.beta.shape == (1, 60) and a.chol.shape == (1, 60, 60)
    torch.testing.assert_close(a.X_train, b.X_train, rtol=0, atol=0)
    # Farthest-point selection covers the square: no point of X is far from the subset.
    gaps = torch.cdist(torch.tensor(X), a.X_train).min(1).values
    rand = select_subset(torch.tensor(X), 60, "random", 4)
    gaps_rand = torch.cdist(torch.tensor(X), torch.tensor(X)[rand]).min(1).values
    assert float(gaps.max()) < float(gaps_rand.max())
    assert ExactGP(iterations=20, max_points=60, subset="random", seed=4).fit(X, Y).X_train.shape == (60, 2)


def test_bad_input_raises_clear_errors():
    X, Y = np.zeros((10, 2)), np.zeros((10, 1))
    X[:, 0] = np.arange(10)
    gp = ExactGP(iterations=5)
    with pytest.raises(RuntimeError, match="not fitted"):
        gp.predict(torch.zeros(3, 2))
    with pytest.raises(RuntimeError, match="not fitted"):
        gp.state_dict()
    bad = X.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"X contains NaN or inf at rows \[3\]"):
        gp.fit(bad, Y)
    with pytest.raises(ValueError, match="Y contains NaN"):
        gp.fit(X, np.full((10, 1), np.inf))
    with pytest.raises(ValueError, match="X has 10 rows but Y has 9"):
        gp.fit(X, Y[:9])
    with pytest.raises(ValueError, match=r"Y must have shape \(n, E\)"):
        gp.fit(X, Y[:, 0])
    with pytest.raises(ValueError, match=r"X must have shape \(n, D\)"):
        gp.fit(X[:, 0], Y)
    gp.fit(X, Y)
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 2\)"):
        gp.predict(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="x contains NaN"):
        gp.predict(torch.tensor([[np.nan, 0.0]]))


def test_bad_options_are_rejected():
    with pytest.raises(ValueError, match="unknown option.*lengthscale.*valid options"):
        ExactGP(lengthscale=1.0)
    with pytest.raises(ValueError, match="noise_var_bounds must satisfy 0 < min < max"):
        GPConfig(noise_var_bounds=(0.0, 1.0))
    with pytest.raises(ValueError, match="dtype must be torch.float64 or torch.float32"):
        GPConfig(dtype="float16")
    with pytest.raises(ValueError, match="subset must be one of"):
        GPConfig(subset="kmeans")
    with pytest.raises(ValueError, match="max_points"):
        GPConfig(max_points=0)
    assert GPConfig(dtype="float32").dtype == torch.float32 and GPConfig().dtype == torch.float64
    gp32 = ExactGP(dtype="float32", iterations=10).fit(np.random.default_rng(0).normal(size=(30, 2)), np.ones((30, 1)))
    assert gp32.predict(torch.zeros(2, 2))[0].dtype == torch.float32
