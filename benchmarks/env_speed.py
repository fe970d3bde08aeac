"""Simulation speed of the VIC tasks against robosuite's own Lift / Panda / OSC.

Measures simulated seconds per wall-clock second (and env steps per second) of
each robosuite task in ``vilc_tasks`` ("CartesianCompliance", "FallingObject",
"Push", "DrawerOpening", "SweepForceTracking" with VIC-force and with HFMC) and of the reference, robosuite 1.5.2's ``Lift`` with
``Panda`` and its default OSC controller, in one process, at the same control
frequency and simulation timestep (robosuite's default 0.002 s). Every env is
stepped with a constant zero action and reset when ``done``; only the
``env.step`` calls are timed (construction, warm-up and resets are not). Each
repeat measures all envs in turn (order reversed on every other repeat, so
machine noise hits reference and ours alike) and the best repeat is reported,
with the ratio ours / reference (target: >= 1.0). The row ``Lift/VIC`` is the
same Lift scene with our VIC arm controller instead of OSC: it isolates the
controller's cost from the tasks' own scenes (contacts, extra objects). The row
``Wipe/OSC`` is robosuite's own contact task (Panda, default OSC): the sweep task's
target is a ratio Sweep / Wipe >= 1.0, printed at the end.

Run from the repository root:

    .venv/bin/python benchmarks/env_speed.py
    .venv/bin/python benchmarks/env_speed.py --control-freq 20 --seconds 5 --repeats 1 --tasks Push
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import robosuite

import vilc_tasks  # noqa: F401  (registers the tasks with robosuite)
from vilc_tasks.controllers import load_config

TASKS = ("CartesianCompliance", "FallingObject", "Push", "DrawerOpening", "SweepForceTracking",
         "SweepForceTracking/HFMC")
REFERENCE = "Lift/OSC"
LIFT_VIC = "Lift/VIC"
WIPE = "Wipe/OSC"


def make(name: str, control_freq: float):
    if name in (REFERENCE, LIFT_VIC):
        controller = load_config("vic", reference="task") if name == LIFT_VIC else None
        return robosuite.make(
            "Lift", robots="Panda", has_renderer=False, has_offscreen_renderer=False,
            use_camera_obs=False, control_freq=control_freq, controller_configs=controller,
        )
    if name == WIPE:
        return robosuite.make("Wipe", robots="Panda", has_renderer=False, has_offscreen_renderer=False,
                              use_camera_obs=False, control_freq=control_freq)
    task, _, controller = name.partition("/")
    return robosuite.make(task, control_freq=control_freq, **({"controller": controller.lower()} if controller else {}))


def run(env, seconds: float) -> float:
    """Step ``env`` with zero actions for ``seconds`` simulated seconds; returns the wall
    seconds spent inside ``env.step`` (resets are not counted)."""
    action = np.zeros(env.action_dim)
    env.reset()
    busy = 0.0
    for _ in range(int(round(seconds / env.control_timestep))):
        t0 = time.perf_counter()
        _, _, done, _ = env.step(action)
        busy += time.perf_counter() - t0
        if done:
            env.reset()
    return busy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--control-freq", type=float, default=10.0, help="control frequency in Hz (tasks use 10; 20 also fine)")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds timed per env and repeat")
    p.add_argument("--repeats", type=int, default=3, help="repeats; the best is reported")
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS), help="subset of our tasks")
    args = p.parse_args()

    names = [REFERENCE, LIFT_VIC, *args.tasks]
    if any(t.startswith("SweepForceTracking") for t in args.tasks):
        names.append(WIPE)
    envs = {name: make(name, args.control_freq) for name in names}
    dt = envs[REFERENCE].model_timestep
    for name, env in envs.items():  # same physics step and control rate, or the comparison means nothing
        assert env.model_timestep == dt, f"{name}: timestep {env.model_timestep} != {dt}"
        assert abs(env.control_timestep - 1.0 / args.control_freq) < 1e-12, name
        run(env, 10 * env.control_timestep)  # warm-up: reset, a few steps, numba JIT

    best = {name: float("inf") for name in names}
    for rep in range(args.repeats):
        for name in names if rep % 2 == 0 else names[::-1]:
            best[name] = min(best[name], run(envs[name], args.seconds))

    n_steps = {name: int(round(args.seconds / env.control_timestep)) for name, env in envs.items()}
    speed = {name: n_steps[name] * envs[name].control_timestep / best[name] for name in names}
    print(f"\ncontrol_freq {args.control_freq:g} Hz, timestep {dt:g} s, "
          f"{args.seconds:g} sim s per env, best of {args.repeats}")
    print(f"{'env':<22}{'sim s/wall s':>14}{'env steps/s':>14}{'ratio vs Lift/OSC':>20}")
    for name in names:
        print(f"{name:<22}{speed[name]:>14.2f}{n_steps[name] / best[name]:>14.1f}"
              f"{speed[name] / speed[REFERENCE]:>20.2f}")
    for name in names:
        if name.startswith("SweepForceTracking"):
            print(f"{name} / {WIPE} (sim s per wall s): {speed[name] / speed[WIPE]:.2f} (target >= 1.0)")
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
