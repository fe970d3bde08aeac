"""Coverage of the leaderboard's verdict interval at the numbers of seeds it is used with.

:func:`~vilc_tasks.bench.statistics.paired_ratio_ci` is the interval of every claim's verdict: the
geometric mean of per-seed cost ratios, a paired t-interval on their logs. Simulated here on
per-seed costs like ours: each seed's evaluation episodes weigh on both sides (a shared,
log-normal difficulty with a spread of 50%), and the method's per-seed ratio to the baseline
varies around the true one, normally or with heavy tails (Student t, 3 and 1.5 degrees of
freedom, as a seed that costs several times the others gives). The nominal 95% interval must
cover the true ratio at least 93% of the time at 3 and at 5 seeds.

The tables' interval of a mean over seeds, :func:`~vilc_tasks.bench.statistics.mean_ci` (a
Student-t interval), is held to the same level on values drawn alike. The percentile bootstrap,
the previous interval of both, is shown not to: at 3 seeds it is about the seeds' range.
"""
from __future__ import annotations

import numpy as np
import pytest

from vilc_tasks.bench.statistics import bootstrap_ci, mean_ci, paired_ratio_ci

TRUE_RATIO = 0.8
TRIALS = 4000


def _draw(rng: np.random.Generator, n: int, noise: str) -> tuple[dict, dict]:
    difficulty = 30.0 * rng.lognormal(0.0, 0.5, n)  # the seed's episodes, shared by both sides
    if noise == "normal":
        e = rng.normal(0.0, 0.15, n)
    elif noise == "t3":
        e = 0.15 * rng.standard_t(3, n)
    else:
        e = 0.15 * rng.standard_t(1.5, n)
    baseline = difficulty * rng.lognormal(0.0, 0.05, n)
    agent = difficulty * TRUE_RATIO * np.exp(e)
    return dict(enumerate(agent)), dict(enumerate(baseline))


@pytest.mark.parametrize("noise", ["normal", "t3", "t1.5"])
@pytest.mark.parametrize("n", [3, 5])
def test_the_paired_log_ratio_interval_keeps_its_level_at_the_seeds_we_run(n, noise):
    rng = np.random.default_rng(7)
    covered = 0
    for _ in range(TRIALS):
        est = paired_ratio_ci(*_draw(rng, n, noise))
        covered += est.lo <= TRUE_RATIO <= est.hi
    assert covered / TRIALS >= 0.93, covered / TRIALS


@pytest.mark.parametrize("noise", ["normal", "t3", "t1.5"])
@pytest.mark.parametrize("n", [3, 5])
def test_the_tables_interval_of_a_mean_keeps_its_level_at_the_seeds_we_run(n, noise):
    """Per-seed scores (a cost ratio, a headroom score) around a true mean, with normal or
    heavy-tailed spread between seeds."""
    rng = np.random.default_rng(11)
    draw = {"normal": lambda: rng.normal(0.0, 1.0, n), "t3": lambda: rng.standard_t(3, n),
            "t1.5": lambda: rng.standard_t(1.5, n)}[noise]
    covered = 0
    for _ in range(TRIALS):
        est = mean_ci(0.8 + 0.3 * draw())
        covered += est.lo <= 0.8 <= est.hi
    assert covered / TRIALS >= 0.93, covered / TRIALS


def test_the_interval_of_a_mean_leaves_out_missing_values_and_needs_two():
    est = mean_ci([1.0, None, 3.0, float("nan")])
    assert est.n == 2 and est.mean == 2.0 and est.lo < 2.0 < est.hi
    assert not mean_ci([4.0]).has_interval and mean_ci([]).n == 0
    assert mean_ci([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0, 3)
    wide = mean_ci([0.1, 0.2])  # 0.15 +- 12.706 x 0.05
    assert wide.lo == pytest.approx(0.15 - 0.6353, abs=1e-3)
    assert mean_ci([0.1, 0.2], floor=0.0) == (wide.mean, 0.0, wide.hi, 2)  # a ratio or a count: cut at 0


def test_the_interval_pairs_by_seed_and_needs_positive_values():
    est = paired_ratio_ci({0: 2.0, 1: 4.0, 2: 8.0, 9: 100.0}, {0: 4.0, 1: 8.0, 2: 16.0, 5: 1.0})
    assert est.n == 3 and est.mean == pytest.approx(0.5) and est.lo == pytest.approx(0.5) == est.hi
    assert not paired_ratio_ci({0: 1.0, 1: -1.0}, {0: 1.0, 1: 1.0}).has_interval
    assert not paired_ratio_ci({0: 1.0}, {0: 2.0}).has_interval


def test_the_percentile_bootstrap_of_a_mean_undercovers_at_three_seeds():
    """Why the verdicts moved off it: its interval of a mean over 3 seeds covers far less than 95%."""
    rng = np.random.default_rng(3)
    trials, covered = 300, 0
    for _ in range(trials):
        est = bootstrap_ci(rng.normal(0.0, 1.0, 3))
        covered += est.lo <= 0.0 <= est.hi
    assert covered / trials < 0.85
