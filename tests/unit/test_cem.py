"""CEM over action sequences: finds a known optimum, respects bounds, warm start helps."""
from __future__ import annotations

import pytest
import torch

from vilc_tasks.agents.optim import CEM, CEMConfig

TARGET = torch.tensor([[0.3, -0.5], [0.1, 0.7], [-0.6, 0.2], [0.0, 0.4]])  # (H, n) optimum inside [-1, 1]


def _quadratic(target: torch.Tensor):
    calls = []

    def objective(pop: torch.Tensor) -> torch.Tensor:
        calls.append(pop.shape)
        return -((pop - target) ** 2).sum(dim=(1, 2))

    return objective, calls


def test_finds_the_minimum_of_a_quadratic_with_one_call_per_iteration():
    objective, calls = _quadratic(TARGET)
    cem = CEM(CEMConfig(population=200, elites=20, iterations=15), horizon=4, action_dim=2, seed=0)
    plan, info = cem.optimize(objective)
    assert torch.allclose(plan, TARGET, atol=0.02)
    assert info["iterations"] == 15 and calls == [(200, 4, 2)] * 15


def test_bound_optimum_is_reached_and_samples_stay_in_bounds():
    seen = []

    def objective(pop):
        seen.append(pop)
        return pop.sum(dim=(1, 2))  # maximal at the upper bound

    cem = CEM(CEMConfig(population=200, elites=20, iterations=20), 3, 2, lower=-1.0, upper=torch.tensor([0.5, 1.0]))
    plan, _ = cem.optimize(objective)
    assert torch.all(torch.cat(seen) <= torch.tensor([0.5, 1.0])) and torch.all(torch.cat(seen) >= -1.0)
    assert torch.allclose(plan, torch.tensor([0.5, 1.0]).expand(3, 2), atol=0.05)


def _iterations_to(tol: float, init_mean, seed: int = 0) -> int:
    objective, _ = _quadratic(TARGET)
    for k in range(1, 30):
        cem = CEM(CEMConfig(population=100, elites=10, iterations=k), 4, 2, seed=seed)
        plan, _ = cem.optimize(objective, init_mean)
        if (plan - TARGET).abs().max() < tol:
            return k
    return 30


def test_warm_start_near_the_optimum_needs_fewer_iterations():
    # A warm start lies near the optimum (the previous plan, shifted); a cold one at the centre.
    for seed in range(3):
        cold, warm = _iterations_to(0.1, None, seed), _iterations_to(0.1, TARGET + 0.03, seed)
        assert warm < cold


def test_plan_shifts_the_previous_plan():
    def objective(pop):
        return -((pop - TARGET) ** 2).sum(dim=(1, 2))

    cem = CEM(CEMConfig(population=50, elites=5, iterations=1, init_std=1e-6), 4, 2)
    first = cem.plan(objective)
    second = cem.plan(objective)
    # With negligible spread and alpha = 0.1 the second plan is the shifted first one.
    expected = torch.cat([first[1:], first[-1:]])
    assert torch.allclose(second, expected, atol=1e-4)
    cem.reset()
    assert torch.allclose(cem.plan(objective), first, atol=1e-4)


@pytest.mark.parametrize(
    "kwargs", [dict(elites=0), dict(elites=300), dict(iterations=0), dict(alpha=1.0), dict(init_std=0.0)]
)
def test_bad_config_raises(kwargs):
    with pytest.raises(ValueError, match="CEM needs"):
        CEMConfig(**kwargs)


# --- iCEM ---------------------------------------------------------------------------------

from vilc_tasks.agents.optim import ICEM, ICEMConfig, colored_noise  # noqa: E402


@pytest.mark.parametrize("horizon", [5, 6, 30])
def test_colored_noise_has_unit_variance_and_correlates_more_as_beta_grows(horizon):
    gen = torch.Generator().manual_seed(0)
    lag1 = []
    for beta in (0.0, 1.0, 2.0):
        x = colored_noise((20000, horizon, 2), beta, gen)
        assert x.shape == (20000, horizon, 2)
        assert torch.allclose(x.var(dim=(0, 2)), torch.ones(horizon), atol=0.05)
        lag1.append(float((x[:, 1:] * x[:, :-1]).mean()))
    assert abs(lag1[0]) < 0.03 and lag1[0] < lag1[1] < lag1[2]


def test_icem_shrinks_its_population_keeps_elites_and_adds_the_mean_last():
    objective, calls = _quadratic(TARGET)
    cfg = ICEMConfig(population=100, elites=10, iterations=4, population_decay=1.25, keep_elites=0.3)
    assert cfg.populations() == [100, 80, 64, 51]
    icem = ICEM(cfg, horizon=4, action_dim=2, seed=0)
    icem.plan(objective)
    assert [c[0] for c in calls] == [100, 80 + 3, 64 + 3, 51 + 3 + 1]
    calls.clear()
    icem.plan(objective)  # the next MPC step starts with the 3 kept elites, shifted
    assert calls[0][0] == 100 + 3
    assert icem.evaluations == 2 * (100 + 83 + 67 + 55) + 3


def test_icem_finds_the_quadratic_optimum_with_a_sixth_of_cems_evaluations():
    """White noise here: the target sequence is rough from step to step, which coloured noise
    (smooth sequences) samples poorly."""
    objective, _ = _quadratic(TARGET)
    cem = CEM(CEMConfig(population=200, elites=20, iterations=15), horizon=4, action_dim=2, seed=0)
    cem_plan, _ = cem.optimize(objective)
    errors = []
    for seed in range(5):
        icem = ICEM(ICEMConfig(population=100, elites=10, iterations=8, noise_beta=0.0), horizon=4, action_dim=2,
                    seed=seed)
        plan, info = icem.optimize(objective)
        assert info["evaluations"] <= cem.evaluations / 6
        errors.append(float((plan - TARGET).abs().max()))
    assert float(torch.tensor(errors).median()) < 0.05, errors
    assert float((cem_plan - TARGET).abs().max()) < 0.05


@pytest.mark.parametrize("bad,match", [
    (dict(noise_beta=-1.0), "noise_beta"), (dict(population_decay=0.9), "population_decay"),
    (dict(keep_elites=1.5), "keep_elites"), (dict(population=10, elites=6), "2 elites"),
])
def test_icem_bad_options_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        ICEMConfig(**bad)


def test_icem_needs_its_own_config():
    with pytest.raises(TypeError, match="ICEMConfig"):
        ICEM(CEMConfig(), horizon=3, action_dim=1)
