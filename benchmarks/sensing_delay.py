"""What a one-step sensing delay costs a stiffness policy, on the impedance toy.

On every simulator task the observation reads the force of the control step that just ended,
so a policy meets a new push one step late; the toy's ``f_ext_timing="ahead"`` announces it
instead. For each setting this prints the best fixed stiffness (a log grid of 40 over
[20, 2000] N/m) and the best two-level policy "K_on while a force is sensed, else K_off"
(a 12 x 12 log grid), and their ratio of returns (< 1: the policy is cheaper).

    python benchmarks/sensing_delay.py
"""
from __future__ import annotations

import itertools

import numpy as np

from vilc_tasks.toys.impedance import ImpedanceToy

#: (label, toy options): a 10 N pulse over 1-2 s of a 3 s episode, at 10 Hz and at 50 Hz control
SETTINGS = (
    ("10 Hz", dict(horizon=30)),
    ("50 Hz", dict(horizon=150, control_freq=50.0)),
)


def episode_return(env: ImpedanceToy, policy) -> float:
    obs, _ = env.reset(seed=0)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        if terminated or truncated:
            return total


def best_returns(env: ImpedanceToy):
    """(best fixed return, its K) and (best two-level return, K_on, K_off); K in N/m."""
    f = env.obs_layout["f_ext"]
    fixed = max((episode_return(env, lambda o, k=k: env.stiffness_to_action(np.array([k]))), k)
                for k in np.geomspace(20.0, 2000.0, 40))
    two_level = max(
        (episode_return(env, lambda o, on=on, off=off: env.stiffness_to_action(
            np.array([on if abs(o[f][2]) > 0 else off]))), on, off)
        for on, off in itertools.product(np.geomspace(100.0, 2000.0, 12), np.geomspace(20.0, 1000.0, 12)))
    return fixed, two_level


def main() -> None:
    print(f"{'control':>8} {'timing':>6} {'best fixed':>18} {'best two-level':>26} {'ratio':>6}")
    for (label, options), timing in itertools.product(SETTINGS, ("ended", "ahead")):
        env = ImpedanceToy(force_profile="step", force=(0.0, 0.0, 10.0), t_on=1.0, t_off=2.0,
                           f_ext_timing=timing, **options)
        (r_fixed, k), (r_two, on, off) = best_returns(env)
        print(f"{label:>8} {timing:>6} {r_fixed:9.2f} @ {k:5.0f} N/m {r_two:9.2f} @ {on:5.0f}/{off:5.0f} N/m "
              f"{r_two / r_fixed:6.2f}")


if __name__ == "__main__":
    main()
