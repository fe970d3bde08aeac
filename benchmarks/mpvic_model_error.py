"""Held-out one-step error of MPVIC's impedance model learnt on CartesianCompliance's training mode.

The training mode draws a new push U(-20, 20) N and goal offset U(-10, 10) cm at every control
step; the observation that ends a step senses the push and goal that acted during it. This
learns MPVIC's model (Algorithm 6, ``--budget`` env steps, fast planner) several times and
prints each model's relative L2 error on the position and velocity change of one held-out
episode of random stiffness, with its learning time and number of fits:

- ``--compare pairing`` (default): each transition paired with the acted push (the agent's
  behaviour) and with the previous observation's push (what it did before);
- ``--compare refit``: refitting after every episode against the schedules ``--growth``
  (``refit_growth``: refit once the data has grown by that fraction), the acted push paired.

    python benchmarks/mpvic_model_error.py [--budget 400] [--backend robosuite]
    python benchmarks/mpvic_model_error.py --compare refit --budget 3000 --growth 0.1 0.25
"""
from __future__ import annotations

import argparse
import time
from typing import Callable, Dict, Tuple

import gymnasium as gym
import numpy as np
import torch

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents.model_based import collect_episode
from vilc_tasks.agents.mpvic import HELD_PARTS, MPVICAgent


def random_transitions(env: gym.Env, seed: int):
    """(obs, actions, next_obs) of one episode of uniformly random stiffness."""
    rng = np.random.default_rng(seed)
    obs, actions, next_obs, _ = collect_episode(
        env, lambda _: rng.uniform(-1, 1, env.action_space.shape).astype(np.float32), 10**6, seed)
    return obs, actions, next_obs


def heldout_error(agent: MPVICAgent, held_out) -> np.ndarray:
    """Relative L2 error (6,) of the model's ensemble mean on the held-out changes of s."""
    x, y = agent._training_set(*held_out)
    x, y = x[: len(held_out[0])], y[: len(held_out[0])]  # the measured rows, not their mirror images
    with torch.no_grad():
        pred = agent.model.predict_mean(torch.as_tensor(x)).mean(0).numpy()
    return np.linalg.norm(pred - y, axis=0) / np.linalg.norm(y, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=400, help="env steps of model learning")
    parser.add_argument("--backend", default="robosuite", choices=("robosuite", "maniskill"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compare", default="pairing", choices=("pairing", "refit"))
    parser.add_argument("--growth", type=float, nargs="+", default=[0.1],
                        help="refit schedules compared with refitting after every episode (--compare refit)")
    args = parser.parse_args()
    torch.set_num_threads(1)

    def make() -> gym.Env:
        return gym.make("vilc/CartesianCompliance-v0", backend=args.backend, force_profile="train")

    # label -> (agent options, the parts the training set pairs from the next observation)
    runs: Dict[str, Tuple[Dict[str, float], Tuple[str, ...]]]
    if args.compare == "pairing":
        runs = {"acted push (next observation)": ({}, HELD_PARTS), "previous observation's push": ({}, ())}
    else:
        runs = {f"refit_growth={g:g}": ({"refit_growth": g}, HELD_PARTS) for g in [0.0, *args.growth]}
    held_out = random_transitions(make(), seed=10_000 + args.seed)
    for label, (options, parts) in runs.items():
        agent = MPVICAgent(preset="fast", **options)
        agent._held_parts: Callable[[], Tuple[str, ...]] = lambda parts=parts: parts  # how transitions pair
        started = time.perf_counter()
        stats = agent.train(make(), budget=args.budget, seed=args.seed)
        agent._held_parts = lambda: HELD_PARTS  # score every model on the acted push
        error = heldout_error(agent, held_out)
        pos, vel = (" / ".join(f"{e:.2f}" for e in part) for part in (error[:3], error[3:]))
        print(f"{label:32s} position x/y/z {pos}  velocity x/y/z {vel}  ({time.perf_counter() - started:.0f} s, "
              f"{stats['fits']} fits in {stats['fit_seconds']:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
