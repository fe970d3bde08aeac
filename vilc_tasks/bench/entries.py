"""One leaderboard entry: build the agent of an :class:`~vilc_tasks.bench.plans.EntryPlan`,
train it (or bind a transferred one, or fine-tune it), evaluate it, and make its "ok" record.

Each entry builds its own env and agent and seeds itself, so it shares no state with other
entries and runs anywhere (:mod:`vilc_tasks.bench.executors`) with the same record.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Dict, Mapping, Optional, Type, Union

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.registry import agent_class
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.bench.plans import EntryPlan, ModelPlan
from vilc_tasks.bench.records import RECORD_SCHEMA, code_version, now
from vilc_tasks.bench.tasks import build_env, entry_task
from vilc_tasks.bench.transfer import checkpoint_path, fine_tune, pretrained_agent, remove_path, slug
from vilc_tasks.checks import jsonable
from vilc_tasks.render import render_episode


def entry_env(plan: EntryPlan) -> gym.Env:
    """The entry's env: its task on its backend with its keyword arguments, seen through
    CommonStiffness where its label's plan says so."""
    return build_env(plan.task_id, plan.backend, plan.env_kwargs, plan.agent.common)


def tensorboard_folder(plan: Union[EntryPlan, ModelPlan], agent: Type[Agent]) -> Optional[str]:
    """The folder of the TensorBoard logs of the entry ``plan``'s training (or of a transfer
    agent's learning on its source, on the source task),
    ``<plan.tensorboard>/<profile>/<label>-<task>-seed<seed>``, or None: no logs asked for
    (:func:`~vilc_tasks.bench.plans.tensorboard_logs`), or an ``agent`` class that does not learn
    (:attr:`~vilc_tasks.agents.base.Agent.learns`) or takes no ``tensorboard_log`` option."""
    takes_it = any(f.name == "tensorboard_log" for f in dataclasses.fields(agent.Config))
    if plan.tensorboard is None or not agent.learns or not takes_it:
        return None
    return str(Path(plan.tensorboard) / slug(plan.profile) / f"{slug(plan.label)}-{slug(plan.task)}-seed{plan.seed}")


def video_path(plan: EntryPlan) -> Optional[Path]:
    """Where the entry ``plan`` writes the video of its first evaluation episode
    (``<plan.video>/<profile>/<label>-<task>-seed<seed>.mp4``), or None (no videos asked for)."""
    if plan.video is None:
        return None
    return Path(plan.video) / slug(plan.profile) / f"{slug(plan.label)}-{slug(plan.task)}-seed{plan.seed}.mp4"


def write_video(plan: EntryPlan, agent: Agent) -> Optional[Path]:
    """Replay the entry's first evaluation episode with ``agent`` on a rendering twin of its
    env (robosuite: offscreen EGL; ManiSkill: SAPIEN) and write it at :func:`video_path`, the
    stiffness drawn in; None where no video is asked for."""
    path = video_path(plan)
    if path is None or not plan.eval_seeds:
        return None
    env = build_env(plan.task_id, plan.backend, {**plan.env_kwargs, "render_mode": "rgb_array"}, plan.agent.common)
    try:
        return render_episode(env, agent, path, seed=plan.eval_seeds[0], max_steps=plan.max_episode_steps)
    finally:
        env.close()


def run_entry(
    plan: EntryPlan,
    env: gym.Env,
    *,
    on_episode: Optional[Callable[[], None]] = None,
    model_dir: Optional[Path] = None,
    checkpoint_dir: Optional[Path] = None,
) -> Dict[str, Any]:
    """Train and evaluate the entry ``plan`` on ``env``; returns its "ok" record.

    A transfer agent is learnt on the transfer source (see
    :func:`~vilc_tasks.bench.transfer.pretrained_agent`, files under ``model_dir``) and only
    bound to ``env``; a fine-tuning trains such a file further
    (:func:`~vilc_tasks.bench.transfer.fine_tune`). With the profile's ``checkpoints`` and a
    ``checkpoint_dir``, an agent whose class declares ``checkpoints`` trains with one there
    (resuming an interrupted entry), deleted at the end. With the plan's ``tensorboard`` folder
    a learning agent trains (or fine-tunes) with ``tensorboard_log`` at
    :func:`tensorboard_folder`; the record is the same.
    """
    started = time.perf_counter()
    a = plan.agent
    cls = agent_class(a.agent)
    logs = tensorboard_folder(plan, cls)
    logged = {} if logs is None else {"tensorboard_log": logs}
    trained_on, source_samples, checkpoint = plan.task, 0, None
    if a.source is not None:
        if model_dir is None:
            raise ValueError(f"transfer agent {a.source.label!r} needs a model_dir for its learnt files")
        agent, source_samples = pretrained_agent(a.source, plan.seed, model_dir, plan.backend)
        trained_on = entry_task(a.source.task, plan.backend)
    else:
        checkpoint = checkpoint_path(a.label, plan.task, plan.seed, cls, plan.checkpoints, checkpoint_dir)
        agent = cls(**{**a.options, **logged})
        if checkpoint is not None:
            agent.use_checkpoint(checkpoint)
    if a.finetune is not None:
        folder = checkpoint_dir / slug(f"{a.label}-{plan.task}-seed{plan.seed}") if checkpoint_dir is not None else None
        # each chunk's agent is built from the plan's options: those with the logging folder
        tuned = dataclasses.replace(plan, agent=dataclasses.replace(a, options={**a.options, **logged}))
        agent, train_stats = fine_tune(agent, env, tuned, folder)
    elif a.source is not None:
        train_stats = agent.bind(env, plan.seed)
    else:
        train_stats = agent.train(env, a.budget, plan.seed)
    remove_path(checkpoint)  # the entry is done: its record replaces the checkpoint
    if not isinstance(train_stats, Mapping) or "samples" not in train_stats:
        raise TypeError(f"{type(agent).__name__}.train() must return a dict with 'samples', got {train_stats!r}")
    samples = int(train_stats["samples"])
    trained = time.perf_counter()
    episodes, trace = [], None
    for i, reset_seed in enumerate(plan.eval_seeds):
        episode, ep_trace = run_episode(
            agent, env, reset_seed, max_steps=plan.max_episode_steps, record_trace=plan.record_trace and i == 0
        )
        episodes.append(episode)
        trace = trace or ep_trace
        if on_episode is not None:
            on_episode()
    finished = time.perf_counter()
    write_video(plan, agent)
    metric_names = sorted({k for ep in episodes for k in ep["metrics"]})
    return {
        "schema": RECORD_SCHEMA,
        "status": "ok",
        "profile": plan.profile,
        "agent": a.label,
        "task": plan.task,
        "backend": plan.backend,
        "seed": plan.seed,
        "agent_kwargs": dict(a.options),
        "env_kwargs": dict(plan.env_kwargs),
        "budget": a.train_budget,
        "samples": samples,
        "trained_on": trained_on,
        "transferred": a.transferred,
        "fine_tuned_from": a.finetune.source if a.finetune is not None else None,
        "common_stiffness": a.common,
        "source_samples": source_samples,
        "train_stats": jsonable({k: v for k, v in train_stats.items() if k != "samples"}),
        "adapted_dofs": list(agent.binding.adapted_dofs) if agent.binding else [],
        "episodes": episodes,
        "return_mean": float(np.mean([ep["return"] for ep in episodes])),
        "mean_cost_mean": float(np.mean([ep["mean_cost"] for ep in episodes])),
        "metrics": {m: float(np.mean([ep["metrics"][m] for ep in episodes if m in ep["metrics"]]))
                    for m in metric_names},
        "train_time_s": trained - started,
        "eval_time_s": finished - trained,
        "wall_time_s": finished - started,
        "trace": trace,
        "protocol": plan.protocol,
        "code": code_version(),
        "finished_at": now(),
    }


__all__ = ["entry_env", "run_entry", "tensorboard_folder", "video_path", "write_video"]
