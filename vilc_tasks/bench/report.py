"""Turn a results file into a CSV, a Markdown leaderboard and stiffness-profile plots.

- ``results.csv``: one row per evaluation episode (plus one per skipped or
  failed entry), every task metric as a ``metric:<name>`` column.
- ``leaderboard.md``: an overall table of normalised return per task, then per
  task: return (mean +- std over seeds of each seed's mean episode return),
  normalised return (0 = worst agent on that task, 1 = best), the task's
  metrics, samples used and wall-clock time.
- ``plots/<task>.png``: stiffness, f_ext and deviation over the first
  evaluation episode of the lowest seed, one line per agent, one column per
  adapted axis (the layout of the thesis's figs. 10.3 / 11.3).

Plots use matplotlib's object API (``Figure``, Agg canvas), which leaves the
caller's pyplot backend alone.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vilc_tasks.bench.runner import (
    DEFAULT_BACKEND, DONE_STATUSES, RESULTS_FILE, entry_key, read_records, split_entry_task,
)

CSV_FILE = "results.csv"
MARKDOWN_FILE = "leaderboard.md"
PLOT_DIR = "plots"
_AXES = ("x", "y", "z")
# Metrics listed first in the leaderboard when a task reports them.
_PREFERRED_METRICS = ("success", "max_deviation_m", "mean_deviation_m", "final_error_m")


def latest_records(records: Iterable[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """One record per (agent, task, seed): the last done one, else the last failure."""
    chosen: Dict[Tuple[str, str, int], Dict[str, Any]] = {}
    for record in records:
        key = entry_key(record)
        previous = chosen.get(key)
        if previous is None or record["status"] in DONE_STATUSES or previous["status"] not in DONE_STATUSES:
            chosen[key] = dict(record)
    return list(chosen.values())


def task_label(task_id: str) -> str:
    """Short task name: ``"vilc/Push-v0"`` -> ``"Push"``, ``"vilc/Push-v0@maniskill"`` ->
    ``"Push (maniskill)"``."""
    task_id, backend = split_entry_task(task_id)
    name = re.sub(r"-v\d+$", "", task_id.split("/")[-1])
    return name if backend == DEFAULT_BACKEND else f"{name} ({backend})"


def _slug(task_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", task_id)


# -- CSV ----------------------------------------------------------------------------
_CSV_BASE = ["status", "agent", "task", "seed", "episode", "reset_seed", "return", "mean_cost", "length",
             "samples", "budget", "train_time_s", "eval_time_s", "wall_time_s", "note"]


def episode_rows(records: Iterable[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Flat rows: one per evaluation episode of "ok" records, one per other record."""
    rows = []
    for rec in latest_records(records):
        common = {k: rec.get(k, "") for k in ("status", "agent", "task", "seed", "samples", "budget",
                                               "train_time_s", "eval_time_s", "wall_time_s")}
        if rec["status"] != "ok":
            rows.append({**common, "note": rec.get("reason") or rec.get("error", "")})
            continue
        for i, ep in enumerate(rec["episodes"]):
            row = {**common, "episode": i, "reset_seed": ep["reset_seed"], "return": ep["return"],
                   "mean_cost": ep["mean_cost"], "length": ep["length"],
                   "note": "capped at max_episode_steps" if ep.get("capped") else ""}
            row.update({f"metric:{k}": v for k, v in ep["metrics"].items()})
            rows.append(row)
    rows.sort(key=lambda r: (r["task"], r["agent"], r["seed"], r.get("episode", -1)))
    return rows


def write_csv(records: Iterable[Mapping[str, Any]], path: Path) -> Path:
    """Write :func:`episode_rows` to ``path``."""
    rows = episode_rows(records)
    metric_cols = sorted({k for r in rows for k in r if k.startswith("metric:")})
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=_CSV_BASE + metric_cols, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return Path(path)


# -- leaderboard --------------------------------------------------------------------
@dataclass
class AgentSummary:
    """One agent on one task, aggregated over seeds.

    Attributes:
        agent, task: names.
        status: "ok" if any seed ran, else "not_applicable" or "error".
        seeds: seeds that ran.
        return_mean, return_std: over seeds, of each seed's mean episode return.
        mean_cost: mean cost per step, averaged over seeds.
        normalised: (return - worst) / (best - worst) among the task's agents;
            NaN when fewer than two agents differ.
        metrics: task metric -> (mean, std) over seeds.
        samples: mean training samples (env steps) per seed on this task.
        wall_time_s: mean train + evaluation time per seed (s).
        note: reason for a skip, errors of failed seeds.
        trained_on: task id the agent learnt on (the transfer source for a transfer agent).
        transferred: learnt once on the transfer source and reused here with no retraining.
        source_samples: mean samples per seed it used there (transfer agents).
        curves: per seed, the (samples, return) points of its training curve, if it records one
            (SAC's evaluations; PETS's training episodes).
    """

    agent: str
    task: str
    status: str
    seeds: Tuple[int, ...] = ()
    return_mean: float = math.nan
    return_std: float = math.nan
    mean_cost: float = math.nan
    normalised: float = math.nan
    metrics: Dict[str, Tuple[float, float]] = field(default_factory=dict)
    samples: float = math.nan
    wall_time_s: float = math.nan
    note: str = ""
    trained_on: str = ""
    transferred: bool = False
    source_samples: float = 0.0
    curves: Tuple[Tuple[Tuple[float, float], ...], ...] = ()


def _mean_std(values: Sequence[float]) -> Tuple[float, float]:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan, math.nan
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def summarise(records: Iterable[Mapping[str, Any]]) -> Dict[str, List[AgentSummary]]:
    """Task id -> agent summaries, best normalised return first."""
    by_pair: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    for rec in latest_records(records):
        by_pair.setdefault((rec["task"], rec["agent"]), []).append(rec)
    tables: Dict[str, List[AgentSummary]] = {}
    for (task, agent), recs in sorted(by_pair.items()):
        ok = sorted((r for r in recs if r["status"] == "ok"), key=lambda r: r["seed"])
        failed = [r for r in recs if r["status"] == "error"]
        notes = [f"seed {r['seed']} failed: {r.get('error', '?')}" for r in failed]
        if not ok:
            skipped = [r for r in recs if r["status"] == "not_applicable"]
            status = "not_applicable" if skipped else "error"
            note = skipped[0].get("reason", "") if skipped else "; ".join(notes)
            tables.setdefault(task, []).append(AgentSummary(agent, task, status, note=note))
            continue
        ret_mean, ret_std = _mean_std([r["return_mean"] for r in ok])
        names = sorted({m for r in ok for m in r["metrics"]})
        metrics = {m: _mean_std([r["metrics"][m] for r in ok if m in r["metrics"]]) for m in names}
        tables.setdefault(task, []).append(AgentSummary(
            agent, task, "ok", tuple(r["seed"] for r in ok), ret_mean, ret_std,
            mean_cost=float(np.mean([r["mean_cost_mean"] for r in ok])), metrics=metrics,
            samples=float(np.mean([r["samples"] for r in ok])),
            wall_time_s=float(np.mean([r["wall_time_s"] for r in ok])), note="; ".join(notes),
            trained_on=str(ok[0].get("trained_on", task)), transferred=bool(ok[0].get("transferred", False)),
            source_samples=float(np.mean([r.get("source_samples", 0) for r in ok])),
            curves=tuple(c for c in (training_curve(r) for r in ok) if c),
        ))
    for rows in tables.values():
        scored = [r for r in rows if r.status == "ok"]
        returns = [r.return_mean for r in scored]
        if scored and max(returns) > min(returns):
            lo, hi = min(returns), max(returns)
            for r in scored:
                r.normalised = (r.return_mean - lo) / (hi - lo)
        rows.sort(key=lambda r: (r.status != "ok", -r.normalised if not math.isnan(r.normalised) else 0.0,
                                 -r.return_mean if not math.isnan(r.return_mean) else 0.0, r.agent))
    return tables


def _num(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def _score(x: float) -> str:
    """Normalised scores share one format so 0.996 does not print as a bare "1"; "-" when
    there is nothing to normalise against (a single agent on the task)."""
    return f"{x:.2f}" if x is not None and math.isfinite(x) else "-"


def _pm(mean: float, std: float, n: int) -> str:
    return _num(mean) if n < 2 else f"{_num(mean)} ± {_num(std)}"


def _metric_order(names: Iterable[str]) -> List[str]:
    names = set(names)
    return [m for m in _PREFERRED_METRICS if m in names] + sorted(names - set(_PREFERRED_METRICS))


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell.replace("|", "/") for cell in row) + " |" for row in rows]
    return lines


#: columns of the force-tracking table (thesis ch. 9), for tasks reporting ``force_mse``
FORCE_TRACKING_METRICS = ("force_mse", "force_mse_phase1", "force_mse_phase2", "time_to_steady_state_s",
                          "overshoot_n", "steady_state_variance", "motion_rmse_m")


def _force_tracking_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Force MSE (N^2), time to steady state (s) and overshoot (N) of every agent on every
    force-tracking task (one task id per controller), side by side; empty if there is none."""
    body = []
    for task, rows in tables.items():
        for s in rows:
            if s.status == "ok" and "force_mse" in s.metrics:
                n = len(s.seeds)
                body.append([task_label(task), s.agent]
                            + [_pm(*s.metrics[m], n) if m in s.metrics else "" for m in FORCE_TRACKING_METRICS])
    if not body:
        return []
    return (["## Force tracking", "", "Contact force error against f_d (thesis ch. 9): MSE in N^2 over the "
             "episode and per phase, time to steady state (s, within 0.3 N to the end), overshoot (N), "
             "steady-state variance (N^2), motion RMS error (m).", ""]
            + _table(["Task", "Agent", *FORCE_TRACKING_METRICS], body) + [""])


def _parity_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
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
            for m in _metric_order({m for s in per.values() for m in s.metrics}):
                values[m] = {b: s.metrics[m][0] for b, s in per.items() if m in s.metrics}
            for m, vals in values.items():
                if DEFAULT_BACKEND not in vals:
                    continue
                row = [task_label(task_id), agent, m, _num(vals[DEFAULT_BACKEND])]
                for b in others:
                    v = vals.get(b, math.nan)
                    r = vals[DEFAULT_BACKEND]
                    ratio = v / r if math.isfinite(v) and r not in (0.0,) and math.isfinite(r) else math.nan
                    row += [_num(v), _num(ratio)]
                body.append(row)
    if not body:
        return []
    header = ["Task", "Agent", "Metric", DEFAULT_BACKEND] + [c for b in others for c in (b, f"{b} / {DEFAULT_BACKEND}")]
    return (["## Backend parity", "", "The same agents with the same seeds on each simulator: mean over seeds of "
             "the return and of each task metric; the ratio is the other backend's value over robosuite's.", ""]
            + _table(header, body) + [""])


def training_curve(record: Mapping[str, Any]) -> Tuple[Tuple[float, float], ...]:
    """(samples, return) points of an entry's training: SAC's evaluations (``eval``), or the
    returns of PETS-style training episodes (``episode_returns`` at ``episode_end_samples``)."""
    stats = record.get("train_stats") or {}
    if stats.get("eval"):
        return tuple((float(e["samples"]), float(e["mean_return"])) for e in stats["eval"])
    if stats.get("episode_returns") and stats.get("episode_end_samples"):
        return tuple(zip(map(float, stats["episode_end_samples"]), map(float, stats["episode_returns"])))
    return ()


def samples_to_match(curves: Sequence[Sequence[Tuple[float, float]]], reference: float) -> Optional[float]:
    """Mean over seeds of the first sample count at which the training curve reaches
    ``reference`` (a return); None when a seed never does (or there are no curves)."""
    firsts = []
    for curve in curves:
        hit = next((n for n, ret in curve if ret >= reference), None)
        if hit is None:
            return None
        firsts.append(hit)
    return float(np.mean(firsts)) if firsts else None


def _transfer_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Agents learnt on one task and evaluated on others with no retraining, next to the
    agents that trained on each task itself (thesis table 11.2); empty without transfer."""
    transfer = {s.agent for rows in tables.values() for s in rows if s.status == "ok" and s.transferred}
    if not transfer:
        return []
    body = []
    for task, rows in tables.items():
        ok = [s for s in rows if s.status == "ok"]
        reference = max((s.return_mean for s in ok if s.agent in transfer), default=math.nan)
        if math.isnan(reference):
            continue  # no transfer agent ran here (e.g. a force-tracking task)
        for s in ok:
            if s.agent not in transfer and s.samples == 0:
                continue  # baselines learn nothing: the per-task tables list them
            matches, needed = "", ""
            if s.agent not in transfer and not math.isnan(reference):
                matches = "yes" if s.return_mean >= reference else "no"
                if s.curves:
                    n = samples_to_match(s.curves, reference)
                    needed = f"{n:.0f}" if n is not None else f"> {s.samples:.0f}"
            body.append([task_label(task), s.agent, task_label(s.trained_on), f"{s.samples:.0f}",
                         f"{s.source_samples:.0f}", _pm(s.return_mean, s.return_std, len(s.seeds)), matches, needed])
    return (["## Transfer", "", "Transfer agents learnt once per seed on the source task and act on every task "
             "with no retraining; the others trained on the task itself with the samples shown. 'Matches': "
             "whether the retrained agent's final return reaches the transferred agent's; 'samples to match': "
             "the first point of its training curve that does (SAC: evaluations; PETS: training episodes), "
             "mean over seeds (thesis table 11.2).", ""]
            + _table(["Task", "Agent", "Trained on", "Samples on task", "Samples on source", "Return",
                      "Matches transfer", "Samples to match"], body) + [""])


def leaderboard_markdown(
    records: Sequence[Mapping[str, Any]],
    *,
    title: str = "vilc-bench leaderboard",
    plots: Optional[Mapping[str, str]] = None,
    source: str = RESULTS_FILE,
    learning_plots: Optional[Mapping[str, str]] = None,
) -> str:
    """The Markdown leaderboard; ``plots`` and ``learning_plots`` map task id -> image path
    (stiffness profiles, learning curves) relative to the file."""
    tables = summarise(records)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# {title}", "",
        f"From `{source}` ({len(latest_records(records))} entries), {stamp}.", "",
        "Return: sum of rewards (= -cost) per evaluation episode; mean ± std over seeds of each seed's "
        "mean. Normalised: 0 = worst agent on the task, 1 = best. Samples: training env steps per seed. "
        "Wall: train + evaluation time per seed (s).", "",
    ]
    if not tables:
        return "\n".join(lines + ["No results yet.", ""])

    tasks = list(tables)
    agents = sorted({s.agent for rows in tables.values() for s in rows})
    overall = []
    for agent in agents:
        cells, scores = [], []
        for task in tasks:
            s = next((r for r in tables[task] if r.agent == agent), None)
            if s is None:
                cells.append("")
            elif s.status != "ok":
                cells.append("n/a" if s.status == "not_applicable" else "failed")
            else:
                cells.append(_score(s.normalised))
                if math.isfinite(s.normalised):
                    scores.append(s.normalised)
        mean = float(np.mean(scores)) if scores else math.nan
        overall.append((mean, agent, cells))
    overall.sort(key=lambda row: (-row[0] if math.isfinite(row[0]) else math.inf, row[1]))
    lines += ["## Overall: normalised return", ""]
    lines += _table(["Agent"] + [task_label(t) for t in tasks] + ["Mean"],
                    [[agent] + cells + [_score(mean)] for mean, agent, cells in overall])
    lines.append("")
    lines += _force_tracking_table(tables)
    lines += _transfer_table(tables)
    lines += _parity_table(tables)

    for task in tasks:
        rows = tables[task]
        metric_names = _metric_order({m for r in rows for m in r.metrics})
        header = ["Agent", "Return", "Normalised", "Cost/step"] + metric_names + ["Samples", "Wall (s)", "Seeds"]
        body, notes = [], []
        for s in rows:
            if s.status != "ok":
                label = "not applicable" if s.status == "not_applicable" else "failed"
                body.append([s.agent, label] + [""] * (len(header) - 2))
                notes.append(f"- {s.agent}: {label}: {s.note}")
                continue
            n = len(s.seeds)
            body.append(
                [s.agent, _pm(s.return_mean, s.return_std, n), _score(s.normalised), _num(s.mean_cost)]
                + [_pm(*s.metrics[m], n) if m in s.metrics else "" for m in metric_names]
                + [f"{s.samples:.0f}", _num(s.wall_time_s), str(n)]
            )
            if s.note:
                notes.append(f"- {s.agent}: {s.note}")
        lines += [f"## {task}", ""] + _table(header, body) + [""]
        if notes:
            lines += notes + [""]
        if plots and task in plots:
            lines += [f"![{task_label(task)} profiles]({plots[task]})", ""]
        if learning_plots and task in learning_plots:
            lines += [f"![{task_label(task)} learning curves]({learning_plots[task]})", ""]
    return "\n".join(lines)


# -- plots --------------------------------------------------------------------------
def _traces_by_task(records: Iterable[Mapping[str, Any]]) -> Dict[str, Dict[str, Dict[str, Any]]]:
    """Task -> agent -> trace of that agent's lowest seed that recorded one."""
    out: Dict[str, Dict[str, Tuple[int, Dict[str, Any]]]] = {}
    for rec in latest_records(records):
        trace = rec.get("trace") if rec["status"] == "ok" else None
        if not trace or not trace.get("t"):
            continue
        current = out.setdefault(rec["task"], {}).get(rec["agent"])
        if current is None or rec["seed"] < current[0]:
            out[rec["task"]][rec["agent"]] = (rec["seed"], trace)
    return {task: {a: tr for a, (_, tr) in sorted(agents.items())} for task, agents in out.items()}


def plot_task_traces(task: str, traces: Mapping[str, Mapping[str, Any]], path: Path,
                     colours: Optional[Mapping[str, Any]] = None) -> Path:
    """Stiffness (N/m), f_ext (N) and deviation (m) over time, one column per adapted axis."""
    from matplotlib.figure import Figure

    dofs = {d for tr in traces.values() for d in tr.get("adapted_dofs", ()) if d in _AXES}
    # Tasks adapting no translational stiffness (force-tracking gains) are about z.
    axes_names = [a for a in _AXES if a in dofs] or ["z"]
    fig = Figure(figsize=(4.2 * len(axes_names), 7.0), constrained_layout=True)
    grid = fig.subplots(3, len(axes_names), sharex=True, squeeze=False)
    for agent, tr in traces.items():
        t = np.asarray(tr["t"], dtype=float)
        colour = colours.get(agent) if colours else None
        for col, axis in enumerate(axes_names):
            i = _AXES.index(axis)
            rows = [
                np.asarray(tr["stiffness"], dtype=float)[:, i] if len(tr.get("stiffness", ())) == len(t) else None,
                np.asarray(tr["f_ext"], dtype=float)[:, i] if len(tr.get("f_ext", ())) == len(t) else None,
            ]
            if len(tr.get("eef_pos", ())) == len(t) and len(tr.get("goal_pos", ())) == len(t):
                offset = np.asarray(tr["eef_pos"], dtype=float) - np.asarray(tr["goal_pos"], dtype=float)
                rows.append(offset[:, i])
            elif len(tr.get("deviation", ())) == len(t):
                rows.append(np.asarray(tr["deviation"], dtype=float))
            else:
                rows.append(None)
            for row, values in enumerate(rows):
                if values is not None:
                    # Stiffness is held over each control interval ending at t.
                    style = "steps-pre" if row == 0 else "default"
                    grid[row][col].plot(t, values, label=agent, color=colour, linewidth=1.4, drawstyle=style)
    for col, axis in enumerate(axes_names):
        grid[0][col].set_title(f"{axis} axis")
        grid[0][col].set_ylabel(f"$K_{axis}$ (N/m)")
        grid[1][col].set_ylabel(f"$f_{{ext,{axis}}}$ (N)")
        grid[2][col].set_ylabel(f"$\\Delta pos_{axis}$ (m)")
        dt = next(iter(traces.values())).get("dt", 1.0)
        grid[2][col].set_xlabel("time (s)" if dt != 1.0 else "step")
        for row in range(3):
            grid[row][col].grid(True, alpha=0.3)
    fig.suptitle(f"{task}: first evaluation episode")
    fig.legend(*grid[0][0].get_legend_handles_labels(), loc="outside lower center",
               ncols=min(max(len(traces), 1), 2 * len(axes_names)), fontsize="small", frameon=False)
    fig.savefig(path, dpi=110)
    return Path(path)


def plot_traces(records: Iterable[Mapping[str, Any]], plot_dir: Path) -> Dict[str, Path]:
    """One PNG per task with recorded traces; returns task id -> file."""
    records = list(records)
    traces = _traces_by_task(records)
    if not traces:
        return {}
    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    from matplotlib import colormaps

    palette = colormaps["tab10"]
    agents = sorted({a for per_task in traces.values() for a in per_task})
    colours = {a: palette(i % 10) for i, a in enumerate(agents)}
    return {task: plot_task_traces(task, per_task, plot_dir / f"{_slug(task)}.png", colours)
            for task, per_task in traces.items()}


#: per-episode training costs an agent may report in its train stats (DEVILC: summed env
#: cost; PILCO: force MSE); the first one found is the agent's learning curve
LEARNING_CURVE_KEYS = ("episode_costs", "episode_force_mse")


def learning_curves(records: Iterable[Mapping[str, Any]]) -> Dict[str, Dict[str, np.ndarray]]:
    """Task -> agent -> (seeds, episodes) per-episode training cost normalised by each seed's
    largest episode cost (thesis fig. 10.7); seeds with fewer episodes are cut to the shortest."""
    raw: Dict[str, Dict[str, List[List[float]]]] = {}
    for rec in latest_records(records):
        stats = rec.get("train_stats") or {} if rec["status"] == "ok" else {}
        key = next((k for k in LEARNING_CURVE_KEYS if stats.get(k)), None)
        if key is None:
            continue
        costs = np.abs(np.asarray(stats[key], dtype=float))
        if costs.size and np.nanmax(costs) > 0:
            raw.setdefault(rec["task"], {}).setdefault(rec["agent"], []).append(list(costs / np.nanmax(costs)))
    out: Dict[str, Dict[str, np.ndarray]] = {}
    for task, agents in raw.items():
        for agent, runs in agents.items():
            n = min(len(r) for r in runs)
            out.setdefault(task, {})[agent] = np.array([r[:n] for r in runs])
    return out


def plot_learning_curves(records: Iterable[Mapping[str, Any]], plot_dir: Path) -> Dict[str, Path]:
    """One PNG per task with learning curves (mean and range over seeds); task id -> file."""
    curves = learning_curves(records)
    if not curves:
        return {}
    from matplotlib.figure import Figure

    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for task, agents in curves.items():
        fig = Figure(figsize=(5.0, 3.4), constrained_layout=True)
        ax = fig.subplots()
        for agent, runs in sorted(agents.items()):
            episodes = np.arange(1, runs.shape[1] + 1)
            line, = ax.plot(episodes, runs.mean(0), marker="o", label=f"{agent} ({runs.shape[0]} seeds)")
            ax.fill_between(episodes, runs.min(0), runs.max(0), color=line.get_color(), alpha=0.2)
        ax.set_xlabel("training episode")
        ax.set_ylabel("normalised episode cost")
        ax.set_title(f"{task_label(task)}: learning curves")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        paths[task] = plot_dir / f"learning_{_slug(task)}.png"
        fig.savefig(paths[task], dpi=110)
    return paths


# -- everything ---------------------------------------------------------------------
@dataclass
class Report:
    """Files written by :func:`write_report` and the Markdown text."""

    csv_path: Path
    markdown_path: Path
    plot_paths: Dict[str, Path]
    markdown: str


def write_report(out_dir: Path, *, title: Optional[str] = None, plots: bool = True) -> Report:
    """Write CSV, Markdown leaderboard and plots for ``out_dir/results.jsonl``.

    Raises:
        FileNotFoundError: if the results file does not exist.
    """
    out_dir = Path(out_dir)
    results = out_dir / RESULTS_FILE
    if not results.exists():
        raise FileNotFoundError(f"no results at {results}: run the benchmark first")
    records = read_records(results)
    plot_paths = plot_traces(records, out_dir / PLOT_DIR) if plots else {}
    curve_paths = plot_learning_curves(records, out_dir / PLOT_DIR) if plots else {}
    markdown = leaderboard_markdown(
        records,
        title=title or f"vilc-bench leaderboard: {out_dir.name}",
        plots={task: p.relative_to(out_dir).as_posix() for task, p in plot_paths.items()},
        learning_plots={task: p.relative_to(out_dir).as_posix() for task, p in curve_paths.items()},
    )
    plot_paths.update({f"learning:{task}": p for task, p in curve_paths.items()})
    md_path = out_dir / MARKDOWN_FILE
    md_path.write_text(markdown, encoding="utf-8")
    return Report(write_csv(records, out_dir / CSV_FILE), md_path, plot_paths, markdown)
