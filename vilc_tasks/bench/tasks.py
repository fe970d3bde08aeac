"""The leaderboard's tasks: names resolved to gymnasium ids, entry tasks per backend, their envs.

An entry's task is recorded as the gymnasium id on robosuite and as ``"<id>@<backend>"`` on
another backend (:func:`entry_task`), so that every table and plot keeps the backends apart.
"""
from __future__ import annotations

from typing import Any, Mapping, Optional, Tuple

import gymnasium as gym

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.errors import UnknownNameError
from vilc_tasks.wrappers import CommonStiffness

DEFAULT_BACKEND = "robosuite"


def entry_task(task_id: str, backend: str) -> str:
    """The task of an entry as recorded: the id on robosuite, ``"<id>@<backend>"`` on another
    backend (so every table and plot keeps the backends apart)."""
    return task_id if backend == DEFAULT_BACKEND else f"{task_id}@{backend}"


def split_entry_task(task: str) -> Tuple[str, str]:
    """Inverse of :func:`entry_task`: (task id, backend)."""
    task_id, _, backend = task.partition("@")
    return task_id, backend or DEFAULT_BACKEND


def task_label_of(task_id: str) -> str:
    return task_id.split("/")[-1]


def backend_has_task(task_id: str, backend: str) -> Optional[str]:
    """None if ``task_id`` runs on ``backend``, else the reason it does not."""
    if backend == DEFAULT_BACKEND:
        return None
    try:
        from vilc_tasks.maniskill.tasks import TASKS  # the optional backend, imported where it is asked for
    except ImportError as e:
        return f"the maniskill backend needs mani-skill ({e})"
    name = gym.registry[task_id].kwargs.get("task") if task_id in gym.registry else None
    return None if name in TASKS else f"{task_label_of(task_id)} has no ManiSkill version"


def registered_tasks() -> Tuple[str, ...]:
    """Registered gymnasium ids in a ``vilc*`` namespace, sorted."""
    return tuple(sorted(k for k in gym.registry if k.split("/")[0].startswith("vilc") and "/" in k))


def resolve_task_id(name: str) -> str:
    """Full gymnasium id for ``name``: an id, or a short name like ``"Push"``.

    Raises:
        UnknownNameError: listing the registered vilc tasks.
    """
    for candidate in (name, f"vilc/{name}-v0", f"vilc/{name}"):
        if candidate in gym.registry:
            return candidate
    known = registered_tasks()
    raise UnknownNameError(
        f"unknown task {name!r}; registered vilc tasks are: {', '.join(known) if known else '(none registered)'}"
    )


def build_env(task_id: str, backend: str, kwargs: Mapping[str, Any], common: bool) -> gym.Env:
    """``gym.make(task_id, **kwargs)`` on ``backend``, seen through CommonStiffness if ``common``."""
    env = gym.make(task_id, **kwargs, **({} if backend == DEFAULT_BACKEND else {"backend": backend}))
    return CommonStiffness(env) if common else env


def make_task_env(task: str, profile: Profile, agent: Optional[str] = None) -> gym.Env:
    """The env of an entry task (see :func:`entry_task`) with the profile's kwargs for the
    entries of ``agent`` (a label of the profile; None: the task's own kwargs), seen through
    CommonStiffness where the profile says so."""
    task_id, backend = split_entry_task(task)
    kwargs = profile.env_kwargs.get(task_id, {}) if agent is None else profile.task_kwargs(agent, task_id)
    return build_env(task_id, backend, kwargs, common=agent is not None and profile.common(agent))


__all__ = ["DEFAULT_BACKEND", "backend_has_task", "build_env", "entry_task", "make_task_env", "registered_tasks",
           "resolve_task_id", "split_entry_task", "task_label_of"]
