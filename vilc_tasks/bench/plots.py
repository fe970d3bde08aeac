"""Plots of a results file (matplotlib's object API: ``Figure`` on the Agg canvas, which leaves
the caller's pyplot backend alone).

- ``plots/<task>.png`` (:func:`plot_traces`): stiffness (N/m), f_ext (N) and deviation (m)
  over the first evaluation episode of the lowest seed, one line per agent, one column per
  adapted axis (stiffness, force and deviation rows over time).
- ``plots/learning_<task>.png`` (:func:`plot_learning_curves`): per agent, the mean over
  seeds of its training curve with a band: the 95% bootstrap interval of the mean with three
  seeds or more, the range over seeds with fewer. Return against samples (fine-tuning
  evaluations, an agent's evaluations during training, its training episodes), with dashed
  reference returns where the report gives them (the return a fine-tuning is read against),
  and, beside it, episode cost normalised by each seed's largest against the training episode
  (the agents that learn in whole episodes).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple

import numpy as np

from vilc_tasks.bench.records import latest_records
from vilc_tasks.bench.statistics import pointwise_ci
from vilc_tasks.bench.summary import episode_costs, slug, task_label, training_curve

_AXES = ("x", "y", "z")
#: fewest seeds for a bootstrap band; with fewer the band is the range over seeds
MIN_SEEDS_FOR_CI = 3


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
    return {task: plot_task_traces(task, per_task, plot_dir / f"{slug(task)}.png", colours)
            for task, per_task in traces.items()}


def learning_curves(records: Iterable[Mapping[str, Any]]) -> Dict[str, Dict[str, np.ndarray]]:
    """Task -> agent -> (seeds, episodes) per-episode training cost normalised by each seed's
    largest episode cost; seeds with fewer episodes are cut to the shortest."""
    out: Dict[str, Dict[str, np.ndarray]] = {}
    for task, agents in episode_costs(records).items():
        for agent, (_, runs) in agents.items():
            runs = [r / np.nanmax(r) for r in runs if r.size and np.nanmax(r) > 0]
            if runs:
                n = min(len(r) for r in runs)
                out.setdefault(task, {})[agent] = np.array([r[:n] for r in runs])
    return out


def sample_curves(records: Iterable[Mapping[str, Any]]) -> Dict[str, Dict[str, Tuple[np.ndarray, np.ndarray]]]:
    """Task -> agent -> (samples, returns of shape (seeds, points)) of the training curves
    recorded against samples (:func:`~vilc_tasks.bench.summary.training_curve`). Seeds are
    put on the sample points of the seed whose curve ends first (linear interpolation)."""
    raw: Dict[str, Dict[str, List[Tuple[np.ndarray, np.ndarray]]]] = {}
    for rec in latest_records(records):
        curve = training_curve(rec) if rec["status"] == "ok" else ()
        if len(curve) >= 2:
            x, y = np.asarray(curve, dtype=float).T
            raw.setdefault(rec["task"], {}).setdefault(rec["agent"], []).append((x, y))
    out: Dict[str, Dict[str, Tuple[np.ndarray, np.ndarray]]] = {}
    for task, agents in raw.items():
        for agent, runs in agents.items():
            grid = min((x for x, _ in runs), key=lambda x: x[-1])
            out.setdefault(task, {})[agent] = (grid, np.array([np.interp(grid, x, y) for x, y in runs]))
    return out


def band(runs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Band around the mean over seeds (rows): the 95% bootstrap interval with at least
    :data:`MIN_SEEDS_FOR_CI` seeds, the range over seeds with fewer."""
    runs = np.asarray(runs, dtype=float)
    if runs.shape[0] >= MIN_SEEDS_FOR_CI:
        return pointwise_ci(runs)
    return runs.min(0), runs.max(0)


def _draw(ax: Any, x: np.ndarray, runs: np.ndarray, label: str, colour: Any, marker: Optional[str]) -> None:
    n = runs.shape[0]
    kind = "95% CI" if n >= MIN_SEEDS_FOR_CI else "range"
    line, = ax.plot(x, runs.mean(0), marker=marker, color=colour,
                    label=f"{label} ({n} seed{'s' if n > 1 else ''}{', ' + kind if n > 1 else ''})")
    if n > 1:
        lo, hi = band(runs)
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)


def plot_learning_curves(records: Iterable[Mapping[str, Any]], plot_dir: Path,
                         references: Optional[Mapping[str, Mapping[str, float]]] = None) -> Dict[str, Path]:
    """One PNG per task with training curves (mean over seeds and a :func:`band`); task id -> file.

    ``references``: task -> {label: return}, drawn as dashed horizontal lines beside the
    return-against-samples curves (for example the return a fine-tuning is read against)."""
    records = list(records)
    by_samples, by_episode = sample_curves(records), learning_curves(records)
    tasks = sorted(set(by_samples) | set(by_episode))
    if not tasks:
        return {}
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    palette = colormaps["tab10"]
    agents = sorted({a for per in (by_samples, by_episode) for t in per.values() for a in t})
    colours = {a: palette(i % 10) for i, a in enumerate(agents)}
    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for task in tasks:
        panels = [p for p in (by_samples.get(task), by_episode.get(task)) if p]
        fig = Figure(figsize=(5.0 * len(panels), 3.6), constrained_layout=True)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        col = 0
        if task in by_samples:
            ax = axes[col]
            for agent, (x, runs) in sorted(by_samples[task].items()):
                _draw(ax, x, runs, agent, colours[agent], "o" if x.size <= 30 else None)
            for i, (label, value) in enumerate(sorted((references or {}).get(task, {}).items())):
                ax.axhline(value, color="0.3", linestyle=("--", ":", "-.")[i % 3], linewidth=1.2, label=label)
            ax.set_xlabel("training samples (env steps)")
            ax.set_ylabel("return")
            col += 1
        if task in by_episode:
            ax = axes[col]
            for agent, runs in sorted(by_episode[task].items()):
                _draw(ax, np.arange(1, runs.shape[1] + 1), runs, agent, colours[agent], "o")
            ax.set_xlabel("training episode")
            ax.set_ylabel("normalised episode cost")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize="small")
        fig.suptitle(f"{task_label(task)}: learning curves")
        paths[task] = plot_dir / f"learning_{slug(task)}.png"
        fig.savefig(paths[task], dpi=110)
    return paths
