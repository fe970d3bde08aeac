"""Scores aggregated over tasks with rliable: the run x task matrices, IQM, probability of improvement, profiles."""
from typing import Any, Dict, List

import numpy as np
import pytest

from vilc_tasks.bench.aggregate import (
    aggregate_table,
    improvement_over_tuned,
    performance_profiles,
    plot_performance_profiles,
    score_matrices,
)
from vilc_tasks.bench.summary import summarise


def record(agent: str, task: str, seed: int, costs: List[float]) -> Dict[str, Any]:
    episodes = [{"reset_seed": 1_000_000 + 1000 * seed + i, "return": -c} for i, c in enumerate(costs)]
    return {"status": "ok", "agent": agent, "task": task, "seed": seed, "return_mean": -float(np.mean(costs)),
            "mean_cost_mean": float(np.mean(costs)) / 40, "metrics": {}, "samples": 0, "wall_time_s": 1.0,
            "episodes": episodes, "train_stats": {}}


def records(flat_task: bool = True) -> List[Dict[str, Any]]:
    """Two tasks with headroom (tuned 10, oracle 6) and one without; ``good`` scores 0.5 on
    each, ``bad`` -0.25 and +0.25 by seed, ``late`` has one task only."""
    out = []
    for task in ("vilc/Push-v0", "vilc/DrawerOpening-v0"):
        for seed in (0, 1, 2):
            out += [record("tuned", task, seed, [10.0]), record("oracle", task, seed, [6.0]),
                    record("good", task, seed, [8.0]), record("bad", task, seed, [11.0 if seed < 2 else 9.0])]
    out += [record("late", "vilc/Push-v0", seed, [7.0]) for seed in (0, 1, 2)]
    if flat_task:  # 2% headroom: left out of the aggregate
        out += [rec for seed in (0, 1, 2) for rec in (record("tuned", "vilc/CartesianCompliance-v0", seed, [10.0]),
                                                      record("oracle", "vilc/CartesianCompliance-v0", seed, [9.8]),
                                                      record("good", "vilc/CartesianCompliance-v0", seed, [30.0]))]
    return out


def test_the_matrices_hold_the_tasks_with_headroom_and_agents_with_every_one():
    tasks, scores = score_matrices(summarise(records()))
    assert tasks == ["vilc/DrawerOpening-v0", "vilc/Push-v0"]  # CartesianCompliance is flat
    assert set(scores) == {"good", "bad"}  # "late" lacks DrawerOpening; the bounds are the scale
    np.testing.assert_allclose(scores["good"], 0.5)
    np.testing.assert_allclose(scores["bad"], [[-0.25, -0.25], [-0.25, -0.25], [0.25, 0.25]])


def test_iqm_and_probability_of_improvement():
    tables = summarise(records())
    _, scores = score_matrices(tables)
    p, interval = improvement_over_tuned(scores)
    assert p["good"] == pytest.approx(1.0) and p["bad"] == pytest.approx(1 / 3)
    lo, hi = np.ravel(interval["bad"])
    assert 0.0 <= lo <= 1 / 3 <= hi <= 1.0
    lines = aggregate_table(tables)
    assert lines[0].startswith("### Aggregate") and "DrawerOpening, Push" in lines[2]
    assert "| good | 0.50 [0.50, 0.50] | 0.50 [0.50, 0.50] | 1.00 [1.00, 1.00] | 3 x 2 |" in lines
    # bad's 6 runs (-0.25 x4, +0.25 x2): the IQM trims one run off each end, (-0.25 x3 + 0.25) / 4
    bad = next(line for line in lines if line.startswith("| bad |"))
    iqm, mean = (-0.75 + 0.25) / 4, (-1.0 + 0.5) / 6
    assert bad.startswith(f"| bad | {iqm:.2f} [-0.25, ") and f"| {mean:.2f} [-0.25, " in bad
    assert lines == aggregate_table(tables)  # seeded: the same intervals twice


def test_profiles_fall_from_one_to_zero_and_are_plotted(tmp_path):
    tables = summarise(records())
    taus, share, band = performance_profiles(tables, taus=[-1.0, 0.0, 0.4, 0.6])["good"]
    np.testing.assert_allclose(share, [1.0, 1.0, 1.0, 0.0])
    assert band.shape == (2, 4)
    assert plot_performance_profiles(tables, str(tmp_path / "p.png")) and (tmp_path / "p.png").stat().st_size > 1000
    assert aggregate_table(summarise([r for r in records() if r["agent"] != "oracle"])) == []
