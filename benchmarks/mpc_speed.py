"""Time of one MPVIC CEM-MPC step against the matmul FLOP bound measured in the same run.

Thesis settings: 5-member ensemble of 3 x 256 MLPs (12 -> 6 outputs, Gaussian
head), population 200, 10 CEM iterations, horizon 5, 20 TS-inf particles.
The bound is the step's multiply-add count over the fp32 matmul rate of a
large square matmul on the same threads. Three planners are timed:

- "thesis, sampled": aleatoric noise sampled, all 20 particles run (the
  PETS-style rollout);
- "thesis": MPVIC's default rollout of member means, one particle per member
  (the other 15 would repeat trajectories): ratio against its own FLOPs;
- "fast": the fast preset (the reference profile's), also at least 10 Hz.

The target of each is 1.15x its bound. Each row also splits the ratio: the layers' matmuls
alone at the rollout's shapes (the GEMM floor: small-K input and small-N output layers run
below the 2048^2 rate), the model's forward passes (activations and variance bounds added),
and the rest of the step. The matmul rate is measured again before each row, so that a load
that changes during the run moves the bound with the step. A row's "per member" time is the
same step with every member's forward pass run on its own (``PENN.BATCHED_ROWS = 0``, the
implementation before the planner batched up to 400 rows per member): the ratio of the two is
the batching's gain, and both plan the same actions bit for bit.

Each is timed at every thread count given: on a machine whose cores are shared
with other processes, one thread can beat two (the threads wait for each other).

    python benchmarks/mpc_speed.py [--threads 1 2] [--steps 3] [--activation silu relu]

``--activation`` times the planners once per hidden activation of the model (the default,
SiLU, is the thesis's).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F

from vilc_tasks.agents.mpvic import PRESETS, MPVICAgent
from vilc_tasks.agents.penn import PENN
from vilc_tasks.toys.impedance import ImpedanceToy

#: each preset's step time over its matmul FLOP bound, at most
TARGET_RATIO = 1.15


def matmul_rate(n: int = 2048, repeats: int = 10) -> float:
    """fp32 FLOP/s of an n x n matmul (best of ``repeats``)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2.0 * n**3 / best


def step_flops(agent: MPVICAgent) -> float:
    """Multiply-add FLOPs of the ensemble forward passes in one MPC step, as the rollout runs them."""
    cfg, model = agent.config, agent.model.config
    sampled = agent.dynamics.stochastic
    head = 2 * model.out_dim if sampled else model.out_dim  # the variance head runs only when sampling
    sizes = (model.in_dim, *model.hidden, head)
    per_row = sum(2 * a * b for a, b in zip(sizes[:-1], sizes[1:]))  # one member, one row
    particles = cfg.particles if sampled else model.ensemble_size  # each particle runs one member
    return float(per_row * cfg.population * particles * cfg.horizon * cfg.iterations)


def time_forward(agent: MPVICAgent, repeats: int = 3, matmul_only: bool = False) -> float:
    """Wall time (s) of the ensemble forward passes of one MPC step alone, at the rollout's shapes
    (E members x pop * particles / E rows, ``horizon * iterations`` calls; best of ``repeats``).
    With ``matmul_only`` just the layers' matmul chain (batched over the members, or one
    ``F.linear`` per member, as the model runs these shapes), no activation or variance bounds:
    the GEMM floor at these shapes."""
    cfg, model = agent.config, agent.model
    sampled = agent.dynamics.stochastic
    E = model.ensemble_size
    rows = cfg.population * (cfg.particles // E if sampled else 1)
    x = torch.randn(E, rows, model.config.in_dim)
    out = model.config.out_dim
    weights = [(W, b) for W, b in zip(model.weights, model.biases)]
    if not sampled:  # the mean rows of the head only, as the rollout runs it
        weights[-1] = (weights[-1][0][:, :out], weights[-1][1][:, :out])

    def chain() -> None:
        if rows <= PENN.BATCHED_ROWS:  # as the model runs these shapes: all members in one call
            h = x
            for W, b in weights:
                h = torch.baddbmm(b.unsqueeze(1), h, W.transpose(1, 2))
            return
        for e in range(E):
            h = x[e]
            for W, b in weights:
                h = F.linear(h, W[e], b[e])

    def forward() -> None:
        model._forward_normalised(x, with_logvar=sampled)

    run = chain if matmul_only else forward
    best = np.inf
    with torch.no_grad():
        run()
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(cfg.horizon * cfg.iterations):
                run()
            best = min(best, time.perf_counter() - t)
    return float(best)


def time_steps(agent: MPVICAgent, env: ImpedanceToy, steps: int) -> float:
    """Wall time of one ``act`` (s), best of ``steps`` (as the forward passes: machine noise only adds)."""
    obs, _ = env.reset(seed=0)
    agent.reset()
    agent.act(obs)  # warm-up
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        action = agent.act(obs)
        times.append(time.perf_counter() - t)
        obs, *_ = env.step(action)
    return float(np.min(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--activation", nargs="+", default=["silu"], help="hidden activations to time")
    args = parser.parse_args()
    env = ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", horizon=50)
    rows = []
    agents = {}
    for act in args.activation:
        for label, preset, sampled in (("thesis, sampled", "thesis", True), ("thesis", "thesis", False),
                                       ("fast", "fast", False)):
            label = label if act == "silu" else f"{label}, {act}"
            rows.append((label, preset, sampled))
            agents[label] = MPVICAgent(preset=preset, sample_noise=sampled, activation=act)
            agents[label].train(env, budget=30, seed=0)  # one random episode: a fitted model of the preset's size
    for threads in args.threads:
        torch.set_num_threads(threads)
        print(f"torch threads {threads}")
        for label, preset, sampled in rows:
            report(label, preset, sampled, agents[label], env, matmul_rate(), args.steps)


def report(label: str, preset: str, sampled: bool, agent: MPVICAgent, env: ImpedanceToy, rate: float,
           steps: int) -> None:
    """Print one planner's step time, rate and ratio to the FLOP bound (``rate`` in FLOP/s)."""
    flops = step_flops(agent)
    batched_rows, per_member, seconds = PENN.BATCHED_ROWS, np.inf, np.inf
    for _ in range(2):  # the two layouts in turn, best of each: a load that comes and goes hits both
        try:
            PENN.BATCHED_ROWS = 0
            per_member = min(per_member, time_steps(agent, env, steps))
        finally:
            PENN.BATCHED_ROWS = batched_rows
        seconds = min(seconds, time_steps(agent, env, steps))
    bound = flops / rate
    gemm, forward = time_forward(agent, matmul_only=True), time_forward(agent)
    ratio = seconds / bound
    verdict = "meets" if ratio <= TARGET_RATIO else "misses"
    print(
        f"{label:27s} {PRESETS[preset]}, hidden {agent.config.hidden}: {flops / 1e9:5.1f} GFLOP/step, "
        f"matmul ceiling {rate / 1e9:5.1f} GFLOP/s (fp32, 2048^2), bound {bound * 1e3:5.0f} ms\n"
        f"{'':27s} {seconds * 1e3:6.0f} ms/step ({1.0 / seconds:5.1f} Hz), ratio {ratio:5.2f}x: {verdict} the "
        f"{TARGET_RATIO}x target; per member {per_member * 1e3:6.0f} ms/step ({per_member / seconds:4.2f}x)\n"
        f"{'':27s} of the bound: the layers' matmuls alone at these shapes {gemm / bound:4.2f}x, "
        f"the model's forward passes {forward / bound:4.2f}x, the rest of the step (rollout, reward, CEM) "
        f"{(seconds - forward) / bound:4.2f}x"
    )


if __name__ == "__main__":
    main()
