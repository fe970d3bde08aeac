"""Our part of ManiSkill's environment state: numpy snapshots as ManiSkill-style tensors.

ManiSkill 3.0.1's ``env.get_state_dict()`` holds actor and articulation states only (nested
dicts of ``(num_envs, D)`` torch tensors, which ``RecordEpisode`` writes to h5 and
``env.get_state()`` flattens). What our control modes and tasks carry besides (references,
gains, adaptive and tank state, cached model and readings, task clock, schedules, random
generators) joins it under the keys ``"controller"`` and ``"task"``, in the same form: every
leaf a float64 tensor of shape ``(1, D)`` whose D depends only on the configuration, so that
the states of one episode stack into arrays.

A snapshot here is a dict of numpy arrays (:data:`vilc_tasks.controllers.laws.Snapshot`);
:func:`to_tensors` and :func:`from_tensors` convert it, the latter shaped like a template
snapshot of the live object (restoring needs an object built alike: the same env id and
keyword arguments).
"""
from __future__ import annotations

from typing import Any, Dict, Mapping

import numpy as np
import torch


def to_tensors(snap: Mapping[str, Any]) -> Dict[str, Any]:
    """A snapshot (nested dicts of numpy arrays or numbers) as nested dicts of float64 ``(1, D)`` tensors."""
    out: Dict[str, Any] = {}
    for key, value in snap.items():
        if isinstance(value, Mapping):
            out[key] = to_tensors(value)
        else:
            out[key] = torch.from_numpy(np.array(value, dtype=np.float64).reshape(1, -1))
    return out


def from_tensors(state: Mapping[str, Any], like: Mapping[str, Any]) -> Dict[str, Any]:
    """Inverse of :func:`to_tensors`: numpy arrays shaped like the template snapshot ``like``.

    Raises:
        KeyError: when ``state`` lacks an entry of ``like``.
        ValueError: when an entry's size differs (a state of an env built otherwise).
    """
    out: Dict[str, Any] = {}
    for key, template in like.items():
        if key not in state:
            raise KeyError(f"state entry {key!r} missing")
        if isinstance(template, Mapping):
            out[key] = from_tensors(state[key], template)
            continue
        value = state[key]
        value = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
        shape = np.shape(template)
        if value.size != int(np.prod(shape)):
            raise ValueError(f"state entry {key!r} has {value.size} values, this env needs {int(np.prod(shape))}")
        out[key] = value.astype(np.float64).reshape(shape)
    return out


def unflatten_state(flat: Any, template: Mapping[str, Any]) -> Dict[str, Any]:
    """The state dict of a flat state vector (``env.get_state()``, ``(num_envs, D)``), laid out
    as ``template`` (a state dict of the same env; ManiSkill's flattening order: nested dicts
    in insertion order, each leaf's last dimension, a 1-D leaf counting as one column)."""
    flat = flat if isinstance(flat, torch.Tensor) else torch.as_tensor(np.asarray(flat))
    if flat.ndim == 1:
        flat = flat[None]
    pos = 0

    def walk(tmpl: Mapping[str, Any]) -> Dict[str, Any]:
        nonlocal pos
        out: Dict[str, Any] = {}
        for key, leaf in tmpl.items():
            if isinstance(leaf, Mapping):
                out[key] = walk(leaf)
                continue
            width = 1 if leaf.ndim == 1 else int(leaf.shape[-1])
            part = flat[:, pos:pos + width]
            out[key] = part[:, 0] if leaf.ndim == 1 else part
            pos += width
        return out

    state = walk(template)
    if pos != flat.shape[-1]:
        raise ValueError(f"a state vector of this env has {pos} entries, got {flat.shape[-1]}")
    return state
