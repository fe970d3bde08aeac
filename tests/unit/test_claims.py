"""The thesis-claims and findings tables: verdicts from the paired ratio's interval, on synthetic records."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vilc_tasks.study.claims import (
    COST,
    LEARNING_CURVE,
    REFERENCE,
    Claim,
    check,
    claims_table,
    saturation_iteration,
    verdict_notes,
)

TASK = "vilc/FallingObject-v0"


def _records(agent, costs, profile="reference-ch10", metric=None):
    out = []
    for seed, c in enumerate(costs):
        out.append({"status": "ok", "profile": profile, "agent": agent, "task": TASK, "backend": "robosuite",
                    "seed": seed, "return_mean": -float(c), "metrics": {} if metric is None else {metric: float(c)}})
    return out


CLAIM = Claim("ch. 10", "learnt beats fixed", TASK, COST, "devilc", REFERENCE, experiment="ch10")


def test_verdicts_follow_the_interval_of_the_ratio():
    rng = np.random.default_rng(0)
    fixed = _records("stiff", 10 + rng.normal(0, 0.1, 5)) + _records("compliant", 100 + rng.normal(0, 1, 5))
    cheaper = check(CLAIM, fixed + _records("devilc", 5 + rng.normal(0, 0.1, 5)))
    assert cheaper.verdict == "holds" and cheaper.baseline == "stiff" and cheaper.hi < 1
    assert abs(cheaper.ratio - 0.5) < 0.02
    dearer = check(CLAIM, fixed + _records("devilc", 20 + rng.normal(0, 0.1, 5)))
    assert dearer.verdict == "does not hold" and dearer.lo > 1
    same = check(CLAIM, fixed + _records("devilc", 10 + rng.normal(0, 3, 5)))
    assert same.verdict == "not resolved" and same.lo < 1 < same.hi


def test_pending_with_fewer_than_two_seeds_and_other_experiments_ignored():
    fixed = _records("stiff", [10, 11, 9])
    assert check(CLAIM, fixed + _records("devilc", [5, 5.2])).verdict == "pending"  # 2 seeds: too few
    # the same task recorded by another experiment (ch. 11's FallingObject) does not count
    other = _records("devilc", [5, 5.1, 4.9], profile="reference-ch11")
    assert check(CLAIM, fixed + other).verdict == "pending"
    # nor does it shadow this experiment's records of the same (agent, task, seed), recorded later
    devilc = _records("devilc", [5, 5.1, 4.9])
    assert check(CLAIM, fixed + devilc + _records("stiff", [1, 1, 1], profile="reference-ch11")).verdict == "holds"
    metric_claim = Claim("ch. 9", "lower mse", TASK, "force_mse", "pilco", "adaptive", experiment="ch10")
    v = check(metric_claim, _records("pilco", [0.1, 0.12, 0.11], metric="force_mse")
              + _records("adaptive", [0.2, 0.21, 0.22], metric="force_mse"))
    assert v.verdict == "holds"


def test_table_lists_every_claim_with_its_verdict():
    lines = claims_table(_records("stiff", [10, 11, 12]) + _records("devilc", [5, 6, 5.5]), [CLAIM, CLAIM])
    rows = [line for line in lines if line.startswith("| ch. 10")]
    assert len(rows) == 2 and all("**holds**" in r and "stiff (the better fixed)" in r for r in rows)
    assert "Now: 2 holds." in "\n".join(lines)


def test_verdict_notes_give_every_unresolved_verdict_seed_by_seed():
    fixed = _records("stiff", [10, 10, 10])
    held = Claim("ch. 10", "held claim", TASK, COST, "devilc", REFERENCE, experiment="ch10")
    assert verdict_notes(fixed + _records("devilc", [5, 5.1, 4.9]), [held], []) == []  # it holds: no note
    lines = verdict_notes(fixed + _records("devilc", [5, 30, 6]), [held], [])  # one seed decides it
    assert lines[0] == "## Reading the verdicts"
    note = next(line for line in lines if line.startswith("- **held claim**"))
    assert "not resolved" in note and "seed 1: 30 vs 10 (3)" in note and "seed 0: 5 vs 10 (0.5)" in note
    assert "Median episode cost" in note


def _learner(curves):
    """Records of an episode-based learner: 2 random episodes, then one policy episode per iteration."""
    return [{"status": "ok", "profile": "reference-ch10", "agent": "devilc", "task": TASK, "backend": "robosuite",
             "seed": seed, "return_mean": -1.0,
             "train_stats": {"episode_costs": [c[0], c[0], *c[1:]],
                             "episode_kinds": ["random", "random"] + ["policy"] * (len(c) - 1)}}
            for seed, c in enumerate(curves)]


def test_saturation_is_read_off_the_normalised_mean_curve():
    assert saturation_iteration([100, 50, 20, 5, 4, 5, 4]) == 3  # (5 - 4) / 96 <= 0.1 from iteration 3 on
    assert saturation_iteration([100, 5, 4, 60, 4]) == 4 and saturation_iteration([100, 5, 4, 60]) is None
    claim = Claim("ch. 10.4", "saturates", TASK, LEARNING_CURVE, "devilc", "", relation="saturates", bound=3.0)
    early = [[100, 40, 5, 4, 4, 4, 4]] * 3
    assert check(claim, _learner(early)).verdict == "holds"
    late = [[100, 90, 80, 70, 60, 50, 4]] * 3  # still falling after iteration 3
    assert check(claim, _learner(late)).verdict == "does not hold"
    at_the_bound = [[100, 90, 80, 4]] * 3  # reaches the band at the last iteration: cannot tell it stays
    assert check(claim, _learner(at_the_bound)).verdict == "not resolved"
    assert check(claim, _learner(early[:2])).verdict == "pending"
    row = next(line for line in claims_table(_learner(early), [claim], []) if line.startswith("| ch. 10.4"))
    assert "saturates at iteration 2 of 6" in row and "**holds**" in row
    with pytest.raises(ValueError, match="bound"):
        Claim("x", "y", TASK, LEARNING_CURVE, "devilc", "", relation="saturates")


def test_similar_holds_inside_the_margin_and_fails_wholly_outside_it():
    rng = np.random.default_rng(1)
    base = _records("sac-finetune", 10 + rng.normal(0, 0.05, 5))
    similar = Claim("ch. 11", "alike", TASK, COST, "mpvic", "sac-finetune", experiment="ch10", relation="similar")
    assert check(similar, base + _records("mpvic", 10.2 + rng.normal(0, 0.05, 5))).verdict == "holds"
    assert check(similar, base + _records("mpvic", 14 + rng.normal(0, 0.05, 5))).verdict == "does not hold"
    assert check(similar, base + _records("mpvic", 11 + rng.normal(0, 1.5, 5))).verdict == "not resolved"


def test_a_bound_claim_compares_the_mean_over_seeds_with_its_bound():
    bound = Claim("ch. 10", "within 3 mm", TASK, "max_deviation_mm", "devilc", "", experiment="ch10",
                  relation="at most", bound=3.0)
    rec = lambda values: _records("devilc", values, metric="max_deviation_mm")  # noqa: E731
    assert check(bound, rec([1.0, 1.2, 1.1])).verdict == "holds"
    assert check(bound, rec([5.0, 5.5, 6.0])).verdict == "does not hold"
    assert check(bound, rec([1.0, 5.0, 3.0])).verdict == "not resolved"
    assert check(bound, rec([1.0, 1.1])).verdict == "pending"
    follows = Claim("ch. 10", "follows the force", TASK, "stiffness_force_r", "devilc", "", experiment="ch10",
                    relation="at least", bound=0.7)
    rec = lambda values: _records("devilc", values, metric="stiffness_force_r")  # noqa: E731
    assert check(follows, rec([0.9, 0.92, 0.88])).verdict == "holds"
    assert check(follows, rec([0.2, 0.3, 0.25])).verdict == "does not hold"
    assert check(follows, rec([0.2, 0.95, 0.7])).verdict == "not resolved"
    assert check(follows, rec([0.2, 0.95, 0.7])).worst[0] == 0.2  # the worst seed of "at least" is its lowest
    for bad in (dict(relation="at most"), dict(relation="at least"), dict(relation="lower", bound=1.0),
                dict(relation="about")):
        with pytest.raises(ValueError):
            Claim("ch. 10", "x", TASK, COST, "devilc", "", **bad)


def test_the_thesis_claims_quote_the_thesis_and_the_findings_are_apart():
    from vilc_tasks.study.claims import CLAIMS, FINDINGS

    thesis = open(Path(__file__).resolve().parents[3] / "shared/seed/thesis.txt", encoding="utf-8").read() \
        if (Path(__file__).resolve().parents[3] / "shared/seed/thesis.txt").exists() else None
    assert all(c.quote and c.source.startswith("ch.") for c in CLAIMS)
    assert all(not c.quote and c.source == "benchmark" for c in FINDINGS)
    assert not any(c.baseline == REFERENCE for c in CLAIMS)  # the thesis compares no method with a constant
    if thesis is not None:
        flat = " ".join(thesis.replace("∆", "d").split())
        assert all(" ".join(c.quote.split()) in flat for c in CLAIMS), [c.quote for c in CLAIMS
                                                                       if " ".join(c.quote.split()) not in flat]
    lines = claims_table(_records("stiff", [10, 11, 12]) + _records("devilc", [5, 6, 5.5]), [CLAIM], FINDINGS)
    text = "\n".join(lines)
    assert "## Which thesis claims hold" in text and "## Benchmark findings" in text
    # every row has as many cells as its header: no claim's words hold a table's cell separator
    table = [line for line in claims_table([], CLAIMS, ()) if line.startswith("|")]
    assert len({line.count("|") for line in table}) == 1, [line for line in table if "|" in line[1:-1]][:1]


def test_success_stands_beside_the_cost_where_the_task_records_it():
    def recs(agent, costs, success):
        out = _records(agent, costs)
        for r, s in zip(out, success):
            r["metrics"] = {"success": s}
        return out

    lines = claims_table(recs("stiff", [10, 11, 12], [1.0, 1.0, 1.0]) + recs("devilc", [5, 6, 5.5], [0.5, 1.0, 0.6]),
                         [CLAIM], ())
    row = next(line for line in lines if line.startswith("| ch. 10"))
    assert "success 70% vs 100%" in row
