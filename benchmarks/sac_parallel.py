"""SAC's training time with several env processes against one, in one process.

stable-baselines3's SAC trains on ``--task`` for ``--budget`` env steps, once stepping the env
in this process (``n_envs=1``) and once per ``--n-envs`` value with that many env processes
(``SubprocVecEnv``; as many gradient steps per transition in both). Printed: wall seconds of
each run and the ratio one-env / n-env (the speed-up). The gradient steps stay in this
process, so the speed-up is at most (env + gradient time) / gradient time, and it needs free
cores: on a machine whose cores are busy the processes only take turns.

    python benchmarks/sac_parallel.py [--task vilc/CartesianCompliance-v0] [--budget 2000] [--n-envs 2]
"""
from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents.sac import SACAgent


def train_seconds(task: str, budget: int, n_envs: int, seed: int) -> float:
    env = gym.make(task)
    agent = SACAgent(n_envs=n_envs, eval_freq=0, learning_starts=100)
    t0 = time.perf_counter()
    agent.train(env, budget=budget, seed=seed)
    seconds = time.perf_counter() - t0
    env.close()
    return seconds


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="vilc/CartesianCompliance-v0")
    p.add_argument("--budget", type=int, default=2000)
    p.add_argument("--n-envs", type=int, nargs="+", default=[2])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    one = train_seconds(args.task, args.budget, 1, args.seed)
    print(f"{args.task}: {args.budget} env steps, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'n_envs':>7}{'wall s':>10}{'speed-up':>10}")
    print(f"{1:>7}{one:>10.1f}{1.0:>10.2f}")
    for n in args.n_envs:
        seconds = train_seconds(args.task, args.budget, n, args.seed)
        print(f"{n:>7}{seconds:>10.1f}{one / seconds:>10.2f}")


if __name__ == "__main__":
    main()
