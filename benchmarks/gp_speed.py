"""Speed of the GP-based agents against data size.

DEVILC section: for each data size (k recorded episodes of the impedance toy, every
step used by the GP) one DEVILC training run with k random-stiffness episodes and
one policy search on all of them (``n_random_episodes=k``, ``final_search=True``),
with the agent's default search settings. Printed per size: GP points, GP fit
time, time per CMA-ES generation (one batched objective call = popsize x
mc_samples GP rollouts over the episode horizon, plus the UH re-evaluations),
time of the whole policy-search phase, and the search's share of the machine's
float64 matmul throughput measured right after it (the reference: the GP
variance k^T K^-1 k is the dominant cost, 2 E n^2 FLOP per query; measuring it
per row keeps the ratio meaningful on a machine whose load changes). The target
is one policy-search phase under 60 s at 10 episodes of data.

PILCO section: wall time of one moment-matched rollout plus its policy gradient
(``vilc_tasks.agents.pilco.rollout_cost_and_grad_time``) against the number of GP
points, at the sweep task's horizon (50 steps), best of 3.

numpy's OpenBLAS (used by cma for its eigendecompositions, 290 x 290 for the
2-D policy) runs single-threaded unless OPENBLAS_NUM_THREADS says otherwise: with
two threads on a busy 2-core machine one such eigh took 12x longer (170 ms vs 14 ms).
``--threads`` sets torch's threads.

Run from the repository root:

    .venv/bin/python benchmarks/gp_speed.py
    .venv/bin/python benchmarks/gp_speed.py --episodes 2 5 10 --dofs z --horizon 30 --threads 1
"""
from __future__ import annotations

import argparse
import os
import time
from typing import Callable, Dict

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported; see the module doc

import torch  # noqa: E402

from vilc_tasks.agents.devilc import DevilcAgent, DevilcConfig  # noqa: E402
from vilc_tasks.agents.pilco import rollout_cost_and_grad_time  # noqa: E402
from vilc_tasks.toys.impedance import ImpedanceToy  # noqa: E402

TARGET_SECONDS = 60.0
TARGET_EPISODES = 10


def matmul_gflops(n: int = 400, batch: int = 4, repeats: int = 20) -> float:
    """Float64 batched matmul throughput (GFLOP/s) at the current thread count."""
    a = torch.randn(batch, n, n, dtype=torch.float64)
    torch.bmm(a, a)
    t0 = time.perf_counter()
    for _ in range(repeats):
        torch.bmm(a, a)
    return 2.0 * batch * n**3 * repeats / (time.perf_counter() - t0) / 1e9


def devilc_section(args: argparse.Namespace) -> None:
    dofs = tuple(args.dofs)
    n = len(dofs)
    config = DevilcConfig()
    print(f"DEVILC on the impedance toy: adapted {dofs}, horizon {args.horizon} steps, torch threads "
          f"{torch.get_num_threads()}, OpenBLAS threads {os.environ['OPENBLAS_NUM_THREADS']}, "
          f"mc_samples {config.mc_samples}, search_evals {config.search_evals}")
    print(f"{'episodes':>8} {'points':>6} {'fit s':>7} {'gens':>5} {'s/gen':>7} {'search s':>9} "
          f"{'bmm GFLOP/s':>11} {'% of bmm':>8}")
    at_target = None
    for k in args.episodes:
        env = ImpedanceToy(dofs=dofs, force_profile="step", force=(8.0, -6.0, 10.0), t_on=1.0, t_off=2.0,
                           horizon=args.horizon)
        agent = DevilcAgent(n_random_episodes=k)
        stats = agent.train(env, budget=k * args.horizon, seed=args.seed)
        points, fit_s = stats["gp_points"][-1], stats["fit_seconds"][-1]
        search_s, gens = stats["search_seconds"][-1], stats["search_generations"][-1]
        # Every evaluated candidate runs mc_samples rollouts of `horizon` GP queries.
        flop = stats["search_evaluations"][-1] * config.mc_samples * args.horizon * 2 * (2 * n) * points**2
        peak = matmul_gflops()
        share = 100.0 * flop / search_s / 1e9 / peak
        print(f"{k:>8} {points:>6} {fit_s:>7.2f} {gens:>5} {search_s / gens:>7.3f} {search_s:>9.1f} "
              f"{peak:>11.1f} {share:>7.0f}%")
        if k == TARGET_EPISODES:
            at_target = search_s
    if at_target is not None:
        verdict = "meets" if at_target < TARGET_SECONDS else "misses"
        print(f"policy search at {TARGET_EPISODES} episodes: {at_target:.1f} s, {verdict} the "
              f"{TARGET_SECONDS:.0f} s target")


def pilco_section(args: argparse.Namespace) -> None:
    print(f"PILCO rollout + gradient (RBF policy, 20 basis functions, 2 actions), horizon 50, torch threads "
          f"{torch.get_num_threads()}")
    print(f"{'points':>6} {'s':>8}")
    for points in (50, 100, 150, 300):
        best = min(rollout_cost_and_grad_time(points, 50, seed=args.seed) for _ in range(3))
        print(f"{points:>6} {best:>8.3f}")


SECTIONS: Dict[str, Callable[[argparse.Namespace], None]] = {"devilc": devilc_section, "pilco": pilco_section}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, nargs="+", default=[2, 5, 10, 20])
    parser.add_argument("--horizon", type=int, default=40, help="steps per episode")
    parser.add_argument("--dofs", nargs="+", default=["x", "y"], help="adapted axes of the toy")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=list(SECTIONS))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for name in args.sections:
        SECTIONS[name](args)


if __name__ == "__main__":
    main()
