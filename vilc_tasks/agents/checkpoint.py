"""Training checkpoints of the model-based agents: everything a long ``train`` needs to resume.

A checkpoint (``.npz``, written atomically after every episode) holds the run's identity
(:func:`run_identity`: budget, seed, task, dimensions), counters and random state as JSON,
every episode's transitions and the model's weights; :func:`read_checkpoint` refuses a file
of another run, so a resumed run ends with the result of an uninterrupted one.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.penn import PENN

_CHECKPOINT_KEY = "__pets_checkpoint__"


_MODEL_PREFIX = "model/"


def run_identity(env: gym.Env, budget: int, seed: int, action_dim: int,
                 init_from: Optional[str] = None) -> Dict[str, Any]:
    """What a training checkpoint must match to be resumed: budget, seed, task id, dimensions
    and the agent file a fine-tuning starts from (None: from scratch)."""
    return {"budget": int(budget), "seed": int(seed), "task": getattr(getattr(env, "spec", None), "id", None),
            "obs_dim": int(env.observation_space.shape[0]), "action_dim": int(action_dim),
            "init_from": None if init_from is None else str(init_from)}


def write_checkpoint(path: Path, meta: Dict[str, Any], data: List[Tuple[np.ndarray, ...]],
                      model: Optional[PENN]) -> None:
    """Write a model-based agent's training state to ``path`` atomically: ``meta`` (JSON: the run's
    identity, counters, random state), every episode's (obs, action, next_obs) and the model."""
    arrays = {f"{k}{i}": part for i, episode in enumerate(data) for k, part in zip("oan", episode)}
    if model is not None:  # each fit continues from the last one: the weights are part of the state
        arrays.update(model.to_arrays(_MODEL_PREFIX))
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays, **{_CHECKPOINT_KEY: np.array(json.dumps(meta))})
    os.replace(tmp, path)


def read_checkpoint(path: Path, expected: Dict[str, Any]
                     ) -> Tuple[Dict[str, Any], List[Tuple[np.ndarray, ...]], Optional[PENN]]:
    """The checkpoint's state, data and model; refuses a file of another run with a clear error."""
    try:
        with np.load(path) as f:
            meta = json.loads(str(f[_CHECKPOINT_KEY]))
            data = [tuple(f[f"{k}{i}"] for k in "oan") for i in range(int(meta["episode"]))]
            model_arrays = {k: f[k] for k in f.files if k.startswith(_MODEL_PREFIX)}
            model = PENN.from_arrays(model_arrays, _MODEL_PREFIX) if model_arrays else None
    except (OSError, KeyError, ValueError) as e:
        raise ValueError(f"{path} is not a readable training checkpoint ({e}); delete it to start over") from None
    wrong = {k: (meta.get(k), v) for k, v in expected.items() if meta.get(k) != v}
    if wrong:
        raise ValueError(f"checkpoint {path} belongs to another run: {wrong} (found, expected); "
                         "delete it or pass another checkpoint path")
    return meta, data, model



__all__ = ["read_checkpoint", "run_identity", "write_checkpoint"]
