"""Which of the thesis's claims the reference results support: each claim compared on our
recorded entries, with a verdict that a reader can trace to the results files.

A claim says that a method does better (lower) than a baseline on one task and one
quantity: a task metric (``force_mse``, N^2; ``time_to_steady_state_s``, s) or the episode
cost (= -return). Ours is the ratio of the method to the baseline paired by seed (both ran
the seed's evaluation episodes): the geometric mean of the per-seed ratios, with a 95% paired
t-interval on their logs (:func:`~vilc_tasks.bench.statistics.paired_ratio_ci`, whose coverage at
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

from vilc_tasks.bench.episodes import STIFFNESS_FORCE_R
from vilc_tasks.bench.records import latest_records
from vilc_tasks.bench.statistics import paired_ratio_ci, t_half_width
from vilc_tasks.bench.summary import (
    TUNED_REFERENCE,
    control_periods,
    reference_agent,
    seed_metric,
    success_rate,
    summarise,
    task_label,
)
from vilc_tasks.study.figures import HFMC_TASK, VIC_FORCE_TASK

#: the baseline name that stands for the task's reference: the better of the fixed-stiffness
#: baselines that ran (compliant at K_min, stiff at K_max), not the best K of a sweep
REFERENCE = "reference"
#: the quantity that stands for the episode cost (= -return)
COST = "cost"
VERDICTS = ("holds", "does not hold", "not resolved", "pending")
#: seeds each side needs before a claim gets a verdict
MIN_SEEDS = 3


#: how a claim relates the method to its baseline (or, for "at most", "at least" and "saturates",
#: to a bound)
RELATIONS = ("lower", "similar", "at most", "at least", "saturates")
#: the relations read against a bound, with no baseline
BOUNDED = ("at most", "at least", "saturates")
#: "similar" holds when the whole interval of the ratio lies within 1 +- this
SIMILAR_MARGIN = 0.10
#: "saturates": the learning curve counts as saturated from the first iteration after which its
#: normalised cost (0 = the curve's lowest, 1 = its highest) stays at or below this
SATURATION_BAND = 0.10
#: the quantity of a "saturates" claim: the cost of each training episode, in order
LEARNING_CURVE = "learning curve"
#: "very well correlated" (Fig. 10.5) read as Pearson's r of stiffness and sensed force of at
#: least this: the conventional lower edge of a strong correlation
WELL_CORRELATED = 0.7
#: a stiffness raised and lowered "in relation to" the sensed force (Figs. 10.3, 10.6) read as r
#: of at least this: the conventional lower edge of a moderate correlation
FOLLOWS_FORCE = 0.5


@dataclass(frozen=True)
class Claim:
    """One claim: ``agent`` is lower than ``baseline`` in ``quantity`` on ``task`` (``relation``
    "lower"), about as high ("similar": the ratio within 1 +- :data:`SIMILAR_MARGIN`), at most
    ``bound`` in the quantity's units ("at most", no baseline), at least ``bound`` ("at least",
    no baseline), or its learning saturates within
    ``bound`` learning iterations ("saturates", quantity :data:`LEARNING_CURVE`, no baseline).

    Attributes:
        source: where the thesis makes it (section, figure or table), or "benchmark" for a
            question of this project's.
        text: the claim in words, as checked here.
        task: the task id it is checked on.
        quantity: a task metric (mean over the evaluation episodes) or :data:`COST`.
        agent: our label of the method.
        baseline: our label of what it is compared with, or :data:`REFERENCE` ("" for a bound).
        thesis: the thesis's own figures, as printed ("" if it gives none).
        experiment: the profile group member whose records check it (``ch9``, ``ch10``,
            ``ch11``: records of a profile named ``<group>-<experiment>``).
        quote: the thesis's sentence the claim tests ("" for a benchmark finding).
        relation: one of :data:`RELATIONS`.
        bound: the bound of the relations in :data:`BOUNDED`.
    """

    source: str
    text: str
    task: str
    quantity: str
    agent: str
    baseline: str
    thesis: str = ""
    experiment: str = ""
    quote: str = ""
    relation: str = "lower"
    bound: float = math.nan

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise ValueError(f"unknown relation {self.relation!r}; valid relations are {list(RELATIONS)}")
        if (self.relation in BOUNDED) != math.isfinite(self.bound):
            raise ValueError(f"a bound goes with the relations {list(BOUNDED)}, and only with them")


_S951 = "ch. 9.5.1"


def _ch9(task: str, controller: str, mse: str, settle: str, mse_quote: str, settle_quote: str,
         agents: Sequence[Tuple[str, str]], source: str) -> Tuple[Claim, ...]:
    claims = []
    for agent, gains in agents:
        claims += [
            Claim(source,
                  f"PILCO-learnt gains ({gains}) track the force of {controller} better than the hand-set ones",
                  task, "force_mse", agent, "adaptive", mse, "ch9", quote=mse_quote if source != "benchmark" else ""),
            Claim(source, f"PILCO-learnt gains ({gains}) reach steady state sooner on {controller}",
                  task, "time_to_steady_state_s", agent, "adaptive", settle, "ch9",
                  quote=settle_quote if source != "benchmark" else ""),
        ]
    return tuple(claims)


_VIC_MSE = "The force tracking error, dF in Fig. 9.2.a is decreased from 0.26 to 0.18 by introducing learning."
_VIC_SETTLE = ("Steady-state is achieved in 0.35s for the learning-based controller compared to 1.5s for the "
               "adaptive controller.")
_HFMC_MSE = "Introducing learning has reduced dF from 0.28 to 0.14"
_HFMC_SETTLE = "Steady-state is achieved in 0.32s for a learning-based controller"

CH10_TASKS = ("vilc/FallingObject-v0", "vilc/Push-v0", "vilc/WaterFilling-v0", "vilc/WaterPouring-v0")
CH11_A, CH11_B, CH11_C = "vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0"
CH11_TRANSFER_TASKS = (CH11_B, CH11_C, "vilc/DrawerOpening-v0")
_BEATS_FIXED = "costs less than a fixed stiffness (the reference constant)"
_FIG116_LEFT = ("Deep MPVIC performed better on task a, the performance was similar on task b and model-free RL "
                "and PETS policies performed better on the task c")
_FIG116_RIGHT = ("Figure 11.6-right illustrates the transferability of our deep MPVIC in comparison with RL-based "
                 "approaches, where deep MPVIC demonstrates the major advantage")
_PETS_TRANSFER = "PETS shows better task transferability compared to model-free RL"
_SATURATES = ("The learning progress of the proposed DEVILC approach in Fig. 10.7 shows that the learning saturates "
              "within 10 iterations providing a local optimal solution of the impedance adaptations strategy.")
_LEARNER = {"sac": "SAC", "pets": "PETS"}
_FIG103 = ("the stiffnessKz is increased instantaneously in response to the impact force fext and further increases "
           "in response to deviation from the initial position. Upon removing the object, the stiffness is "
           "decreased")
_FIG105 = ("The stiffness profile generated by the VILC during the tasks appears to be very well correlated with the "
           "sensed external force on the end-effector imparted by the water.")
_FIG106 = ("the learned VILC increases the robot stiffness in relation to the increased sensed forces during the "
           "first phase of the task")
_FOLLOWS = "DEVILC's learnt stiffness rises and falls with the sensed force"
_R_FIGURE = "Pearson's r of K_z and the sensed force's magnitude along z, per episode"

#: the thesis's claims, each with its sentence, in the order the leaderboard lists them. Where the
#: thesis compares retrained SAC and PETS on tasks b and c (Fig. 11.6 left), ours are the
#: fine-tuned entries (``sac-finetune``, ``pets-finetune``).
CLAIMS: Tuple[Claim, ...] = (
    *_ch9(VIC_FORCE_TASK, "VIC-force", "0.26 -> 0.18 N^2", "1.5 -> 0.35 s", _VIC_MSE, _VIC_SETTLE,
          (("pilco-feedback", "state feedback"),), _S951),
    *_ch9(HFMC_TASK, "HFMC", "0.28 -> 0.14 N^2", "learnt 0.32 s (hand-set not given)",
          _HFMC_MSE, _HFMC_SETTLE, (("pilco-feedback", "state feedback"),), _S951),
    Claim("ch. 10.3.2", "DEVILC's learnt stiffness holds the cup within 3 mm while water is filled in",
          "vilc/WaterFilling-v0", "max_deviation_mm", "devilc", "", "3 mm (real robot)", "ch10",
          quote="the learned VILC continuously increases the robot stiffness increases while water is added to the "
                "cup allowing only a small deviation of only 3mm from the desired pose",
          relation="at most", bound=3.0),
    Claim("ch. 10.3.1 (Fig. 10.3)", _FOLLOWS, "vilc/FallingObject-v0", STIFFNESS_FORCE_R, "devilc", "",
          f"Fig. 10.3 (read: {_R_FIGURE} >= {FOLLOWS_FORCE:g})", "ch10", quote=_FIG103, relation="at least",
          bound=FOLLOWS_FORCE),
    Claim("ch. 10.3.2 (Fig. 10.5)", "DEVILC's learnt stiffness is very well correlated with the sensed force",
          "vilc/WaterFilling-v0", STIFFNESS_FORCE_R, "devilc", "",
          f"Fig. 10.5 (read: {_R_FIGURE} >= {WELL_CORRELATED:g})", "ch10", quote=_FIG105, relation="at least",
          bound=WELL_CORRELATED),
    Claim("ch. 10.3.2 (Fig. 10.6)", _FOLLOWS, "vilc/WaterPouring-v0", STIFFNESS_FORCE_R, "devilc", "",
          f"Fig. 10.6 (read: {_R_FIGURE} >= {FOLLOWS_FORCE:g})", "ch10", quote=_FIG106, relation="at least",
          bound=FOLLOWS_FORCE),
    *(Claim("ch. 10.4 (Fig. 10.7)", "DEVILC's learning saturates within 10 iterations", task, LEARNING_CURVE,
            "devilc", "", "Fig. 10.7 (normalised mean cost per iteration)", "ch10", quote=_SATURATES,
            relation="saturates", bound=10.0) for task in CH10_TASKS),
    *(Claim("ch. 11.4.2 (Fig. 11.6 left)", f"MPVIC costs less than {_LEARNER[rl]} on task a, where both learnt",
            CH11_A, COST, "mpvic", rl, experiment="ch11", quote=_FIG116_LEFT) for rl in ("sac", "pets")),
    *(Claim("ch. 11.4.2 (Fig. 11.6 left)", f"MPVIC performs like {_LEARNER[rl]} retrained on task b",
            CH11_B, COST, "mpvic", f"{rl}-finetune", experiment="ch11", quote=_FIG116_LEFT, relation="similar")
      for rl in ("sac", "pets")),
    *(Claim("ch. 11.4.2 (Fig. 11.6 left)", f"{_LEARNER[rl]} retrained on task c costs less than MPVIC",
            CH11_C, COST, f"{rl}-finetune", "mpvic", experiment="ch11", quote=_FIG116_LEFT) for rl in ("sac", "pets")),
    *(Claim("ch. 11.4.2 (Fig. 11.6 right)", f"transferred MPVIC costs less than {_LEARNER[rl]} transferred from task a",
            task, COST, "mpvic", rl, experiment="ch11", quote=_FIG116_RIGHT)
      for rl in ("sac", "pets") for task in (CH11_B, CH11_C)),
    *(Claim("ch. 11.5", "PETS transferred from task a costs less than SAC transferred from task a", task, COST,
            "pets", "sac", experiment="ch11", quote=_PETS_TRANSFER) for task in (CH11_B, CH11_C)),
)

#: this project's own questions, which the thesis does not ask: each method against the tuned
#: constant, PILCO with gains held per episode (not the thesis's state-feedback policy), and the
#: DrawerOpening task (a qualitative real-robot task in the thesis)
FINDINGS: Tuple[Claim, ...] = (
    *_ch9(VIC_FORCE_TASK, "VIC-force", "", "", "", "", (("pilco", "held per episode"),), "benchmark"),
    *_ch9(HFMC_TASK, "HFMC", "", "", "", "", (("pilco", "held per episode"),), "benchmark"),
    *(Claim("benchmark", f"DEVILC's learnt stiffness {_BEATS_FIXED}", task, COST, "devilc", REFERENCE,
            experiment="ch10") for task in CH10_TASKS),
    Claim("benchmark", f"MPVIC {_BEATS_FIXED} on the task it learnt on", CH11_A, COST, "mpvic", REFERENCE,
          experiment="ch11"),
    *(Claim("benchmark", f"MPVIC, transferred with no retraining, {_BEATS_FIXED}", task, COST, "mpvic", REFERENCE,
            experiment="ch11") for task in CH11_TRANSFER_TASKS),
    *(Claim("benchmark", f"transferred MPVIC costs less than {_LEARNER[rl]} transferred from task a",
            "vilc/DrawerOpening-v0", COST, "mpvic", rl, experiment="ch11") for rl in ("sac", "pets")),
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
    #: each side's share of successful evaluation episodes, where the task records one
    success: Tuple[Optional[float], Optional[float]] = (None, None)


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
    if claim.relation == "saturates":
        return _check_saturation(claim, recs)
    a = _per_seed(recs, claim.task, claim.agent, claim.quantity, dt)
    if claim.relation in ("at most", "at least"):
        return _check_bound(claim, a)
    b = _per_seed(recs, claim.task, baseline, claim.quantity, dt) if baseline else {}
    paired = len(set(a) & set(b))
    sizes = (len(a), len(b))
    if paired < MIN_SEEDS:
        return Verdict(claim, "pending", baseline=baseline, seeds=sizes, paired=paired)
    est = paired_ratio_ci(a, b)
    if not est.has_interval:
        verdict = "not resolved"
    elif claim.relation == "similar":
        low, high = 1.0 - SIMILAR_MARGIN, 1.0 + SIMILAR_MARGIN
        verdict = ("holds" if low <= est.lo and est.hi <= high else
                   "does not hold" if est.hi < low or est.lo > high else "not resolved")
    else:
        verdict = "holds" if est.hi < 1 else "does not hold" if est.lo > 1 else "not resolved"
    return Verdict(claim, verdict, float(np.mean(list(a.values()))), float(np.mean(list(b.values()))), baseline,
                   est.mean, est.lo, est.hi, sizes, (max(a.values()), max(b.values())), paired,
                   (_success(recs, claim.task, claim.agent), _success(recs, claim.task, baseline)))


def _summary(records: Sequence[Mapping[str, Any]], task: str, agent: str) -> Optional[Any]:
    """The task summary row of ``agent`` on ``task`` (None where it has no record there)."""
    return next((s for s in summarise(r for r in records if r["task"] == task).get(task, []) if s.agent == agent),
                None)


def _success(records: Sequence[Mapping[str, Any]], task: str, agent: str) -> Optional[float]:
    row = _summary(records, task, agent)
    return success_rate(row) if row is not None else None


def _check_bound(claim: Claim, values: Mapping[int, float]) -> Verdict:
    """An "at most" or "at least" claim: the mean over seeds with a 95% t-interval against the
    bound (holds: the interval lies on the claimed side of the bound)."""
    x = np.asarray(list(values.values()), dtype=float)
    if x.size < MIN_SEEDS:
        return Verdict(claim, "pending", seeds=(int(x.size), 0), paired=int(x.size))
    half = t_half_width(x)
    lo, hi = float(x.mean()) - half, float(x.mean()) + half
    below, above = hi < claim.bound, lo > claim.bound
    if claim.relation == "at least":
        below, above = above, below
    verdict = "holds" if below else "does not hold" if above else "not resolved"
    worst = float(x.max() if claim.relation == "at most" else x.min())
    return Verdict(claim, verdict, float(x.mean()), claim.bound, "", math.nan, lo, hi, (int(x.size), 0),
                   (worst, math.nan), int(x.size))


def learning_iterations(record: Mapping[str, Any]) -> Optional[List[float]]:
    """An episode-based learner's cost after each learning iteration: the mean cost of its random
    first episodes (iteration 0), then each policy episode's (iteration i: the policy after i
    model fits and searches); None where the record holds no such episodes."""
    stats = record.get("train_stats") or {}
    costs, kinds = stats.get("episode_costs"), stats.get("episode_kinds")
    if not costs or not kinds or len(costs) != len(kinds):
        return None
    random = [float(c) for c, k in zip(costs, kinds) if k == "random"]
    policy = [float(c) for c, k in zip(costs, kinds) if k != "random"]
    return ([float(np.mean(random))] if random else []) + policy


def saturation_iteration(curve: Sequence[float]) -> Optional[int]:
    """The first iteration from which the curve, normalised to [0, 1] between its lowest and its
    highest value, stays at or below :data:`SATURATION_BAND`; None for a curve that never settles
    (its last value above the band) or is flat."""
    x = np.asarray(curve, dtype=float)
    span = float(x.max() - x.min()) if x.size else 0.0
    if x.size < 2 or not span > 0:
        return None
    above = np.flatnonzero((x - x.min()) / span > SATURATION_BAND)
    k = int(above[-1]) + 1 if above.size else 0
    return k if k < x.size else None


def _check_saturation(claim: Claim, records: Sequence[Mapping[str, Any]]) -> Verdict:
    """A "saturates" claim, read as the thesis's Fig. 10.7: the seeds' mean cost after each
    learning iteration, normalised to [0, 1], saturates within ``bound`` iterations. It holds
    when it stays in :data:`SATURATION_BAND` from an iteration at most ``bound`` on, with at
    least one later iteration to show it stays; it does not hold when it saturates later or not
    within the iterations recorded beyond ``bound``; else (the curve ends at the bound) not resolved."""
    curves = [c for c in (learning_iterations(r) for r in records
                          if r.get("status") == "ok" and r["task"] == claim.task and r["agent"] == claim.agent)
              if c]
    if len(curves) < MIN_SEEDS:
        return Verdict(claim, "pending", seeds=(len(curves), 0), paired=len(curves))
    n = min(len(c) for c in curves)
    mean = np.mean([c[:n] for c in curves], axis=0)
    k = saturation_iteration(mean)
    last = n - 1
    if k is not None and k <= claim.bound and k < last:
        verdict = "holds"
    elif (k is not None and k > claim.bound) or (k is None and last > claim.bound):
        verdict = "does not hold"
    else:
        verdict = "not resolved"
    per_seed = tuple(saturation_iteration(c) for c in curves)
    worst = max((s for s in per_seed if s is not None), default=math.nan)
    return Verdict(claim, verdict, float(k) if k is not None else math.nan, claim.bound, "", math.nan,
                   math.nan, math.nan, (len(curves), last), (float(worst), math.nan), len(curves))


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def _rows(records: Sequence[Mapping[str, Any]], claims: Sequence[Claim],
          periods: Mapping[str, float]) -> Tuple[List[List[str]], Dict[str, int]]:
    rows: List[List[str]] = []
    counts: Dict[str, int] = {v: 0 for v in VERDICTS}
    for claim in claims:
        v = check(claim, records, periods)
        counts[v.verdict] += 1
        what = "cost" if claim.quantity == COST else claim.quantity
        if claim.relation == "saturates":
            against = f"within {_num(claim.bound)} iterations"
            settles = (f"saturates at iteration {_num(v.agent_mean)} of {v.seeds[1]}" if math.isfinite(v.agent_mean)
                       else f"has not settled by iteration {v.seeds[1]}, its last")
            ours = (f"{v.seeds[0]} seeds recorded" if v.verdict == "pending" else
                    f"the seeds' mean curve {settles} (normalised cost <= {SATURATION_BAND:g} from there on; the "
                    f"latest seed's own curve: {_num(v.worst[0])}; {v.seeds[0]} seeds)")
        elif claim.relation in ("at most", "at least"):
            against = f"{claim.relation} {_num(claim.bound)}"
            ours = (f"{v.seeds[0]} seeds recorded" if v.verdict == "pending" else
                    f"{_num(v.agent_mean)} [{_num(v.lo)}, {_num(v.hi)}] (worst seed {_num(v.worst[0])}; "
                    f"{v.seeds[0]} seeds)")
        else:
            if v.verdict == "pending":
                ours = f"{v.seeds[0]} / {v.seeds[1]} seeds recorded, {v.paired} of them paired"
            else:
                ours = (f"{_num(v.agent_mean)} vs {_num(v.baseline_mean)} (worst seeds {_num(v.worst[0])} vs "
                        f"{_num(v.worst[1])}): ratio {_num(v.ratio)} [{_num(v.lo)}, {_num(v.hi)}] "
                        f"({v.paired} paired seeds)")
                if v.success[0] is not None and v.success[1] is not None:
                    ours += f"; success {100 * v.success[0]:.0f}% vs {100 * v.success[1]:.0f}%"
            against = claim.baseline
            if claim.baseline == REFERENCE:
                kind = "tuned constant" if v.baseline == TUNED_REFERENCE else "the better fixed"
                against = f"{v.baseline} ({kind})" if v.baseline else "the reference constant"
            against = f"{claim.agent} {'~' if claim.relation == 'similar' else 'vs'} {against}"
        rows.append([claim.source, claim.text, f"\"{claim.quote}\"" if claim.quote else "-", task_label(claim.task),
                     against, what, claim.thesis or "-", ours, f"**{v.verdict}**"])
    return rows, counts


def _tally(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{n} {verdict}" for verdict, n in counts.items() if n)


_METHOD = ("paired by seed (both sides ran each seed's evaluation episodes): the geometric mean of the per-seed "
           "ratios method / baseline (lower is better for every quantity here; cost = -return per episode), "
           "with a 95% paired t-interval on their logs, beside the two means over seeds, each side's worst "
           "seed and, where the task says whether an episode succeeded, each side's share of successful "
           "episodes. Holds: the interval lies below 1; does not hold: above 1; not resolved: it contains 1; "
           f"pending: fewer than {MIN_SEEDS} seeds that both sides recorded. A claim of similar performance "
           f"(~) holds when the whole interval lies within 1 +- {SIMILAR_MARGIN:g}, and does not hold when it "
           "lies wholly outside; a claim of at most (at least) a bound compares the mean over seeds, with its "
           "95% t-interval, with the bound")


def claims_table(records: Iterable[Mapping[str, Any]], claims: Sequence[Claim] = CLAIMS,
                 findings: Sequence[Claim] = FINDINGS) -> List[str]:
    """The Markdown sections "Which thesis claims hold" (``claims``: the thesis's, each with its
    sentence) and "Benchmark findings" (``findings``: this project's own questions), one row per
    claim with its verdict."""
    recs = list(records)
    periods = control_periods(recs)
    rows, counts = _rows(recs, claims, periods)
    header = ["Thesis", "Claim", "The thesis says", "Task", "Compared", "Quantity", "Thesis figures",
              "Ours: mean vs mean (worst seeds), paired ratio [95% CI]", "Verdict"]
    lines = (["## Which thesis claims hold", "",
              f"Each of the thesis's claims, with its sentence, compared on the recorded entries {_METHOD}. "
              f"Now: {_tally(counts)}.", "",
              "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
             + ["| " + " | ".join(r) + " |" for r in rows] + [""])
    if findings:
        rows, counts = _rows(recs, findings, periods)
        header = ["Source", "Question", "Task", "Compared", "Quantity",
                  "Ours: mean vs mean (worst seeds), paired ratio [95% CI]", "Verdict"]
        rows = [r[:2] + r[3:6] + r[7:] for r in rows]  # no sentence, no thesis figures
        lines += (["## Benchmark findings", "",
                   "This project's own questions, which the thesis does not ask (each learner against the tuned "
                   "constant, PILCO with gains held per episode rather than the thesis's state-feedback policy, "
                   f"the DrawerOpening task, a qualitative real-robot task in the thesis), checked alike. "
                   f"Now: {_tally(counts)}.", "",
                   "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                  + ["| " + " | ".join(r) + " |" for r in rows] + [""])
    return lines


def _median_cost(records: Sequence[Mapping[str, Any]], task: str, agent: str) -> float:
    row = _summary(records, task, agent)
    return row.median_episode_cost if row is not None else math.nan


def verdict_notes(records: Iterable[Mapping[str, Any]], claims: Sequence[Claim] = CLAIMS,
                  findings: Sequence[Claim] = FINDINGS) -> List[str]:
    """The Markdown section "Reading the verdicts": for every claim and finding that does not
    hold or is not resolved, each paired seed's value on both sides and its ratio, and for the
    cost the median episode cost of both sides (far below the mean where a few failed episodes
    dominate it). Every figure comes from the records."""
    recs = list(records)
    periods = control_periods(recs)
    lines: List[str] = []
    for claim in (*claims, *findings):
        v = check(claim, recs, periods)
        if v.verdict not in ("does not hold", "not resolved") or claim.relation in BOUNDED:
            continue
        exp = latest_records(r for r in recs
                             if not claim.experiment or str(r.get("profile", "")).endswith(f"-{claim.experiment}"))
        dt = periods.get(claim.task)
        a = _per_seed(exp, claim.task, claim.agent, claim.quantity, dt)
        b = _per_seed(exp, claim.task, v.baseline, claim.quantity, dt)
        seeds = sorted(set(a) & set(b))
        per_seed = "; ".join(f"seed {s}: {_num(a[s])} vs {_num(b[s])} ({_num(a[s] / b[s]) if b[s] else '-'})"
                             for s in seeds)
        what = "cost" if claim.quantity == COST else claim.quantity
        note = (f"- **{claim.text}** ({task_label(claim.task)}, {what}; {claim.agent} vs {v.baseline}): "
                f"{v.verdict}. Per seed, {claim.agent} vs {v.baseline} (ratio): {per_seed}.")
        if claim.quantity == COST:
            note += (f" Median episode cost {_num(_median_cost(exp, claim.task, claim.agent))} vs "
                     f"{_num(_median_cost(exp, claim.task, v.baseline))}.")
        if v.success[0] is not None and v.success[1] is not None:
            note += f" Successful episodes {100 * v.success[0]:.0f}% vs {100 * v.success[1]:.0f}%."
        lines.append(note)
    if not lines:
        return []
    return (["## Reading the verdicts", "",
             "Every claim and finding above that does not hold or is not resolved, seed by seed, generated from "
             "the same records: a verdict that one seed decides shows here.", ""] + lines + [""])


__all__ = ["BOUNDED", "CLAIMS", "COST", "FINDINGS", "FOLLOWS_FORCE", "LEARNING_CURVE", "MIN_SEEDS", "REFERENCE",
           "RELATIONS", "SATURATION_BAND", "SIMILAR_MARGIN", "VERDICTS", "WELL_CORRELATED", "Claim", "Verdict",
           "check", "claims_table", "learning_iterations", "saturation_iteration", "verdict_notes"]
