"""Simulation speed of the VIC tasks against robosuite's own Lift / Panda / OSC.

Measures simulated seconds per wall-clock second (and env steps per second) of
each robosuite task in ``vilc_tasks`` ("CartesianCompliance", "FallingObject",
"Push", "DrawerOpening", "SweepForceTracking" with VIC-force and with HFMC) and of the reference,
robosuite 1.5.2's ``Lift`` with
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
target is a ratio Sweep / Wipe >= 1.0, printed at the end. Each row also times bare ``mujoco.mj_step``
on a copy of that env's own model and state ("raw mj_step"), the physics alone, and the env's share
of it; for CartesianCompliance the targets are 3x Lift/OSC and a share of 0.35, printed at the end.

ManiSkill side (``--backend maniskill``, run after the robosuite side by default when
mani-skill is installed): ManiSkill's own ``PushCube-v1`` with its ``pd_ee_delta_pose``
control mode is the reference, against the same task with our ``vic`` control mode and
against our ManiSkill tasks, all at the same physics rate (500 Hz) and control rate, in one
process; target ``PushCube/vic`` / ``PushCube/pd_ee_delta_pose`` >= 1.0.

Run from the repository root:

    .venv/bin/python benchmarks/env_speed.py
    .venv/bin/python benchmarks/env_speed.py --control-freq 20 --seconds 5 --repeats 1 --tasks Push
    .venv/bin/python benchmarks/env_speed.py --backend maniskill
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


def run_raw(env, seconds: float) -> float:
    """Wall seconds of ``seconds`` simulated seconds of bare ``mujoco.mj_step`` on a copy of
    ``env``'s own model and state after a reset (no controller, no Python between steps): the
    physics alone, the floor of what the env's step can cost."""
    import mujoco

    env.reset()
    model = env.sim.model._model
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, env.sim.data._data)
    n = int(round(seconds / model.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0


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


MS_REFERENCE = "PushCube/pd_ee_delta_pose"
MS_VIC = "PushCube/vic"
MS_SIM_FREQ = 500


def make_maniskill(name: str, control_freq: int):
    import gymnasium as gym

    if name in (MS_REFERENCE, MS_VIC):
        return gym.make("PushCube-v1", control_mode=name.split("/")[1], obs_mode="state",
                        sim_config=dict(sim_freq=MS_SIM_FREQ, control_freq=control_freq)).unwrapped
    from vilc_tasks.maniskill.tasks import TASKS as MS_TASKS

    assert control_freq == 10, "our ManiSkill tasks run at their spec's 10 Hz"
    _, task, controller = (name.split("/") + [""])[:3]
    return MS_TASKS[task](obs_mode="state", sim_freq=MS_SIM_FREQ,
                          **({"controller": controller.lower()} if controller else {}))


def run_maniskill(env, seconds: float) -> float:
    """As :func:`run` for a ManiSkill env (zero actions, batched torch interface)."""
    import torch

    action = torch.zeros(env.action_space.shape)
    env.reset(seed=0)
    busy, steps = 0.0, 0
    for _ in range(int(round(seconds * env.control_freq))):
        t0 = time.perf_counter()
        env.step(action)
        busy += time.perf_counter() - t0
        steps += 1
        horizon = getattr(env, "horizon", None)
        if horizon and steps % horizon == 0:
            env.reset(seed=0)
    return busy


def maniskill_side(args) -> None:
    from vilc_tasks.maniskill.tasks import TASKS as MS_TASKS

    names = [MS_REFERENCE, MS_VIC] + [f"ManiSkill/{t}" for t in args.tasks if t.split("/")[0] in MS_TASKS]
    envs = {name: make_maniskill(name, int(args.control_freq)) for name in names}
    for env in envs.values():
        run_maniskill(env, 1.0)  # warm-up
    best = {name: float("inf") for name in names}
    for rep in range(args.repeats):
        for name in names if rep % 2 == 0 else names[::-1]:
            best[name] = min(best[name], run_maniskill(envs[name], args.seconds))
    speed = {name: args.seconds / best[name] for name in names}
    print(f"\nManiSkill (SAPIEN, CPU): physics {MS_SIM_FREQ} Hz, control {args.control_freq:g} Hz, "
          f"{args.seconds:g} sim s per env, best of {args.repeats}")
    print(f"{'env':<34}{'sim s/wall s':>14}{'env steps/s':>14}{'ratio vs ' + MS_REFERENCE:>34}")
    for name in names:
        print(f"{name:<34}{speed[name]:>14.2f}{speed[name] * args.control_freq:>14.1f}"
              f"{speed[name] / speed[MS_REFERENCE]:>34.2f}")
    print(f"{MS_VIC} / {MS_REFERENCE} (sim s per wall s): {speed[MS_VIC] / speed[MS_REFERENCE]:.2f} (target >= 1.0)")
    for env in envs.values():
        env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--control-freq", type=float, default=10.0,
                   help="control frequency in Hz (tasks use 10; 20 also fine)")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds timed per env and repeat")
    p.add_argument("--repeats", type=int, default=3, help="repeats; the best is reported")
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS), help="subset of our tasks")
    p.add_argument("--backend", nargs="+", choices=("robosuite", "maniskill"), default=None,
                   help="which sides to measure (default: robosuite, and maniskill when it is installed)")
    args = p.parse_args()
    backends = args.backend or ["robosuite"] + (["maniskill"] if vilc_tasks.MANISKILL else [])
    if "robosuite" in backends:
        robosuite_side(args)
    if "maniskill" in backends:
        maniskill_side(args)


def robosuite_side(args) -> None:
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
    raw = {name: float("inf") for name in names}
    for rep in range(args.repeats):
        for name in names if rep % 2 == 0 else names[::-1]:
            best[name] = min(best[name], run(envs[name], args.seconds))
            raw[name] = min(raw[name], run_raw(envs[name], args.seconds))

    n_steps = {name: int(round(args.seconds / env.control_timestep)) for name, env in envs.items()}
    speed = {name: n_steps[name] * envs[name].control_timestep / best[name] for name in names}
    physics = {name: args.seconds / raw[name] for name in names}
    print(f"\ncontrol_freq {args.control_freq:g} Hz, timestep {dt:g} s, "
          f"{args.seconds:g} sim s per env, best of {args.repeats}")
    print(f"{'env':<24}{'sim s/wall s':>14}{'env steps/s':>14}{'ratio vs Lift/OSC':>20}"
          f"{'raw mj_step sim s/wall s':>27}{'share of raw':>14}")
    for name in names:
        print(f"{name:<24}{speed[name]:>14.2f}{n_steps[name] / best[name]:>14.1f}"
              f"{speed[name] / speed[REFERENCE]:>20.2f}{physics[name]:>27.2f}{speed[name] / physics[name]:>14.2f}")
    if "CartesianCompliance" in names:
        cc = speed["CartesianCompliance"]
        print(f"CartesianCompliance / {REFERENCE}: {cc / speed[REFERENCE]:.2f} (target >= 3.0); "
              f"share of its raw mj_step: {cc / physics['CartesianCompliance']:.2f} (target >= 0.35)")
    for name in names:
        if name.startswith("SweepForceTracking"):
            print(f"{name} / {WIPE} (sim s per wall s): {speed[name] / speed[WIPE]:.2f} (target >= 1.0)")
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
