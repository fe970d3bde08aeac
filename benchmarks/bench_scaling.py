"""Leaderboard scaling: one CPU-bound profile at --jobs 1, --jobs 2 and on Ray with 2 CPUs.

The profile (no I/O waits): PETS (small ensemble and planner, 800 training steps) and the stiff
baseline on FallingObject and Push, 4 seeds, one 20-step evaluation episode each: 16 entries
of simulation and torch work. Each run starts from an empty output folder; its wall time
includes starting the workers (and the local Ray cluster), as a user sees it. The records of
the three runs are compared too (they must agree apart from timings and hosts).

    MUJOCO_GL=egl NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_scaling.py

Target on 2 cores: 2 workers <= 0.6 x the wall time of 1; Ray within 10 % of --jobs 2.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

from vilc_tasks.bench.driver import run_benchmark  # noqa: E402
from vilc_tasks.bench.profiles import Profile  # noqa: E402
from vilc_tasks.bench.records import RESULTS_FILE, read_records  # noqa: E402

TASKS = ("vilc/FallingObject-v0", "vilc/Push-v0")
VOLATILE = {"train_time_s", "eval_time_s", "wall_time_s", "finished_at", "host", "executor", "attempts"}


def scaling_profile(seeds: int, budget: int) -> Profile:
    return Profile(
        name="scaling", description="CPU-bound scaling profile", tasks=TASKS, agents=("stiff", "pets"),
        seeds=tuple(range(seeds)), eval_episodes=1, train_budget=0, agent_budgets={"pets": budget},
        env_kwargs={t: {"horizon": 20, "hard_reset": False} for t in TASKS},
        agent_kwargs={"pets": {"hidden": (32, 32), "population": 50, "elites": 10, "iterations": 3,
                               "particles": 5, "max_epochs": 5}},
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--budget", type=int, default=800,
                        help="PETS training steps per entry (800: about 9 s per entry on 2 cores; at 100 the "
                             "1.4 s entries mostly time the workers' start-up)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray run")
    args = parser.parse_args()
    profile = scaling_profile(args.seeds, args.budget)
    runs = [("--jobs 1", dict(jobs=1)), ("--jobs 2", dict(jobs=2))]
    if not args.no_ray:
        runs.append(("ray, 2 CPUs", dict(executor="ray", jobs=2)))
    print(f"{os.cpu_count()} CPUs; {len(profile.agents) * len(TASKS) * len(profile.seeds)} entries per run")
    wall, records = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, kwargs in runs:
            out = Path(tmp) / label.replace(" ", "_").replace(",", "")
            started = time.perf_counter()
            summary = run_benchmark(profile, out, progress=False, log=lambda m: None, **kwargs)
            wall[label] = time.perf_counter() - started
            assert not summary.failed, summary.failed
            records[label] = {(r["agent"], r["task"], r["seed"]): {k: v for k, v in r.items() if k not in VOLATILE}
                              for r in read_records(out / RESULTS_FILE)}
            cpu = sum(r["wall_time_s"] for r in read_records(out / RESULTS_FILE))
            print(f"{label:12s} wall {wall[label]:6.1f} s   (entries' own time {cpu:6.1f} s)", flush=True)
    first = records["--jobs 1"]
    differ = sorted({(label, key, field) for label, recs in records.items() for key, rec in recs.items()
                     for field in set(rec) | set(first.get(key, {}))
                     if rec.get(field) != first.get(key, {}).get(field)})
    print(f"records identical across runs: {not differ}" + "".join(f"\n  differs: {d}" for d in differ[:10]))
    ratio = wall["--jobs 2"] / wall["--jobs 1"]
    print(f"--jobs 2 / --jobs 1 = {ratio:.2f}  (target <= 0.60)")
    if "ray, 2 CPUs" in wall:
        print(f"ray / --jobs 2      = {wall['ray, 2 CPUs'] / wall['--jobs 2']:.2f}  (target <= 1.10)")


if __name__ == "__main__":
    main()
