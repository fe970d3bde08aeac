"""How much each task lets a variable stiffness win, and how much of it each agent gets.

Reads the results files of leaderboard folders (``results.jsonl``, as ``vilc-bench`` writes
them) and prints per task: the tuned constant (N/m) and its mean episode cost, the
privileged oracle's cost on the same episodes, the headroom 1 - C_oracle / C_tuned, and each
agent's cost ratio (over the tuned constant) and headroom score
(C_tuned - C_agent) / (C_tuned - C_oracle), paired by seed on the oracle's episodes. The
figures are those of the leaderboards (:mod:`vilc_tasks.bench.summary`); nothing is rerun.

    python benchmarks/headroom.py                               # leaderboard/reference/*
    python benchmarks/headroom.py results/quick leaderboard/reference/reference-ch11
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import List, Sequence

from vilc_tasks.bench.records import RESULTS_FILE, read_records
from vilc_tasks.bench.summary import MIN_HEADROOM, ORACLE, TUNED_REFERENCE, summarise, task_headroom, task_label

DEFAULT_FOLDERS = sorted(p.parent for p in Path("leaderboard/reference").glob(f"*/{RESULTS_FILE}"))


def _fmt(x: float, digits: int = 2) -> str:
    return "" if not math.isfinite(x) else f"{x:.{digits}f}"


def report(folder: Path) -> List[str]:
    """The lines printed for one results folder."""
    records = read_records(folder / RESULTS_FILE)
    lines = [f"== {folder} ({len(records)} records)"]
    for task, rows in summarise(records).items():
        room = task_headroom(rows)
        by = {s.agent: s for s in rows if s.status == "ok"}
        tuned = by.get(TUNED_REFERENCE)
        if tuned is None:
            lines.append(f"{task_label(task)}: no tuned constant recorded (reference: "
                         f"{next((s.reference for s in rows if s.reference), 'none')})")
            continue
        k = ", ".join(f"{v:.0f}" for v in tuned.stiffness)
        head = f"{task_label(task)}: tuned K = [{k}] N/m, cost {-tuned.return_mean:.3g} (all episodes)"
        if room is None:
            lines.append(head + "; no oracle recorded")
        else:
            flag = f"  (under {MIN_HEADROOM:.0%}: cannot tell learners apart)" if room.flat else ""
            lines.append(head + f"; on the oracle's {sum(map(len, room.episodes.values()))} episodes: tuned "
                                f"{room.tuned_cost:.3g}, oracle {room.oracle_cost:.3g}, headroom "
                                f"{room.headroom.mean:.1%}{flag}")
        lines.append(f"  {'agent':18s} {'cost / tuned':>13s} {'headroom score':>15s} {'[95% CI]':>18s} "
                     f"seeds (scored)")
        for s in sorted(by.values(), key=lambda s: s.cost_ratio.mean if math.isfinite(s.cost_ratio.mean) else math.inf):
            label = f"{s.agent} (privileged)" if s.agent == ORACLE else s.agent
            ci = (f"[{_fmt(s.headroom_score.lo)}, {_fmt(s.headroom_score.hi)}]"
                  if s.headroom_scores and s.headroom_score.has_interval else "")
            score = _fmt(s.headroom_score.mean) if s.headroom_scores else ""
            lines.append(f"  {label:18s} {_fmt(s.cost_ratio.mean):>13s} {score:>15s} {ci:>18s} "
                         f"{len(s.seeds)} ({len(s.headroom_scores)})")
    return lines


def main(argv: Sequence[str] = ()) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="*", type=Path, help="leaderboard folders (default: leaderboard/reference/*)")
    args = parser.parse_args(list(argv) or None)
    folders = args.folders or DEFAULT_FOLDERS
    for folder in folders:
        print("\n".join(report(folder)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
