"""The Markdown leaderboard of a results file.

Cells of a mean over seeds read ``mean [lo, hi]``: the 95% Student-t interval over seeds
(no interval with one seed). Tables, in order:

- overall: per task, each agent's cost relative to the task's reference (one row names the
  reference agent) and the geometric mean over tasks with a stratified-bootstrap interval;
- headroom (tasks with the tuned constant and the oracle recorded);
- the tables a profile's :class:`~vilc_tasks.bench.profiles.ReportExtras` add (a study's own);
- backend parity (tasks run on more than one simulator);
- one table per task: return, cost relative to the reference, the task's metrics, samples,
  wall-clock time and seeds; where agents learn in episodes, the cost of each training
  episode against what the other agents' evaluation episodes cost.

The cell formats (:func:`fmt_number`, :func:`fmt_estimate`, :func:`fmt_ratio`,
:func:`fmt_ratio_estimate`) and :func:`markdown_table` are those of every table, a study's too.
"""
from __future__ import annotations

import math
from datetime import datetime, timezone
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence

from vilc_tasks.bench.aggregate import PROFILE_PLOT, aggregate_table
from vilc_tasks.bench.profiles import ReportExtras
from vilc_tasks.bench.records import RESULTS_FILE, latest_records, same_kernels
from vilc_tasks.bench.statistics import Estimate, mean_ci
from vilc_tasks.bench.summary import (
    FALLBACK_REFERENCE,
    MIN_HEADROOM,
    ORACLE,
    REFERENCE_AGENTS,
    TUNED_REFERENCE,
    AgentSummary,
    episode_costs,
    overall_scores,
    short_task_labels,
    success_rate,
    summarise,
    task_headroom,
    task_label,
)
from vilc_tasks.bench.tasks import DEFAULT_BACKEND, split_entry_task

#: Metrics listed first in a task's table when it reports them.
PREFERRED_METRICS = ("success", "max_deviation_m", "mean_deviation_m", "final_error_m")
# how the legends read the interval of "Cost / ref" (the claims resample the reference's seeds too)
COST_RATIO_INTERVAL = ("its interval is over the agent's per-seed costs against the reference's mean, so it can "
                       "differ from the interval of a claim, which pairs the two sides by seed (a paired t-interval "
                       "on the per-seed log ratios)")


def fmt_number(x: Optional[float]) -> str:
    """A number in a table cell: 3 significant digits under 1, 2 decimals under 100, else whole."""
    if x is None or not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def fmt_estimate(e: Estimate, fmt=fmt_number) -> str:
    """``mean [lo, hi]``; the mean alone with one seed; "n/a" without a value."""
    if not math.isfinite(e.mean):
        return "n/a"
    return f"{fmt(e.mean)} [{fmt(e.lo)}, {fmt(e.hi)}]" if e.has_interval else fmt(e.mean)


def fmt_ratio(x: float) -> str:
    """Cost ratios share one format so 0.996 does not print as a bare "1"."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.2f}" if abs(x) < 100 else f"{x:.0f}"


def fmt_ratio_estimate(e: Estimate) -> str:
    """A ratio's mean with its interval ("-" without a value)."""
    return fmt_estimate(e, fmt_ratio) if math.isfinite(e.mean) else "-"


def metric_order(names: Iterable[str]) -> List[str]:
    """Metric names, the :data:`PREFERRED_METRICS` first."""
    names = set(names)
    return [m for m in PREFERRED_METRICS if m in names] + sorted(names - set(PREFERRED_METRICS))


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    """A Markdown table's lines (a ``|`` in a cell becomes ``/``)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell.replace("|", "/") for cell in row) + " |" for row in rows]
    return lines


def _status_cell(s: AgentSummary) -> str:
    return "n/a" if s.status == "not_applicable" else "failed"


def overall_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Cost relative to each task's reference (mean over seeds) per task, then the geometric
    mean over the agent's scored tasks with its stratified-bootstrap interval."""
    tasks = list(tables)
    labels = short_task_labels(tasks)
    refs = {task: next((s.reference for s in rows if s.reference), "") for task, rows in tables.items()}
    body = [["*reference*"] + [refs[t] or "none" for t in tasks] + ["", ""]]
    for score in overall_scores(tables):
        cells = []
        for task in tasks:
            s = score.per_task.get(task)
            if s is None:
                cells.append("")
            elif s.status != "ok":
                cells.append(_status_cell(s))
            else:
                rate = success_rate(s)
                cells.append(fmt_ratio(s.cost_ratio.mean) + ("" if rate is None else f" ({100 * rate:.0f}%)"))
        scored = sum(1 for t in tasks if refs[t])
        name = f"{score.agent} (privileged)" if score.agent == ORACLE else score.agent
        body.append([name] + cells + [fmt_ratio_estimate(score.aggregate), f"{score.aggregate.n}/{scored}"])
    legend = ", ".join(f"{labels[t]} = {task_label(t)}" for t in tasks)
    return (["## Overall: cost relative to the reference", "",
             "Per task: the agent's mean episode cost over the reference's (1 = as good as the reference, "
             f"< 1 better). The reference is {TUNED_REFERENCE} (a constant stiffness tuned on training episodes) "
             f"where it ran, else the best of the fixed-stiffness baselines {', '.join(REFERENCE_AGENTS)} "
             f"that ran on the task, else the hand-set {FALLBACK_REFERENCE} (first row). Geo. mean: geometric mean "
             "over the tasks the agent was scored on (Tasks), with a 95% stratified bootstrap interval (seeds "
             "resampled within each task). In brackets, where the task says whether an episode succeeded: the "
             "share of successful evaluation episodes (push completed, drawer opened, water poured, force "
             "settled). Tasks: " + legend + ".", ""]
            + markdown_table(["Agent"] + [labels[t] for t in tasks] + ["Geo. mean [95% CI]", "Tasks"], body) + [""])


def headroom_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Per task with ``tuned`` and ``oracle`` records: the tuned constant, both costs, the headroom
    1 - C_oracle / C_tuned, and every agent's headroom score there; nothing without such a task."""
    rooms = {task: task_headroom(rows) for task, rows in tables.items()}
    rooms = {task: room for task, room in rooms.items() if room is not None}
    if not rooms:
        return []
    body = []
    for task, room in rooms.items():
        tuned = next(s for s in tables[task] if s.agent == TUNED_REFERENCE)
        k = ", ".join(f"{v:.0f}" for v in tuned.stiffness) if tuned.stiffness else ""
        n = sum(len(e) for e in room.episodes.values())
        body.append([task_label(task), k, fmt_number(room.tuned_cost), fmt_number(room.oracle_cost),
                     fmt_ratio_estimate(room.headroom), f"{n} ({len(room.episodes)} seeds)",
                     "under 5%: cannot tell learners apart" if room.flat else ""])
    agents = sorted({s.agent for task in rooms for s in tables[task]
                     if s.status == "ok" and s.headroom_scores and s.agent not in (TUNED_REFERENCE, ORACLE)})
    scores = []
    for agent in agents:
        cells = []
        for task in rooms:
            s = next((r for r in tables[task] if r.agent == agent), None)
            cells.append(fmt_ratio_estimate(s.headroom_score) if s is not None and s.headroom_scores else "")
        scores.append([agent] + cells)
    return (["## Headroom: how much a variable stiffness can win, and how much of it each agent gets", "",
             "tuned: the constant stiffness per adapted axis (N/m, mean over seeds) of lowest cost on training "
             "episodes apart from the evaluation episodes; the reference of every score. oracle (privileged: it "
             "knows each evaluation episode in advance): a stiffness schedule optimised per episode in hindsight "
             "on the simulator, starting from the tuned constant. Costs: mean episode cost on the oracle's "
             "episodes. Headroom: 1 - C_oracle / C_tuned, mean over seeds [95% interval]; a lower bound of what "
             f"the task lets a variable stiffness win. Under {MIN_HEADROOM:.0%} a task cannot tell learners apart.",
             ""]
            + markdown_table(["Task", "tuned K (N/m)", "C tuned", "C oracle", "Headroom [95% CI]", "Episodes", ""],
                             body)
            + ["", "Headroom score (C_tuned - C_agent) / (C_tuned - C_oracle), paired by seed on the oracle's "
                   "episodes, mean over seeds [95% interval]: 0 = the tuned constant, 1 = the oracle, < 0 worse "
                   "than the constant.", ""]
            + markdown_table(["Agent"] + [task_label(t) for t in rooms], scores) + [""])


def parity_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Every agent's return and metrics on robosuite and on the other backends, side by side,
    for each task that ran on more than one; empty if none did."""
    by_task: Dict[str, Dict[str, Dict[str, AgentSummary]]] = {}
    for task, rows in tables.items():
        task_id, backend = split_entry_task(task)
        for s in rows:
            if s.status == "ok":
                by_task.setdefault(task_id, {}).setdefault(s.agent, {})[backend] = s
    others = sorted({b for agents in by_task.values() for per in agents.values() for b in per} - {DEFAULT_BACKEND})
    body = []
    for task_id, agents in by_task.items():
        for agent, per in sorted(agents.items()):
            if DEFAULT_BACKEND not in per or not any(b in per for b in others):
                continue
            values = {"return": {b: s.return_mean for b, s in per.items()}}
            for m in metric_order({m for s in per.values() for m in s.metrics}):
                values[m] = {b: s.metrics[m][0] for b, s in per.items() if m in s.metrics}
            for m, vals in values.items():
                if DEFAULT_BACKEND not in vals:
                    continue
                row = [task_label(task_id), agent, m, fmt_number(vals[DEFAULT_BACKEND])]
                for b in others:
                    v = vals.get(b, math.nan)
                    r = vals[DEFAULT_BACKEND]
                    ratio = v / r if math.isfinite(v) and r not in (0.0,) and math.isfinite(r) else math.nan
                    row += [fmt_number(v), fmt_number(ratio)]
                body.append(row)
    if not body:
        return []
    header = ["Task", "Agent", "Metric", DEFAULT_BACKEND] + [c for b in others for c in (b, f"{b} / {DEFAULT_BACKEND}")]
    return (["## Backend parity", "", "The same agents with the same seeds on each simulator: mean over seeds of "
             "the return and of each task metric; the ratio is the other backend's value over robosuite's.", ""]
            + markdown_table(header, body) + [""])




def task_table(task: str, rows: Sequence[AgentSummary]) -> List[str]:
    """One task's table (best cost ratio first) and the notes of skipped or failed agents."""
    metric_names = metric_order({m for r in rows for m in r.metrics})
    scored = any(s.headroom_scores for s in rows)
    header = (["Agent", "Return", "Cost / ref"] + (["Headroom score"] if scored else []) + ["Median cost"]
              + metric_names + ["Samples", "Wall (s)", "Seeds"])
    body, notes = [], []
    for s in rows:
        if s.status != "ok":
            label = "not applicable" if s.status == "not_applicable" else "failed"
            body.append([s.agent, label] + [""] * (len(header) - 2))
            notes.append(f"- {s.agent}: {label}: {s.note}")
            continue
        name = f"{s.agent} (privileged)" if s.agent == ORACLE else s.agent
        body.append([name, fmt_estimate(s.ret), fmt_ratio_estimate(s.cost_ratio)]
                    + ([fmt_ratio_estimate(s.headroom_score) if s.headroom_scores else ""] if scored else [])
                    + [fmt_number(s.median_episode_cost)]
                    + [fmt_estimate(s.metrics[m]) if m in s.metrics else "" for m in metric_names]
                    + [f"{s.samples:.0f}", fmt_number(s.wall_time_s), str(len(s.seeds))])
        if s.note:
            notes.append(f"- {s.agent}: {s.note}")
    reference = next((s.reference for s in rows if s.reference), "")
    lines = [f"## {task}", "", f"Reference: {reference or 'none (no fixed-stiffness or hand-set baseline ran)'}.", ""]
    lines += markdown_table(header, body) + [""]
    return lines + (notes + [""] if notes else [])


#: what a training episode's cost is, per :data:`~vilc_tasks.bench.summary.LEARNING_CURVE_KEYS`
#: key, and the evaluated quantity of the other agents it is set against (None: the episode cost)
_EPISODE_COST = {"episode_costs": ("summed cost", None), "episode_force_mse": ("force MSE (N^2)", "force_mse")}


def learning_episodes_table(task: str, records: Sequence[Mapping[str, Any]],
                            rows: Sequence[AgentSummary]) -> List[str]:
    """The cost of every training episode of the agents that learn in episodes (the train stats
    of :data:`~vilc_tasks.bench.summary.LEARNING_CURVE_KEYS`), mean over seeds with its interval, above what each
    agent's evaluation episodes cost (the fixed baselines, the hand-set gains and the learnt
    policy itself). Empty if no agent on ``task`` learns in episodes."""
    learners = episode_costs(records).get(task, {})
    if not learners:
        return []
    names = sorted(learners)
    key = learners[names[0]][0]
    meaning, metric = _EPISODE_COST[key]
    length = max(len(r) for _, runs in learners.values() for r in runs)
    # the episodes every learner's seeds ran at random: train stats' episode_kinds, or episode_random
    kinds: Dict[int, str] = {}
    for rec in latest_records(records):
        if rec["task"] == task and rec["agent"] in learners and rec["status"] == "ok":
            stats = rec.get("train_stats") or {}
            listed = (stats.get("episode_kinds")
                      or ["random" if r else "policy" for r in stats.get("episode_random", ())])
            for i, kind in enumerate(listed):
                kinds[i] = kind if kinds.get(i, kind) == kind else "mixed"
    body = []
    for i in range(length):
        label = f"{i + 1} (random)" if kinds.get(i) == "random" else str(i + 1)
        body.append([label] + [fmt_estimate(mean_ci([r[i] for r in learners[a][1] if len(r) > i])) for a in names])
    for s in rows:
        if s.status != "ok" or (s.agent not in learners and s.samples > 0):
            continue
        value = s.metrics.get(metric) if metric else Estimate(-s.ret.mean, -s.ret.hi, -s.ret.lo, s.ret.n)
        if value is not None:  # a learnt policy's in its own column, a baseline's in every column
            body.append([f"evaluated: {s.agent}"] + [fmt_estimate(value) if s.agent == a or s.agent not in learners
                                                       else "" for a in names])
    seeds = {a: len(learners[a][1]) for a in names}
    return ([f"Training episodes: the {meaning} of each learning episode, mean over seeds; below, the {meaning} "
             "of an evaluation episode of each agent that did not learn here, and of the learnt policy.", ""]
            + markdown_table(["Episode"] + [f"{a} ({seeds[a]} seeds)" for a in names], body) + [""])


def pending_lines(pending: Sequence[Sequence[Any]]) -> List[str]:
    """A list of (agent, task, seed) entries not in the results yet; empty if none."""
    if not pending:
        return []
    by_pair: Dict[tuple, List[int]] = {}
    for agent, task, seed in pending:
        by_pair.setdefault((task, agent), []).append(int(seed))
    return ([f"## Pending ({len(pending)} entries)", ""]
            + [f"- {task_label(task)}: {agent}, seed{'s' if len(seeds) > 1 else ''} "
               f"{', '.join(map(str, sorted(seeds)))}" for (task, agent), seeds in sorted(by_pair.items())] + [""])


def rerun_lines(reruns: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]] = ()) -> List[str]:
    """The ``--rerun-each`` section (:mod:`vilc_tasks.bench.reruns`): each agent's latest rerun,
    its command, the recorded and the new mean return with their commits, and the differences;
    empty if there is none. A rerun of a record that ``records`` (the current ones) no longer
    hold, the entry having run again since, is marked superseded."""
    current = {(r["agent"], r["task"], r["seed"]): r.get("finished_at") for r in latest_records(records)
               if r.get("status") == "ok"}
    latest: Dict[str, Mapping[str, Any]] = {}
    for r in reruns:
        latest[r["agent"]] = r
    if not latest:
        return []

    def commit(stamp: Mapping[str, Any]) -> str:
        name = (stamp.get("commit") or "")[:10] or "not recorded"
        return f"`{name}`" + (" (modified)" if stamp.get("modified") else "")

    def kernels(r: Mapping[str, Any]) -> str:
        same = same_kernels(r["recorded"].get("machine"), r["rerun"].get("machine"))
        if same is None:
            return "not recorded"
        return "same" if same else f"other ({r['recorded']['machine'].get('torch_cpu')})"

    def recorded(r: Mapping[str, Any]) -> str:
        text = f"{fmt_number(r['recorded']['return_mean'])} ({commit(r['recorded'])})"
        now = current.get((r["agent"], r["task"], r["seed"]))
        if records and now is not None and now != r["recorded"].get("finished_at"):
            text += f"; superseded by the record of {now[:10]}"
        return text

    ran = [r for r in latest.values() if r["status"] == "ok"]
    rows = [[r["agent"], f"`{r['command']}`", recorded(r),
             f"{fmt_number(r['rerun']['return_mean'])} ({commit(r['rerun'])})",
             f"{r['difference']['return_mean']:.3g} ({r['difference']['return_mean_relative']:.1e})",
             f"{r['difference']['episode_return_max']:.3g}", kernels(r)] for r in ran]
    lines = ["## Reruns", "",
             "One entry per agent (its fastest) run again by `vilc-bench --rerun-each` at a later commit: the "
             "mean return as recorded and as rerun, the absolute (relative) difference of the mean return, "
             "the largest difference of one episode's return, and whether the record was made on the same "
             "CPU kernels (torch's instruction set and the BLAS core type). A learner reproduces its record "
             "bit for bit only on the same kernels: under other kernels its fits round differently and its "
             "training goes another way, as under another seed.", ""]
    if rows:
        lines += markdown_table(["agent", "rerun", "recorded", "rerun at", "difference", "largest episode",
                                 "kernels"], rows)
    lines += [f"- {r['agent']}: not rerun, {r['reason']}." for r in latest.values() if r["status"] != "ok"]
    return lines + [""]


def leaderboard_sections(
    records: Sequence[Mapping[str, Any]],
    *,
    plots: Optional[Mapping[str, str]] = None,
    learning_plots: Optional[Mapping[str, str]] = None,
    pending: Sequence[Sequence[Any]] = (),
    heading_level: int = 2,
    extras: Optional[ReportExtras] = None,
) -> List[str]:
    """The leaderboard's tables as Markdown lines (no title); ``plots`` and ``learning_plots``
    map task id -> image path; ``heading_level`` sets the depth of the sections' headings;
    ``extras`` adds a profile's own tables (after the headroom table)."""
    tables = summarise(records)
    if not tables:
        lines = ["No results yet.", ""]
    else:
        lines = summary_tables(tables, extras, (plots or {}).get(PROFILE_PLOT)) + parity_table(tables)
        for task, rows in tables.items():
            lines += task_table(task, rows)
            if plots and task in plots:
                lines += [f"![{task_label(task)} profiles]({plots[task]})", ""]
            lines += learning_episodes_table(task, records, rows)
            if learning_plots and task in learning_plots:
                lines += [f"![{task_label(task)} learning curves]({learning_plots[task]})", ""]
    lines += pending_lines(pending)
    extra = "#" * (heading_level - 2)
    return [extra + line if line.startswith("## ") else line for line in lines]


def summary_tables(tables: Mapping[str, Sequence[AgentSummary]], extras: Optional[ReportExtras] = None,
                   profile_plot: Optional[str] = None) -> List[str]:
    """The tables across tasks: overall, headroom, the aggregate over the tasks with headroom
    (with the performance profiles' image ``profile_plot``), and those ``extras`` add."""
    lines = overall_table(tables) + headroom_table(tables) + aggregate_table(tables, profile_plot)
    for section in extras.sections if extras is not None else ():
        lines += section(tables)
    return lines


def code_line(records: Sequence[Mapping[str, Any]]) -> str:
    """Which code made the entries: their commits (first 10 hex digits; "(modified)" where tracked
    files differed from the commit), each with its number of entries, in record order."""
    counts: Dict[str, int] = {}
    for r in latest_records(records):
        code = r.get("code") or {}
        name = (code.get("commit") or "")[:10] or code.get("version") or "not recorded"
        if code.get("modified"):
            name += " (modified)"
        counts[name] = counts.get(name, 0) + 1
    return "Code: " + ", ".join(f"`{k}` ({n})" for k, n in counts.items()) + "." if counts else ""


def leaderboard_markdown(
    records: Sequence[Mapping[str, Any]],
    *,
    title: str = "vilc-bench leaderboard",
    plots: Optional[Mapping[str, str]] = None,
    source: str = RESULTS_FILE,
    learning_plots: Optional[Mapping[str, str]] = None,
    pending: Sequence[Sequence[Any]] = (),
    extras: Optional[ReportExtras] = None,
) -> str:
    """The Markdown leaderboard; ``plots`` and ``learning_plots`` map task id -> image path
    (stiffness profiles, learning curves) relative to the file; ``pending`` lists the
    (agent, task, seed) entries still to run; ``extras`` adds a profile's own tables."""
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# {title}", "",
        f"From `{source}` ({len(latest_records(records))} entries), {stamp}. {code_line(records)}", "",
        "Return: sum of rewards (= -cost) per evaluation episode, mean over seeds of each seed's mean "
        "[95% Student-t interval over seeds]. Cost / ref: mean episode cost over the task's reference's (1 = as good, "
        f"< 1 better); {COST_RATIO_INTERVAL}. Median cost: the median cost (= -return) of "
        "all evaluation episodes of all seeds; far below the mean, a few failed episodes dominate the mean. "
        "Samples: training env steps per seed. "
        "Wall: train + evaluation time per seed (s).", "",
    ]
    return "\n".join(lines + leaderboard_sections(records, plots=plots, learning_plots=learning_plots,
                                                  pending=pending, extras=extras))
