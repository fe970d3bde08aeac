"""PENN: calibrated Gaussian heads, epistemic disagreement off the data, exact persistence."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vilc_tasks.agents.penn import PENN, FitConfig, PENNConfig
from vilc_tasks.agents.rollout import ensemble_disagreement

torch.set_num_threads(1)


def _data(n: int, seed: int):
    """y = sin(3x) + noise with standard deviation 0.05 + 0.2 |x| (heteroscedastic), x in [-1, 1]."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 1))
    sigma = 0.05 + 0.2 * np.abs(x)
    return x, np.sin(3.0 * x) + sigma * rng.normal(size=x.shape), sigma


@pytest.fixture(scope="module")
def fitted() -> PENN:
    x, y, _ = _data(1500, seed=0)
    model = PENN(PENNConfig(1, 1, ensemble_size=5, hidden=(48, 48)), seed=0)
    stats = model.fit(x, y, FitConfig(max_epochs=60, batch_size=100, lr=5e-3, patience=8), seed=0)
    assert np.isfinite(stats["holdout_mse"])
    return model


def _predict(model: PENN, x: np.ndarray):
    with torch.no_grad():
        mean, var = model.predict(torch.as_tensor(x, dtype=torch.float32))
    return mean.numpy(), var.numpy()


def test_heteroscedastic_noise_is_calibrated(fitted):
    x, y, sigma = _data(2000, seed=1)
    mean, var = _predict(fitted, x)
    mu = mean.mean(0)
    total_std = np.sqrt(var.mean(0) + mean.var(0))
    inside = np.mean(np.abs(y - mu) <= 2.0 * total_std)
    assert 0.90 <= inside <= 0.99
    # The learnt noise follows the true one: larger at |x| = 1 than at x = 0.
    edge, centre = np.abs(x[:, 0]) > 0.8, np.abs(x[:, 0]) < 0.2
    assert total_std[edge].mean() > 2.0 * total_std[centre].mean()
    assert np.corrcoef(total_std[:, 0], sigma[:, 0])[0, 1] > 0.8


def test_disagreement_is_larger_off_the_training_distribution(fitted):
    inside = np.linspace(-0.9, 0.9, 50)[:, None]
    outside = np.linspace(2.0, 3.0, 50)[:, None]
    rho_in = ensemble_disagreement(torch.as_tensor(_predict(fitted, inside)[0])).mean()
    rho_out = ensemble_disagreement(torch.as_tensor(_predict(fitted, outside)[0])).mean()
    assert rho_out > 10.0 * rho_in


def test_members_accept_their_own_batches(fitted):
    x = torch.randn(5, 7, 1)
    mean, var = fitted.predict(x)
    assert mean.shape == var.shape == (5, 7, 1) and torch.all(var > 0)
    shared, _ = fitted.predict(x[2])
    torch.testing.assert_close(mean[2], shared[2])
    with pytest.raises(ValueError, match=r"\(N, 1\)"):
        fitted.predict(torch.randn(3, 7, 1))


def test_save_load_round_trip_is_exact(fitted, tmp_path):
    path = tmp_path / "penn.npz"
    fitted.save(path)
    again = PENN.load(path, in_dim=1, out_dim=1)
    x = torch.linspace(-2, 2, 33)[:, None]
    with torch.no_grad():
        for a, b in zip(fitted.predict(x), again.predict(x)):
            assert torch.equal(a, b)


def test_file_of_other_dimensions_is_refused(fitted, tmp_path):
    path = tmp_path / "penn.npz"
    fitted.save(path)
    with pytest.raises(ValueError, match="maps 1 inputs to 1 outputs, but 4 inputs"):
        PENN.load(path, in_dim=4, out_dim=1)


def test_bad_fit_data_raise():
    model = PENN(PENNConfig(2, 1, ensemble_size=2, hidden=(8,)))
    with pytest.raises(ValueError, match="fit needs"):
        model.fit(np.zeros((10, 3)), np.zeros((10, 1)))
    with pytest.raises(ValueError, match="NaN"):
        model.fit(np.full((10, 2), np.nan), np.zeros((10, 1)))
    with pytest.raises(ValueError, match="activation"):
        PENNConfig(2, 1, activation="tanh")


@pytest.mark.parametrize("activation", ["silu", "relu"])
def test_every_activation_fits_the_mean_and_plans_in_place(activation):
    """Each hidden activation learns sin(3x) to within the noise, and the in-place forward used
    while planning (no gradient) gives the same predictions as the recorded one."""
    x, y, _ = _data(1500, seed=0)
    model = PENN(PENNConfig(1, 1, ensemble_size=2, hidden=(48, 48), activation=activation), seed=0)
    model.fit(x, y, FitConfig(max_epochs=40, batch_size=100, lr=5e-3, patience=8), seed=0)
    xt = np.linspace(-0.9, 0.9, 50)[:, None]
    mean, _ = _predict(model, xt)
    assert np.sqrt(np.mean((mean.mean(0) - np.sin(3.0 * xt)) ** 2)) < 0.08
    with torch.enable_grad():
        grad_mean, _ = model.predict(torch.as_tensor(xt, dtype=torch.float32))
    assert np.allclose(grad_mean.detach().numpy(), mean, atol=1e-6)


@pytest.mark.parametrize("rows", [7, 120, 450])
def test_batched_and_per_member_forward_passes_agree(fitted, rows, monkeypatch):
    """The planner's forward pass batches all members up to ``BATCHED_ROWS`` rows per member and
    runs one matmul per member above: both layouts give the same predictions, for inputs shared
    by the members and for one batch per member, with and without the variance head."""
    gen = torch.Generator().manual_seed(rows)
    inputs = (torch.randn(rows, 1, generator=gen), torch.randn(5, rows, 1, generator=gen))
    layouts = {}
    for threshold in (0, 10_000):
        monkeypatch.setattr(PENN, "BATCHED_ROWS", threshold)
        with torch.no_grad():
            layouts[threshold] = [(fitted.predict(x), fitted.predict_mean(x)) for x in inputs]
    for ((mean0, var0), only0), ((mean1, var1), only1) in zip(layouts[0], layouts[10_000]):
        assert mean0.shape == mean1.shape == (5, rows, 1)
        torch.testing.assert_close(mean0, mean1, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(var0, var1, rtol=1e-6, atol=1e-9)
        torch.testing.assert_close(only0, only1, rtol=1e-6, atol=1e-6)
