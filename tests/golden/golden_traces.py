"""Record the golden traces that ``test_golden_traces.py`` replays.

One trace per registered task id and backend: ``reset(seed=0)``, then ``STEPS`` steps of
actions drawn from ``default_rng(1)``; kept per step: observation, reward, stiffness and
f_ext from the info. Rerun only when a change of behaviour is intended, and say why in the
commit::

    python tests/golden/golden_traces.py           # writes tests/golden/traces.npz
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Dict, List, Tuple

import gymnasium as gym
import numpy as np

import vilc_tasks  # noqa: F401  (registers the tasks)

STEPS = 20
HERE = Path(__file__).resolve().parent
FILE = HERE / "traces.npz"
BACKENDS = ("robosuite", "maniskill")


def cases() -> List[Tuple[str, str]]:
    """(gym id, backend) of every task with a version on that backend."""
    out = []
    for task_id in sorted(i for i in gym.registry if i.startswith("vilc/")):
        out.append((task_id, "robosuite"))
        try:
            from vilc_tasks.maniskill.tasks import TASKS
        except ImportError:
            continue
        if gym.registry[task_id].kwargs.get("task") in TASKS:
            out.append((task_id, "maniskill"))
    return out


def key(task_id: str, backend: str) -> str:
    return f"{task_id.split('/')[-1]}@{backend}"


def trace(task_id: str, backend: str, steps: int = STEPS) -> Dict[str, np.ndarray]:
    """The trace of one task on one backend (see the module docstring)."""
    env = gym.make(task_id, backend=backend)
    try:
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(1)
        rows: Dict[str, list] = {"obs": [obs], "reward": [], "stiffness": [], "f_ext": []}
        for _ in range(steps):
            obs, reward, _, _, info = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
            rows["obs"].append(obs)
            rows["reward"].append(reward)
            rows["stiffness"].append(np.asarray(info["stiffness"], dtype=float))
            rows["f_ext"].append(np.asarray(info["f_ext"], dtype=float))
        return {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    finally:
        env.close()


def main() -> None:
    arrays = {}
    for task_id, backend in cases():
        print(key(task_id, backend), file=sys.stderr)
        for name, value in trace(task_id, backend).items():
            arrays[f"{key(task_id, backend)}/{name}"] = value
    np.savez_compressed(FILE, **arrays)
    print(f"wrote {len(arrays)} arrays to {FILE}", file=sys.stderr)


if __name__ == "__main__":
    main()
