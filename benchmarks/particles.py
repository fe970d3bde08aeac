"""Speed of the particle-water tasks against the number of particles.

For WaterFilling and WaterPouring at each particle count, one full episode (60 steps at
10 Hz, 6 simulated s) is stepped with a constant mid-range stiffness action; only the
``env.step`` calls are timed (construction and ``reset``, which settles the water, are
reported separately). The reference, measured in the same run, is FallingObject
"single": the same cup end-effector, arm controller and timestep without water. The
best of ``--repeats`` episodes is reported.

Run from the repository root:

    .venv/bin/python benchmarks/particles.py
    .venv/bin/python benchmarks/particles.py --counts 100 --repeats 1
"""
from __future__ import annotations

import argparse
import time
from typing import Any, Tuple

import numpy as np

from vilc_tasks.robosuite.tasks.falling_object import FallingObject
from vilc_tasks.robosuite.tasks.water import WaterFilling, WaterPouring

TASKS = {"WaterFilling": WaterFilling, "WaterPouring": WaterPouring}


def episode(env: Any, seed: int) -> Tuple[float, float, int]:
    """Reset and run one episode; returns (reset wall s, stepping wall s, steps)."""
    env.core.seed(seed)
    t0 = time.perf_counter()
    env.reset()
    t_reset = time.perf_counter() - t0
    action = np.concatenate([np.zeros(env.SPEC.n_adapted), env.gripper_action()])
    busy = 0.0
    for _ in range(env.horizon):
        t0 = time.perf_counter()
        env.step(action)
        busy += time.perf_counter() - t0
    return t_reset, busy, env.horizon


def measure(env: Any, repeats: int) -> Tuple[float, float, float]:
    """Best episode of ``repeats``: (env steps/s, simulated s per wall s, reset wall s)."""
    best = min((episode(env, seed) for seed in range(repeats)), key=lambda r: r[1] / r[2])
    t_reset, busy, steps = best
    return steps / busy, steps * env.control_timestep / busy, t_reset


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--counts", type=int, nargs="+", default=[50, 100, 200], help="particle counts")
    p.add_argument("--repeats", type=int, default=2, help="episodes per setting; the best is reported")
    p.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS))
    args = p.parse_args()

    ref = FallingObject(horizon=60)
    rows = [("FallingObject (no water)", 0, *measure(ref, args.repeats))]
    ref.close()
    for name in args.tasks:
        for n in args.counts:
            env = TASKS[name](n_particles=n)
            rows.append((name, n, *measure(env, args.repeats)))
            env.close()

    ref_speed = rows[0][3]
    print(f"\n60-step episodes at 10 Hz, timestep 0.002 s, best of {args.repeats}")
    print(f"{'task':<26}{'particles':>10}{'env steps/s':>13}{'sim s/wall s':>14}{'vs reference':>14}{'reset s':>9}")
    for name, n, steps, speed, t_reset in rows:
        print(f"{name:<26}{n:>10}{steps:>13.1f}{speed:>14.2f}{speed / ref_speed:>14.2f}{t_reset:>9.2f}")


if __name__ == "__main__":
    main()
