"""Which of the thesis's claims the reference results support: each claim compared on our
recorded entries, with a verdict that a reader can trace to the results files.

A claim says that a method does better (lower) than a baseline on one task and one
quantity: a task metric (``force_mse``, N^2; ``time_to_steady_state_s``, s) or the episode
cost (= -return). Ours is the ratio of the method to the baseline paired by seed (both ran
the seed's evaluation episodes): the geometric mean of the per-seed ratios, with a 95% paired
t-interval on their logs (:func:`~vilc_tasks.bench.summary.paired_ratio_ci`, whose coverage at
3 and 5 seeds ``tests/unit/test_statistics.py`` measures):

- **holds**: the whole interval lies below 1;
- **does not hold**: the whole interval lies above 1;
- **not resolved**: the interval contains 1 (these seeds cannot tell them apart), or a value
  is not positive (no log ratio);
- **pending**: fewer than :data:`MIN_SEEDS` seeds that both sides recorded.

Beside it stand the two means over seeds and each side's worst seed: a failure rarer than
one seed in n hides from any interval at n seeds.

The baseline ``REFERENCE`` is the task's reference of the leaderboard
(:func:`~vilc_tasks.bench.summary.reference_agent`): the constant stiffness ``tuned`` on training
episodes where it ran, else the better of the fixed-stiffness baselines that ran (compliant at
K_min, stiff at K_max).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vilc_tasks.bench.summary import (
    TUNED_REFERENCE, control_periods, latest_records, paired_ratio_ci, reference_agent, seed_metric, summarise,
    task_label,
)
from vilc_tasks.bench.thesis import HFMC_TASK, VIC_FORCE_TASK

#: the baseline name that stands for the task's reference: the better of the fixed-stiffness
#: baselines that ran (compliant at K_min, stiff at K_max), not the best K of a sweep
REFERENCE = "reference"
#: the quantity that stands for the episode cost (= -return)
COST = "cost"
VERDICTS = ("holds", "does not hold", "not resolved", "pending")
#: seeds each side needs before a claim gets a verdict
MIN_SEEDS = 3


@dataclass(frozen=True)
class Claim:
    """One claim of the thesis: ``agent`` is lower than ``baseline`` in ``quantity`` on ``task``.

    Attributes:
        source: where the thesis makes it.
        text: the claim in words.
        task: the task id it is checked on.
        quantity: a task metric (mean over the evaluation episodes) or :data:`COST`.
        agent: our label of the method.
        baseline: our label of what it beats, or :data:`REFERENCE`.
        thesis: the thesis's own figures, as printed ("" if it gives none).
        experiment: the profile group member whose records check it (``ch9``, ``ch10``,
            ``ch11``: records of a profile named ``<group>-<experiment>``).
    """

    source: str
    text: str
    task: str
    quantity: str
    agent: str
    baseline: str
    thesis: str = ""
    experiment: str = ""


def _ch9(task: str, controller: str, mse: str, settle: str) -> Tuple[Claim, ...]:
    claims = []
    for agent, gains in (("pilco", "held per episode"), ("pilco-feedback", "state feedback")):
        claims += [
            Claim("ch. 9",
                  f"PILCO-learnt gains ({gains}) track the force of {controller} better than the hand-set ones",
                  task, "force_mse", agent, "adaptive", mse, "ch9"),
            Claim("ch. 9", f"PILCO-learnt gains ({gains}) reach steady state sooner on {controller}",
                  task, "time_to_steady_state_s", agent, "adaptive", settle, "ch9"),
        ]
    return tuple(claims)


CH10_TASKS = ("vilc/FallingObject-v0", "vilc/Push-v0", "vilc/WaterFilling-v0", "vilc/WaterPouring-v0")
CH11_TRANSFER_TASKS = ("vilc/FallingObject-v0", "vilc/Push-v0", "vilc/DrawerOpening-v0")
_BEATS_FIXED = "costs less than a fixed stiffness (the reference constant)"

#: the claims checked, in the order the README lists them
CLAIMS: Tuple[Claim, ...] = (
    *_ch9(VIC_FORCE_TASK, "VIC-force", "0.26 -> 0.18 N^2", "1.5 -> 0.35 s"),
    *_ch9(HFMC_TASK, "HFMC", "0.28 -> 0.14 N^2", "learnt 0.32 s (hand-set not given)"),
    *(Claim("ch. 10", f"DEVILC's learnt stiffness {_BEATS_FIXED}", task, COST, "devilc", REFERENCE,
            experiment="ch10") for task in CH10_TASKS),
    Claim("ch. 11", f"MPVIC {_BEATS_FIXED} on the task it learnt on",
          "vilc/CartesianCompliance-v0", COST, "mpvic", REFERENCE, experiment="ch11"),
    *(Claim("ch. 11", f"MPVIC, transferred with no retraining, {_BEATS_FIXED}", task, COST, "mpvic", REFERENCE,
            experiment="ch11") for task in CH11_TRANSFER_TASKS),
    *(Claim("ch. 11 (Table 11.2)", f"transferred MPVIC costs less than {learner.upper()} transferred from task a",
            task, COST, "mpvic", learner, experiment="ch11")
      for learner in ("sac", "pets") for task in CH11_TRANSFER_TASKS),
)


@dataclass(frozen=True)
class Verdict:
    """A claim checked on the records: the two sides' means and worst seeds, and their paired
    ratio with its interval (over the ``seeds`` both sides recorded)."""

    claim: Claim
    verdict: str
    agent_mean: float = math.nan
    baseline_mean: float = math.nan
    baseline: str = ""
    ratio: float = math.nan
    lo: float = math.nan
    hi: float = math.nan
    seeds: Tuple[int, int] = (0, 0)
    worst: Tuple[float, float] = (math.nan, math.nan)
    paired: int = 0


def _per_seed(records: Sequence[Mapping[str, Any]], task: str, agent: str, quantity: str,
              dt: Optional[float]) -> Dict[int, float]:
    values: Dict[int, float] = {}
    for r in records:
        if r.get("status") != "ok" or r["task"] != task or r["agent"] != agent:
            continue
        value = -float(r["return_mean"]) if quantity == COST else seed_metric(r, quantity, dt)
        if value is not None and math.isfinite(value):
            values[int(r["seed"])] = float(value)
    return values


def check(claim: Claim, records: Iterable[Mapping[str, Any]],
          periods: Optional[Mapping[str, float]] = None) -> Verdict:
    """The verdict of ``claim`` on ``records``: those of its task, from a profile of its experiment.

    ``periods`` are the tasks' control periods (s) as :func:`~vilc_tasks.bench.summary.control_periods`
    reads them off the records; given, they are not read again (one read serves every claim)."""
    records = list(records)
    dt = (control_periods(records) if periods is None else periods).get(claim.task)
    # the experiment's records first: the group's profiles share (agent, task, seed) keys, and
    # another profile's later record of one must not replace this profile's
    recs = latest_records(r for r in records
                          if not claim.experiment or str(r.get("profile", "")).endswith(f"-{claim.experiment}"))
    baseline = claim.baseline
    if baseline == REFERENCE:
        ref = reference_agent(summarise(r for r in recs if r["task"] == claim.task).get(claim.task, []))
        baseline = ref.agent if ref is not None else ""
    a = _per_seed(recs, claim.task, claim.agent, claim.quantity, dt)
    b = _per_seed(recs, claim.task, baseline, claim.quantity, dt) if baseline else {}
    paired = len(set(a) & set(b))
    sizes = (len(a), len(b))
    if paired < MIN_SEEDS:
        return Verdict(claim, "pending", baseline=baseline, seeds=sizes, paired=paired)
    est = paired_ratio_ci(a, b)
    if est.has_interval:
        verdict = "holds" if est.hi < 1 else "does not hold" if est.lo > 1 else "not resolved"
    else:
        verdict = "not resolved"
    return Verdict(claim, verdict, float(np.mean(list(a.values()))), float(np.mean(list(b.values()))), baseline,
                   est.mean, est.lo, est.hi, sizes, (max(a.values()), max(b.values())), paired)


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def claims_table(records: Iterable[Mapping[str, Any]], claims: Sequence[Claim] = CLAIMS) -> List[str]:
    """The Markdown section "Which thesis claims hold": one row per claim, with its verdict."""
    recs = list(records)
    periods = control_periods(recs)
    rows: List[List[str]] = []
    counts: Dict[str, int] = {v: 0 for v in VERDICTS}
    for claim in claims:
        v = check(claim, recs, periods)
        counts[v.verdict] += 1
        what = "cost" if claim.quantity == COST else claim.quantity
        if v.verdict == "pending":
            ours = f"{v.seeds[0]} / {v.seeds[1]} seeds recorded, {v.paired} of them paired"
        else:
            ours = (f"{_num(v.agent_mean)} vs {_num(v.baseline_mean)} (worst seeds {_num(v.worst[0])} vs "
                    f"{_num(v.worst[1])}): ratio {_num(v.ratio)} [{_num(v.lo)}, {_num(v.hi)}] ({v.paired} paired seeds)")
        against = claim.baseline
        if claim.baseline == REFERENCE:
            kind = "tuned constant" if v.baseline == TUNED_REFERENCE else "the better fixed"
            against = f"{v.baseline} ({kind})" if v.baseline else "the reference constant"
        rows.append([claim.source, claim.text, task_label(claim.task), f"{claim.agent} vs {against}", what,
                     claim.thesis or "-", ours, f"**{v.verdict}**"])
    tally = ", ".join(f"{n} {verdict}" for verdict, n in counts.items() if n)
    header = ["Thesis", "Claim", "Task", "Compared", "Quantity", "Thesis figures",
              "Ours: mean vs mean (worst seeds), paired ratio [95% CI]", "Verdict"]
    return (["## Which thesis claims hold", "",
             "Each claim compared on the recorded entries, paired by seed (both sides ran each seed's "
             "evaluation episodes): the geometric mean of the per-seed ratios method / baseline (lower is "
             "better for every quantity here; cost = -return per episode), with a 95% paired t-interval on "
             "their logs, beside the two means over seeds and each side's worst seed. Holds: the interval "
             "lies below 1; does not hold: above 1; not resolved: it contains 1; pending: fewer than "
             f"{MIN_SEEDS} seeds that both sides recorded. Now: {tally}.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(r) + " |" for r in rows] + [""])


__all__ = ["CLAIMS", "COST", "MIN_SEEDS", "REFERENCE", "VERDICTS", "Claim", "Verdict", "check", "claims_table"]
