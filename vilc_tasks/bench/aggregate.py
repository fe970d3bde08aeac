"""Scores aggregated over tasks with rliable: IQM, probability of improvement, performance profiles.

Agarwal et al. (2021, "Deep RL at the edge of the statistical precipice") advise, for few
seeds, the interquartile mean (IQM) of normalised scores over all runs and tasks with
stratified-bootstrap intervals, the probability that a run of one agent beats a run of
another, and performance profiles (the share of runs scoring above tau) instead of a mean
over tasks. The normalised score here is the headroom score of each seed: 0 = the tuned
constant, 1 = the privileged oracle (see :func:`~vilc_tasks.bench.summary.headroom_scores`).
A task enters when it has at least :data:`~vilc_tasks.bench.summary.MIN_HEADROOM` headroom
(a flatter task's scores divide by next to nothing); an agent enters with the tasks it has
scores on, every task with the same number of seeds (rliable's run x task matrix).
"""
from __future__ import annotations

import contextlib
import warnings
from typing import Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from rliable import library as rly
from rliable import metrics

from vilc_tasks.bench.summary import ORACLE, TUNED_REFERENCE, AgentSummary, task_headroom

#: bootstrap replications and seed of the report's intervals (reproducible tables)
REPS, SEED = 2000, 0
#: thresholds of the performance profile (headroom score)
TAUS = np.linspace(-1.0, 1.0, 41)
#: the key of the performance-profile plot among a report's plot paths, and its file name
PROFILE_PLOT, PROFILE_PLOT_FILE = "aggregate:profiles", "performance_profiles.png"


def score_matrices(tables: Mapping[str, Sequence[AgentSummary]]) -> Tuple[List[str], Dict[str, np.ndarray]]:
    """(tasks with headroom, agent -> (runs, tasks) headroom scores), for each agent that has
    scores on every such task with as many seeds on each (the bounds left out)."""
    tasks = []
    for task, rows in sorted(tables.items()):
        room = task_headroom(rows)
        if room is not None and not room.flat:
            tasks.append(task)
    scores: Dict[str, Dict[str, Tuple[float, ...]]] = {}
    for task in tasks:
        for s in tables[task]:
            if s.status == "ok" and s.agent not in (TUNED_REFERENCE, ORACLE) and s.headroom_scores:
                scores.setdefault(s.agent, {})[task] = s.headroom_scores
    out = {}
    for agent, per_task in sorted(scores.items()):
        runs = {len(v) for v in per_task.values()}
        if set(per_task) == set(tasks) and len(runs) == 1:
            out[agent] = np.array([per_task[t] for t in tasks], dtype=float).T
    return tasks, out


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """rliable hands arch a RandomState, which arch 7 announces it will stop taking."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
        yield


def _estimates(scores: Mapping[str, np.ndarray]) -> Tuple[Dict[str, np.ndarray], Dict[str, np.ndarray]]:
    def aggregate(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    with _quiet():
        return rly.get_interval_estimates(dict(scores), aggregate, reps=REPS, random_state=np.random.RandomState(SEED))


def improvement_over_tuned(scores: Mapping[str, np.ndarray]) -> Tuple[Dict[str, float], Dict[str, np.ndarray]]:
    """Per agent, P(a run of it scores above the tuned constant on a task), with its interval:
    the tuned constant scores 0 on every run, ties count half."""
    pairs = {agent: (x, np.zeros_like(x)) for agent, x in scores.items()}
    with _quiet():
        return rly.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=REPS,
                                          random_state=np.random.RandomState(SEED))


def aggregate_table(tables: Mapping[str, Sequence[AgentSummary]], plot: Optional[str] = None) -> List[str]:
    """The markdown section of the aggregate scores, with the performance profiles' image
    ``plot`` (a path relative to the page) where given; empty where no agent has a score matrix."""
    tasks, scores = score_matrices(tables)
    if not scores:
        return []
    point, interval = _estimates(scores)
    p_point, p_interval = improvement_over_tuned(scores)
    names = ", ".join(t.split("/")[-1].rsplit("-", 1)[0] for t in tasks)
    runs = {agent: x.shape[0] for agent, x in scores.items()}
    lines = [
        "### Aggregate over the tasks with headroom (rliable)", "",
        f"Headroom scores of every run (seed) on {names}: interquartile mean (IQM) and mean with 95% "
        f"stratified-bootstrap intervals ({REPS} replications), and the probability that a run beats the "
        "tuned constant on a task (rliable; Agarwal et al. 2021). 0 = the tuned constant, 1 = the oracle.", "",
        "| Agent | IQM [95% CI] | Mean [95% CI] | P(run beats tuned) [95% CI] | Runs x tasks |",
        "|---|---|---|---|---|",
    ]
    order = sorted(scores, key=lambda a: -point[a][0])
    for agent in order:
        (iqm, mean), ((iqm_lo, mean_lo), (iqm_hi, mean_hi)) = point[agent], interval[agent]
        p, (p_lo, p_hi) = float(p_point[agent]), np.ravel(p_interval[agent])
        lines.append(f"| {agent} | {iqm:.2f} [{iqm_lo:.2f}, {iqm_hi:.2f}] | {mean:.2f} [{mean_lo:.2f}, {mean_hi:.2f}] "
                     f"| {p:.2f} [{p_lo:.2f}, {p_hi:.2f}] | {runs[agent]} x {len(tasks)} |")
    lines.append("")
    if plot is not None:
        lines += ["Performance profiles: the share of runs whose headroom score exceeds tau, with 95% "
                  "stratified-bootstrap bands.", "", f"![performance profiles]({plot})", ""]
    return lines


def performance_profiles(tables: Mapping[str, Sequence[AgentSummary]],
                         taus: Optional[np.ndarray] = None) -> Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Agent -> (taus, share of runs with a headroom score above tau, its (2, n) interval)."""
    taus = TAUS if taus is None else np.asarray(taus, dtype=float)
    _, scores = score_matrices(tables)
    if not scores:
        return {}
    np.random.seed(SEED)  # rliable's profile bootstrap draws from numpy's global generator
    profiles, intervals = rly.create_performance_profile(dict(scores), taus, reps=REPS)
    return {agent: (taus, profiles[agent], intervals[agent]) for agent in scores}


def plot_performance_profiles(tables: Mapping[str, Sequence[AgentSummary]], path: str) -> Optional[str]:
    """Write the performance profiles as a PNG at ``path``; None (nothing written) without scores."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    profiles = performance_profiles(tables)
    if not profiles:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for agent, (taus, share, band) in sorted(profiles.items()):
        (line,) = ax.plot(taus, share, label=agent)
        ax.fill_between(taus, band[0], band[1], color=line.get_color(), alpha=0.15)
    ax.axvline(0.0, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("headroom score tau (0 = tuned constant, 1 = oracle)")
    ax.set_ylabel("share of runs scoring above tau")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


__all__: Sequence[str] = ("PROFILE_PLOT", "PROFILE_PLOT_FILE", "aggregate_table", "improvement_over_tuned",
                          "performance_profiles", "plot_performance_profiles", "score_matrices")
