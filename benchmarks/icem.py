"""iCEM against CEM at equal plan quality: episode cost and model evaluations per MPC step.

MPC with a perfect model (MPVIC's analytic impedance model, so the comparison is the
planner's alone) on two tasks: the impedance toy (three axes, a push drawn anew every 1 s,
``ImpedanceToy(dofs="xyz", force_profile="train")``, 30 steps) and robosuite's
CartesianCompliance (its evaluation episodes). Each planner runs with planner seeds
``--seeds`` on the evaluation episodes of the same reset seeds (reset seed = planner seed
x 1000 + episode). Printed per task and planner: the mean episode return over the seeds with
the seeds' spread (min, max of the per-seed means), the action sequences the objective
evaluated per MPC step (each costs one model rollout per particle, the same for all
planners), and the ratio of the reference planner's evaluations to the planner's (``--reference``,
default cem-fast, the reference profile's planner). A planner is as good as the reference when
its mean return is at least the reference's worst seed's.

    python benchmarks/icem.py [--tasks toy cc] [--seeds 0 1 2] [--episodes 2] [--planners cem-thesis icem]
"""
from __future__ import annotations

import argparse
import time
from typing import Any, Dict, List

import gymnasium as gym
import numpy as np
import torch

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents.mpvic import PRESETS, MPVICAgent
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.toys.impedance import ImpedanceToy

PLANNERS: Dict[str, Dict[str, Any]] = {
    "cem-thesis": dict(PRESETS["thesis"], planner="cem"),
    "cem-fast": dict(PRESETS["fast"], planner="cem"),
    # population shrinking 100 -> 80 -> 64 -> 51, 3 elites kept, the mean added last
    "icem": dict(PRESETS["thesis"], planner="icem", population=100, elites=10, iterations=4),
    # 60 -> 48 -> 38: about a third of cem-fast's evaluations
    "icem-small": dict(PRESETS["thesis"], planner="icem", population=60, elites=6, iterations=3),
}


def make_env(task: str) -> gym.Env:
    if task == "toy":
        return ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", horizon=30)
    return gym.make("vilc/CartesianCompliance-v0")


def run(task: str, planner: str, seeds: List[int], episodes: int) -> Dict[str, Any]:
    env = make_env(task)
    per_seed, evals, steps, started = [], 0, 0, time.perf_counter()
    for seed in seeds:
        agent = MPVICAgent(sample_noise=False, **PLANNERS[planner])
        agent.use_analytic_model(env, mass=1.0, seed=seed)
        returns = []
        for e in range(episodes):
            before = agent._cem.evaluations
            episode, _ = run_episode(agent, env, 1000 * seed + e, max_steps=1000)
            returns.append(episode["return"])
            evals += agent._cem.evaluations - before
            steps += episode["length"]
        per_seed.append(float(np.mean(returns)))
    env.close()
    return {"mean": float(np.mean(per_seed)), "low": min(per_seed), "high": max(per_seed),
            "evals_per_step": evals / max(steps, 1), "seconds": time.perf_counter() - started}


def spread(row: Dict[str, Any]) -> str:
    return f"[{row['low']:.2f}, {row['high']:.2f}]"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", choices=("toy", "cc"), default=["toy", "cc"])
    p.add_argument("--planners", nargs="+", choices=sorted(PLANNERS), default=list(PLANNERS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--reference", choices=sorted(PLANNERS), default="cem-fast")
    args = p.parse_args()
    torch.set_num_threads(1)
    for task in args.tasks:
        rows = {name: run(task, name, args.seeds, args.episodes) for name in args.planners}
        ref = rows.get(args.reference)
        print(f"\n{task}: {len(args.seeds)} seeds x {args.episodes} episodes, analytic model")
        print(f"{'planner':<12}{'return':>10}{'seed spread':>22}{'evals/step':>12}{'vs ' + args.reference:>15}"
              f"{'as good':>9}{'wall s':>8}")
        for name, r in rows.items():
            ratio = f"{ref['evals_per_step'] / r['evals_per_step']:.2f}x fewer" if ref else "-"
            inside = ("yes" if r["mean"] >= ref["low"] else "no") if ref else "-"
            print(f"{name:<12}{r['mean']:>10.2f}{spread(r):>22}"
                  f"{r['evals_per_step']:>12.0f}{ratio:>15}{inside:>9}{r['seconds']:>8.0f}")


if __name__ == "__main__":
    main()
