"""Where DEVILC wins and loses against the tuned constant on its ch. 10 tasks, seed by seed.

Reads the recorded entries of a leaderboard folder (``results.jsonl``; nothing is rerun) and
prints, per task and seed: DEVILC's headroom score (C_tuned - C_devilc) / (C_tuned - C_oracle)
and cost over the tuned constant's on the oracle's episodes, its cost ratio over all evaluation
episodes, its mean stiffness against the tuned constant's (N/m, mean over the adapted axes and the
evaluation episodes), and how far its GP's cost forecast is from what the forecast policy then
cost: the median over the learnt training episodes of predicted / actual episode cost (the
search's ``predicted_costs`` against the episode it ran next). A ratio well above 1 means the
model forecasts costs the arm does not have, e.g. noise it cannot explain from (e, v, f, K).

    python benchmarks/devilc_headroom.py [leaderboard/reference/reference-ch10] [--doc docs/headroom.md]

``--doc`` writes the table into the file's ``<!-- devilc_headroom:start -->`` ... ``end`` block.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Dict, List, Mapping, Tuple

import numpy as np
from ablation_cc import write_block  # the same folder: a script's own folder is on sys.path

from vilc_tasks.bench.records import RESULTS_FILE, latest_records, read_records

FOLDER = Path("leaderboard/reference/reference-ch10")


def _returns(record: Mapping) -> Dict[int, float]:
    return {int(e["reset_seed"]): float(e["return"]) for e in record["episodes"]}


def _mean_stiffness(record: Mapping) -> float:
    return float(np.mean([e["metrics"]["mean_stiffness"] for e in record["episodes"]]))


def forecast_ratio(train_stats: Mapping) -> float:
    """Median predicted / actual cost over the learnt episodes of a DEVILC training run."""
    kinds, costs, predicted = train_stats["episode_kinds"], train_stats["episode_costs"], train_stats["predicted_costs"]
    learnt = [i for i, k in enumerate(kinds) if k == "policy"]
    pairs = [(predicted[j], costs[i]) for j, i in enumerate(learnt) if j < len(predicted) and costs[i] > 0]
    return float(np.median([p / c for p, c in pairs])) if pairs else float("nan")


def rows(folder: Path) -> List[Tuple[str, int, Dict[str, float]]]:
    by: Dict[Tuple[str, str, int], Mapping] = {}
    for r in latest_records(read_records(folder / RESULTS_FILE)):
        if r["status"] == "ok":
            by[(r["agent"], r["task"], int(r["seed"]))] = r
    out = []
    for (agent, task, seed), r in sorted(by.items()):
        tuned, oracle = by.get(("tuned", task, seed)), by.get(("oracle", task, seed))
        if agent != "devilc" or tuned is None or oracle is None:
            continue
        mine, t, o = _returns(r), _returns(tuned), _returns(oracle)
        eps = sorted(o)
        c_d, c_t, c_o = (-np.mean([x[e] for e in eps]) for x in (mine, t, o))
        out.append((task, seed, {
            "score": (c_t - c_d) / (c_t - c_o) if c_t > c_o else float("nan"),
            "ratio": c_d / c_t,
            "ratio_all": np.mean([-v for v in mine.values()]) / np.mean([-v for v in t.values()]),
            "k": _mean_stiffness(r), "k_tuned": _mean_stiffness(tuned),
            "forecast": forecast_ratio(r["train_stats"]),
        }))
    return out


def table(folder: Path) -> List[str]:
    lines = ["| Task | seed | headroom score | cost / tuned (oracle's episodes) | cost / tuned (all) | "
             "K devilc / tuned (N/m) | GP forecast / actual cost |", "|---|---|---|---|---|---|---|"]
    for task, seed, v in rows(folder):
        lines.append(f"| {task.split('/')[1].rsplit('-', 1)[0]} | {seed} | {v['score']:.2f} | {v['ratio']:.2f} | "
                     f"{v['ratio_all']:.2f} | {v['k']:.0f} / {v['k_tuned']:.0f} | {v['forecast']:.2f} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path, default=FOLDER)
    parser.add_argument("--doc", type=Path, help="also write the table into this file's devilc_headroom block")
    args = parser.parse_args()
    lines = table(args.folder)
    print("\n".join(lines))
    if args.doc is not None:
        write_block(args.doc, "devilc_headroom", lines)


if __name__ == "__main__":
    main()
