"""CMA-ES wrapper: BIPOP + UH on a noisy sphere, batched = one-by-one scoring, option checks."""
from __future__ import annotations

import numpy as np
import pytest

from vilc_tasks.agents.cmaes import CMAES, CMAConfig


def _noisy_sphere(seed: int, noise_std: float):
    rng = np.random.default_rng(seed)

    def objective(X: np.ndarray) -> np.ndarray:
        return (X**2).sum(1) + noise_std * rng.standard_normal(len(X))

    return objective


def _hashed_noise_sphere(X: np.ndarray) -> np.ndarray:
    """Sphere plus a pseudo-noise that depends on the candidate only (order-free)."""
    return (X**2).sum(1) + 0.05 * np.sin(1e4 * X).sum(1)


def test_solves_noisy_sphere_with_bipop_and_uh():
    dim, noise = 5, 0.1
    x0 = np.full(dim, 2.0)
    result = CMAES(sigma0=1.0, restarts=2, max_iter=150, max_evals=30_000, seed=3).minimize(
        _noisy_sphere(0, noise), x0)
    # From f(x0) = 20 down to the noise level: the true sphere value is below the noise std.
    assert float((result.x**2).sum()) < noise
    kinds = [r.kind for r in result.runs]
    assert kinds[0] == "first" and "large" in kinds and "small" in kinds
    assert result.runs[kinds.index("large")].popsize == 2 * result.runs[0].popsize
    assert result.evaluations <= 30_000 + 5 * len(result.runs)
    # UH noticed the noise: fitness values became medians of several evaluations.
    assert result.evaluations > sum(r.popsize * r.generations for r in result.runs)


def test_noise_handling_off_still_solves_noise_free_sphere():
    result = CMAES(sigma0=1.0, restarts=0, noise_handling=False, seed=1).minimize(
        lambda X: (X**2).sum(1), np.full(4, 1.5))
    assert float((result.x**2).sum()) < 1e-8
    assert len(result.runs) == 1 and result.calls == result.generations + 1


def test_batched_scoring_equals_one_by_one():
    opts = dict(sigma0=0.8, restarts=1, max_iter=30, seed=11)
    calls = []

    def batched(X):
        calls.append(len(X))
        return _hashed_noise_sphere(X)

    a = CMAES(**opts).minimize(batched, np.ones(5))
    b = CMAES(batched=False, **opts).minimize(_hashed_noise_sphere, np.ones(5))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.f == b.f and a.evaluations == b.evaluations and a.generations == b.generations
    # Batched: every population is one call of popsize (times the UH repeats) rows.
    assert a.calls < b.calls and max(calls) >= a.runs[0].popsize
    assert b.calls == b.evaluations


def test_same_seed_same_result_and_global_rng_untouched():
    np.random.seed(123)
    before = np.random.random()
    np.random.seed(123)
    a = CMAES(restarts=1, max_iter=20, seed=5).minimize(_noisy_sphere(1, 0.1), np.ones(3))
    after = np.random.random()
    b = CMAES(restarts=1, max_iter=20, seed=5).minimize(_noisy_sphere(1, 0.1), np.ones(3))
    c = CMAES(restarts=1, max_iter=20, seed=6).minimize(_noisy_sphere(1, 0.1), np.ones(3))
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)
    assert before == after


def test_bounds_are_respected():
    seen = []

    def objective(X):
        seen.append(X.copy())
        return ((X - 3.0) ** 2).sum(1)

    result = CMAES(bounds=(-1.0, 1.0), restarts=0, max_iter=40, seed=0).minimize(objective, np.zeros(3))
    allx = np.concatenate(seen)
    assert allx.min() >= -1.0 and allx.max() <= 1.0
    np.testing.assert_allclose(result.x, 1.0, atol=0.05)


def test_bad_objective_output_is_rejected():
    with pytest.raises(ValueError, match=r"objective must return shape \(\d+,\)"):
        CMAES(restarts=0).minimize(lambda X: np.zeros((len(X), 2)), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        CMAES(restarts=0).minimize(lambda X: np.full(len(X), np.nan), np.zeros(3))
    with pytest.raises(ValueError, match="x0 must be a finite vector"):
        CMAES().minimize(lambda X: X.sum(1), np.zeros(1))


@pytest.mark.parametrize("options, message", [
    ({"sigma": 1.0}, "unknown option.*sigma.*valid options"),
    ({"sigma0": 0.0}, "sigma0 must be a positive"),
    ({"popsize": 1}, "popsize must be an int >= 2"),
    ({"restarts": -1}, "restarts must be an int >= 0"),
    ({"bounds": (1.0, 0.0)}, "lower < upper"),
    ({"cma_options": {"CMA_diagnal": True}}, "unknown cma option.*CMA_diagnal"),
    ({"cma_options": {"popsize": 10}}, "set through CMAConfig fields"),
])
def test_bad_options_are_rejected(options, message):
    with pytest.raises(ValueError, match=message):
        CMAES(**options)


def test_config_passes_through_cma_options():
    config = CMAConfig(cma_options={"CMA_diagonal": True}, restarts=0, noise_handling=False)
    result = CMAES(config).minimize(lambda X: (X**2).sum(1), np.ones(6))
    assert float((result.x**2).sum()) < 1e-6
