"""Per-(agent, task) summaries of a results file: the scores the leaderboard's tables print.

- Every mean over seeds carries a 95% Student-t confidence interval
  (:func:`~vilc_tasks.bench.statistics.mean_ci`); with one seed there is no interval.
- A task's score is the **cost relative to a fixed reference** that every run has
  (:func:`reference_agent`): the constant stiffness :data:`TUNED_REFERENCE` tuned on training
  episodes where it ran, else the best of the fixed-stiffness baselines :data:`REFERENCE_AGENTS`
  that ran on the task, else the hand-set :data:`FALLBACK_REFERENCE` (force-tracking tasks).
- With the privileged :data:`ORACLE` recorded too, a task has a **headroom** (:func:`task_headroom`,
  1 - C_oracle / C_tuned) and every agent a **headroom score** (:func:`headroom_scores`,
  (C_tuned - C_agent) / (C_tuned - C_oracle)), paired by seed on the oracle's episodes.
  Rewards are -cost, so an agent's score is its mean episode cost over the reference's: 1 = as
  good as the reference, < 1 better. Unlike min-max over the agents present, one outlier cannot
  squash everyone else together.
- Across tasks, scores are aggregated with a geometric mean and a stratified bootstrap
  (seeds resampled within each task), as rliable does (:func:`overall_scores`).

The reference agents named here are the leaderboard's own baselines (:mod:`vilc_tasks.agents.baselines`,
:mod:`~vilc_tasks.agents.tuned`, :mod:`~vilc_tasks.agents.oracle`): the ends every score is read
between.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from vilc_tasks.bench.records import latest_records
from vilc_tasks.bench.statistics import NO_ESTIMATE, Curve, Estimate, geometric_mean_ci, mean_ci
from vilc_tasks.bench.tasks import DEFAULT_BACKEND, split_entry_task

#: the reference of every score where it ran: the constant stiffness tuned on training episodes
TUNED_REFERENCE = "tuned"
#: the privileged upper bound: a schedule optimised per evaluation episode in hindsight
ORACLE = "oracle"
#: a task whose headroom (1 - C_oracle / C_tuned) is below this cannot tell learners apart
MIN_HEADROOM = 0.05
#: fixed-stiffness baselines; where ``tuned`` did not run, the best of those that ran on a task
#: is its reference
REFERENCE_AGENTS: Tuple[str, ...] = ("compliant", "stiff", "fixed")
#: the reference where no fixed-stiffness baseline ran (the hand-set gains of the force-tracking tasks)
FALLBACK_REFERENCE = "adaptive"


def task_label(task_id: str) -> str:
    """Short task name: ``"vilc/Push-v0"`` -> ``"Push"``, ``"vilc/Push-v0@maniskill"`` ->
    ``"Push (maniskill)"``."""
    task_id, backend = split_entry_task(task_id)
    name = re.sub(r"-v\d+$", "", task_id.split("/")[-1])
    return name if backend == DEFAULT_BACKEND else f"{name} ({backend})"


def short_task_labels(tasks: Sequence[str]) -> Dict[str, str]:
    """Column labels for narrow tables: the capitals of each word (``"CartesianCompliance"``
    -> ``"CC"``, ``"SweepForceTracking-HFMC"`` -> ``"SFT-HFMC"``), ``@ms`` etc. for another
    backend; a number is added where two tasks would share one."""
    out: Dict[str, str] = {}
    for task in tasks:
        task_id, backend = split_entry_task(task)
        name = re.sub(r"-v\d+$", "", task_id.split("/")[-1])
        label = "-".join("".join(c for c in part if c.isupper() or c.isdigit()) or part for part in name.split("-"))
        if backend != DEFAULT_BACKEND:
            label += f"@{backend[:2]}"
        base, i = label, 2
        while label in out.values():
            label, i = f"{base}{i}", i + 1
        out[task] = label
    return out


def slug(task_id: str) -> str:
    """A file-name-safe form of a task id."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", task_id)


# -- training curves ----------------------------------------------------------------


#: per-episode training costs an agent may report in its train stats (the summed env cost, or
#: the force MSE of a force-tracking learner); the first one found is the agent's learning curve
LEARNING_CURVE_KEYS = ("episode_costs", "episode_force_mse")


def episode_costs(records: Iterable[Mapping[str, Any]]) -> Dict[str, Dict[str, Tuple[str, List[np.ndarray]]]]:
    """Task -> agent -> (key, one array per seed): the cost of every training episode of the
    agents that learn in episodes (:data:`LEARNING_CURVE_KEYS`), seeds in record order."""
    out: Dict[str, Dict[str, Tuple[str, List[np.ndarray]]]] = {}
    for rec in latest_records(records):
        stats = rec.get("train_stats") or {} if rec["status"] == "ok" else {}
        key = next((k for k in LEARNING_CURVE_KEYS if stats.get(k)), None)
        if key is not None:
            per_task = out.setdefault(rec["task"], {})
            per_task.setdefault(rec["agent"], (key, []))[1].append(np.abs(np.asarray(stats[key], dtype=float)))
    return out


def training_curve(record: Mapping[str, Any]) -> Curve:
    """(samples, return) points of an entry's training: a fine-tuning's evaluations
    (``curve``, the first at 0 samples), the agent's own evaluations during training (``eval``),
    or the returns of its training episodes (``episode_returns`` at ``episode_end_samples``)."""
    stats = record.get("train_stats") or {}
    if stats.get("curve"):
        return tuple((float(p["samples"]), float(p["return_mean"])) for p in stats["curve"])
    if stats.get("eval"):
        return tuple((float(e["samples"]), float(e["mean_return"])) for e in stats["eval"])
    if stats.get("episode_returns") and stats.get("episode_end_samples"):
        return tuple(zip(map(float, stats["episode_end_samples"]), map(float, stats["episode_returns"])))
    return ()


# -- summaries ----------------------------------------------------------------------
@dataclass
class AgentSummary:
    """One agent on one task, aggregated over seeds.

    Attributes:
        agent, task: names.
        status: "ok" if any seed ran, else "not_applicable" or "error".
        seeds: seeds that ran.
        returns: each seed's mean episode return.
        ret: mean of ``returns`` with its Student-t interval.
        return_std: std over seeds of ``returns`` (0 with one seed).
        cost_ratios: each seed's mean episode cost over the reference's mean over seeds.
        cost_ratio: mean episode cost over the reference's (:func:`reference_agent`), with its
            interval; NaN without a reference. 1 = as good as the reference, < 1 better.
        reference: the task's reference agent ("" if none).
        mean_cost: mean cost per step, averaged over seeds.
        median_episode_cost: the median cost (= -return) of all evaluation episodes of all
            seeds: a mean dominated by a few failed episodes shows here (NaN without episodes).
        metrics: task metric -> its mean over seeds with interval.
        samples: mean training samples (env steps) per seed on this task.
        wall_time_s: mean train + evaluation time per seed (s).
        note: reason for a skip, errors of failed seeds.
        trained_on: task id the agent learnt on (the transfer source for a transfer agent).
        transferred: learnt once on the transfer source and reused here with no retraining.
        fine_tuned_from: label of the transferred agent a fine-tuning started from ("" if none).
        source_samples: mean samples per seed it used there (transfer agents).
        curves: per seed, the (samples, return) points of its training curve, if it records
            one (fine-tuning evaluations; evaluations during training; training episodes).
        curve_reset_seeds: per curve (one per seed, as ``curves``), the evaluation seeds (env
            reset seeds) of its points (() for a seed that records none).
        episode_returns: reset seed -> return of every evaluation episode of every seed.
    """

    agent: str
    task: str
    status: str
    seeds: Tuple[int, ...] = ()
    returns: Tuple[float, ...] = ()
    ret: Estimate = NO_ESTIMATE
    return_std: float = math.nan
    cost_ratios: Tuple[float, ...] = ()
    cost_ratio: Estimate = NO_ESTIMATE
    reference: str = ""
    mean_cost: float = math.nan
    median_episode_cost: float = math.nan
    metrics: Dict[str, Estimate] = field(default_factory=dict)
    samples: float = math.nan
    wall_time_s: float = math.nan
    note: str = ""
    trained_on: str = ""
    transferred: bool = False
    fine_tuned_from: str = ""
    source_samples: float = 0.0
    curves: Tuple[Curve, ...] = ()
    curve_reset_seeds: Tuple[Tuple[int, ...], ...] = ()
    episode_returns: Mapping[int, float] = field(default_factory=dict)
    seed_episodes: Mapping[int, Tuple[int, ...]] = field(default_factory=dict)
    stiffness: Tuple[float, ...] = ()
    headroom_scores: Tuple[float, ...] = ()
    headroom_score: Estimate = NO_ESTIMATE

    @property
    def return_mean(self) -> float:
        return self.ret.mean

    def return_on(self, reset_seeds: Sequence[int]) -> float:
        """Mean return of this agent's evaluation episodes reset with ``reset_seeds`` (those it
        has; NaN if none): the figure to compare a curve evaluated on those episodes with."""
        returns = [self.episode_returns[r] for r in reset_seeds if r in self.episode_returns]
        return float(np.mean(returns)) if returns else math.nan


#: the episode metrics that say whether an episode did what the task asks (0 / 1, or the share
#: of episodes): the push completed, the drawer opened, the water poured ("success"), the force
#: settled ("settled", force tracking)
SUCCESS_METRICS: Tuple[str, ...] = ("success", "settled")


def success_rate(summary: AgentSummary) -> Optional[float]:
    """The agent's share of successful evaluation episodes (mean over seeds), where the task has
    a success metric."""
    for name in SUCCESS_METRICS:
        est = summary.metrics.get(name)
        if est is not None and math.isfinite(est.mean):
            return float(est.mean)
    return None


def reference_agent(rows: Sequence[AgentSummary]) -> Optional[AgentSummary]:
    """The task's reference: :data:`TUNED_REFERENCE` if it ran, else the best (highest mean
    return) of :data:`REFERENCE_AGENTS` that ran, else :data:`FALLBACK_REFERENCE` if it ran,
    else None."""
    ok = {s.agent: s for s in rows if s.status == "ok" and math.isfinite(s.return_mean)}
    if TUNED_REFERENCE in ok:
        return ok[TUNED_REFERENCE]
    fixed = [ok[a] for a in REFERENCE_AGENTS if a in ok]
    if fixed:
        return max(fixed, key=lambda s: s.return_mean)
    return ok.get(FALLBACK_REFERENCE)


#: metrics that are infinite in an episode that never reaches what they time (SweepForceTracking's
#: time to steady state: the force still outside the band at the last sample). A seed's figure
#: then counts such an episode at the episode's end (its length x the control period, a lower
#: bound) instead of becoming infinite, and :data:`SETTLED` says how many episodes got there.
CENSORED_AT_EPISODE_END: Tuple[str, ...] = ("time_to_steady_state_s",)
#: the derived metric: share of a seed's evaluation episodes with a finite time to steady state
SETTLED = "settled"


def control_periods(records: Iterable[Mapping[str, Any]]) -> Dict[str, float]:
    """Task -> control period (s), from the records that keep a trace (the first seed's)."""
    out: Dict[str, float] = {}
    for r in records:
        dt = (r.get("trace") or {}).get("dt")
        if dt:
            out.setdefault(str(r["task"]), float(dt))
    return out


def seed_metric(record: Mapping[str, Any], name: str, dt: Optional[float] = None) -> Optional[float]:
    """An entry's figure of metric ``name`` (None if it has none): its recorded mean over the
    evaluation episodes, or, for a :data:`CENSORED_AT_EPISODE_END` metric that some episode
    never reached, the mean with those episodes counted at their end (``dt``: the task's control
    period in s, by default the record's trace's; :func:`control_periods`)."""
    metrics = record.get("metrics") or {}
    if name == SETTLED:
        values = _episode_values(record, CENSORED_AT_EPISODE_END[0])
        return None if values is None else float(np.mean([math.isfinite(v) for v, _ in values]))
    if name not in metrics:
        return None
    value = float(metrics[name])
    if math.isfinite(value) or name not in CENSORED_AT_EPISODE_END:
        return value
    values = _episode_values(record, name)
    dt = dt or (record.get("trace") or {}).get("dt")
    if values is None or not dt:
        return value
    return float(np.mean([v if math.isfinite(v) else length * float(dt) for v, length in values]))


def _episode_values(record: Mapping[str, Any], name: str) -> Optional[List[Tuple[float, int]]]:
    """(value of ``name``, length in steps) of every evaluation episode; None if any lacks it."""
    episodes = record.get("episodes") or ()
    values = [((e.get("metrics") or {}).get(name), e.get("length")) for e in episodes]
    if not values or any(v is None or n is None for v, n in values):
        return None
    return [(float(v), int(n)) for v, n in values]


def _median_episode_cost(records: Sequence[Mapping[str, Any]]) -> float:
    costs = [-float(e["return"]) for r in records for e in (r.get("episodes") or ()) if "return" in e]
    return float(np.median(costs)) if costs else math.nan


def _summary(task: str, agent: str, recs: Sequence[Mapping[str, Any]], dt: Optional[float] = None) -> AgentSummary:
    ok = sorted((r for r in recs if r["status"] == "ok"), key=lambda r: r["seed"])
    notes = [f"seed {r['seed']} failed: {r.get('error', '?')}" for r in recs if r["status"] == "error"]
    if not ok:
        skipped = [r for r in recs if r["status"] == "not_applicable"]
        status = "not_applicable" if skipped else "error"
        note = skipped[0].get("reason", "") if skipped else "; ".join(notes)
        return AgentSummary(agent, task, status, note=note)
    returns = tuple(float(r["return_mean"]) for r in ok)
    curved = [(r, c) for r, c in ((r, training_curve(r)) for r in ok) if c]
    names = sorted({m for r in ok for m in r.get("metrics", {})})
    if any(m in names for m in CENSORED_AT_EPISODE_END):
        names.append(SETTLED)
    return AgentSummary(
        agent, task, "ok", tuple(r["seed"] for r in ok), returns, mean_ci(returns),
        float(np.std(returns, ddof=1)) if len(returns) > 1 else 0.0,
        mean_cost=float(np.mean([r.get("mean_cost_mean", math.nan) for r in ok])),
        median_episode_cost=_median_episode_cost(ok),
        metrics={m: mean_ci([v for v in (seed_metric(r, m, dt) for r in ok) if v is not None]) for m in names},
        samples=float(np.mean([r.get("samples", 0) for r in ok])),
        wall_time_s=float(np.mean([r.get("wall_time_s", math.nan) for r in ok])), note="; ".join(notes),
        trained_on=str(ok[0].get("trained_on") or task), transferred=bool(ok[0].get("transferred", False)),
        fine_tuned_from=str(ok[0].get("fine_tuned_from") or ""),
        source_samples=float(np.mean([r.get("source_samples", 0) for r in ok])),
        curves=tuple(c for _, c in curved),
        curve_reset_seeds=tuple(tuple(int(x) for x in (r.get("train_stats") or {}).get("curve_reset_seeds", ()))
                                for r, _ in curved),
        episode_returns={int(e["reset_seed"]): float(e["return"]) for r in ok for e in (r.get("episodes") or ())
                         if "reset_seed" in e and "return" in e},
        seed_episodes={int(r["seed"]): tuple(int(e["reset_seed"]) for e in (r.get("episodes") or ())
                                             if "reset_seed" in e) for r in ok},
        stiffness=_mean_stiffness(ok),
    )


def _mean_stiffness(records: Sequence[Mapping[str, Any]]) -> Tuple[float, ...]:
    """Mean over seeds of the constant stiffness (N/m) a tuning search chose (() if none did)."""
    chosen = [(r.get("train_stats") or {}).get("stiffness") for r in records]
    if not chosen or any(c is None for c in chosen) or len({len(c) for c in chosen}) != 1:
        return ()
    return tuple(float(v) for v in np.mean(np.asarray(chosen, dtype=float), axis=0))


class Headroom(NamedTuple):
    """What a task lets a variable stiffness win over the tuned constant (:func:`task_headroom`).

    Attributes:
        tuned_cost, oracle_cost: mean episode cost of ``tuned`` and of the privileged ``oracle``
            on the oracle's evaluation episodes.
        headroom: 1 - C_oracle / C_tuned per seed, mean with its interval (a lower bound on
            the task's true headroom: a better optimiser can only lower C_oracle).
        episodes: the evaluation episodes (reset seeds) both ran, per seed.
    """

    tuned_cost: float
    oracle_cost: float
    headroom: Estimate
    episodes: Mapping[int, Tuple[int, ...]]

    @property
    def flat(self) -> bool:
        """Under :data:`MIN_HEADROOM`: the task cannot tell learners apart."""
        return not self.headroom.mean >= MIN_HEADROOM


def _costs_on(s: AgentSummary, reset_seeds: Sequence[int]) -> float:
    return -s.return_on(reset_seeds)


def task_headroom(rows: Sequence[AgentSummary]) -> Optional[Headroom]:
    """The task's :class:`Headroom` from its ``tuned`` and ``oracle`` rows, paired by seed on the
    episodes both ran; None without both."""
    ok = {s.agent: s for s in rows if s.status == "ok"}
    tuned, oracle = ok.get(TUNED_REFERENCE), ok.get(ORACLE)
    if tuned is None or oracle is None:
        return None
    episodes = {seed: tuple(r for r in oracle.seed_episodes.get(seed, ()) if r in tuned.episode_returns)
                for seed in oracle.seeds}
    episodes = {seed: eps for seed, eps in episodes.items() if eps}
    if not episodes:
        return None
    per_seed = [1.0 - _costs_on(oracle, eps) / _costs_on(tuned, eps) for eps in episodes.values()]
    every = [r for eps in episodes.values() for r in eps]
    return Headroom(_costs_on(tuned, every), _costs_on(oracle, every), mean_ci(per_seed), episodes)


def headroom_scores(s: AgentSummary, rows: Sequence[AgentSummary], room: Headroom) -> Tuple[float, ...]:
    """Per seed of ``s`` that the oracle ran, (C_tuned - C_agent) / (C_tuned - C_oracle) on that
    seed's oracle episodes (paired: the same reset seeds for the three); 0 = the tuned constant,
    1 = the oracle, < 0 worse than the constant. A seed where the oracle wins nothing is left out."""
    ok = {r.agent: r for r in rows if r.status == "ok"}
    tuned, oracle = ok[TUNED_REFERENCE], ok[ORACLE]
    out = []
    for seed, eps in room.episodes.items():
        eps = tuple(r for r in eps if r in s.episode_returns)
        if not eps or seed not in s.seeds:
            continue
        c_tuned, c_oracle = _costs_on(tuned, eps), _costs_on(oracle, eps)
        if c_tuned - c_oracle > 0:
            out.append((c_tuned - _costs_on(s, eps)) / (c_tuned - c_oracle))
    return tuple(out)


def summarise(records: Iterable[Mapping[str, Any]]) -> Dict[str, List[AgentSummary]]:
    """Task id -> agent summaries, lowest cost relative to the task's reference first (then
    highest return)."""
    by_pair: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    latest = latest_records(records)
    for rec in latest:
        by_pair.setdefault((rec["task"], rec["agent"]), []).append(rec)
    periods = control_periods(latest)
    tables: Dict[str, List[AgentSummary]] = {}
    for (task, agent), recs in sorted(by_pair.items()):
        tables.setdefault(task, []).append(_summary(task, agent, recs, periods.get(task)))
    for rows in tables.values():
        ref = reference_agent(rows)
        ref_cost = -ref.return_mean if ref is not None else math.nan
        room = task_headroom(rows)
        for s in rows:
            if s.status != "ok" or ref is None:
                continue
            s.reference = ref.agent
            # an agent evaluated on part of the episodes (the oracle) is set against the reference's on those
            own = set(s.episode_returns)
            cost = -ref.return_on(sorted(own)) if own and own < set(ref.episode_returns) else ref_cost
            if cost > 0:
                s.cost_ratios = tuple(-r / cost for r in s.returns)
                s.cost_ratio = mean_ci(s.cost_ratios, floor=0.0)
            if room is not None:
                s.headroom_scores = headroom_scores(s, rows, room)
                s.headroom_score = mean_ci(s.headroom_scores)
        rows.sort(key=lambda r: (r.status != "ok", _nan_last(r.cost_ratio.mean), _nan_last(-r.return_mean), r.agent))
    return tables


def _nan_last(x: float) -> float:
    return x if math.isfinite(x) else math.inf


@dataclass(frozen=True)
class OverallScore:
    """One agent across tasks.

    Attributes:
        agent: its label.
        per_task: task id -> its summary there (any status).
        aggregate: geometric mean over the scored tasks of the cost relative to each task's
            reference, with the stratified bootstrap interval; ``n`` = scored tasks.
    """

    agent: str
    per_task: Dict[str, AgentSummary]
    aggregate: Estimate


def overall_scores(tables: Mapping[str, Sequence[AgentSummary]]) -> List[OverallScore]:
    """Every agent's :class:`OverallScore`, the lowest geometric-mean cost ratio first."""
    agents = sorted({s.agent for rows in tables.values() for s in rows})
    out = []
    for agent in agents:
        per_task = {task: s for task, rows in tables.items() for s in rows if s.agent == agent}
        samples = [s.cost_ratios for s in per_task.values() if s.status == "ok" and s.cost_ratios]
        out.append(OverallScore(agent, per_task, geometric_mean_ci(samples)))
    out.sort(key=lambda o: (_nan_last(o.aggregate.mean), -o.aggregate.n, o.agent))
    return out
