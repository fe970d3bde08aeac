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
