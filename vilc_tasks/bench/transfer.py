"""Transfer and fine-tuning: a transfer agent's file learnt once on the transfer source and
reused on every task, and the fine-tunings that train such a file further on a task.

Also where the training checkpoints of an entry go (:func:`checkpoint_path`), shared with
the entries trained on their own task.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.registry import agent_class
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.bench.plans import EntryPlan, SourcePlan
from vilc_tasks.bench.records import CHECKPOINT_DIR
from vilc_tasks.bench.tasks import DEFAULT_BACKEND, build_env, entry_task
from vilc_tasks.checks import jsonable


def slug(text: str) -> str:
    """``text`` with every character a file name should not hold replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def checkpoint_path(label: str, task: str, seed: int, agent: type, enabled: bool,
                    folder: Optional[Path]) -> Optional[Path]:
    """Where the training checkpoint of ``label``'s entry (``task`` as recorded, ``seed``) goes
    under ``folder`` (created), or None: checkpoints off, no folder, or an ``agent`` class that
    does not declare ``checkpoints``."""
    if not enabled or folder is None or not agent.checkpoints:
        return None
    Path(folder).mkdir(parents=True, exist_ok=True)
    return Path(folder) / f"{slug(label)}-{slug(task)}-seed{seed}"


def remove_path(path: Optional[Path]) -> None:
    """Delete the file or folder ``path`` if there is one."""
    if path is not None and path.exists():
        shutil.rmtree(path) if path.is_dir() else path.unlink()


# -- transfer: learnt once on the source, reused everywhere ---------------------------
def model_path(label: str, seed: int, model_dir: Path, backend: str = DEFAULT_BACKEND) -> Path:
    """The learnt file of a transfer agent's ``seed`` on ``backend``."""
    suffix = "" if backend == DEFAULT_BACKEND else f"-{backend}"
    return Path(model_dir) / f"{label}-seed{seed}{suffix}.npz"


def model_ready(source: SourcePlan, seed: int, model_dir: Path, backend: str = DEFAULT_BACKEND) -> bool:
    """Whether the learnt file of ``seed`` exists and was learnt as ``source`` now learns it
    (:attr:`~vilc_tasks.bench.plans.SourcePlan.protocol`; a file from before the stats kept it:
    its samples are the budget). A file learnt otherwise is learnt again, in place."""
    path = model_path(source.label, seed, model_dir, backend)
    stats_path = path.with_suffix(".json")
    if not path.exists():
        return False
    if not stats_path.exists():  # a file without stats: nothing to compare
        return True
    stats = json.loads(stats_path.read_text())
    if "protocol" in stats:
        return stats["protocol"] == source.protocol
    return int(stats.get("samples", -1)) == source.budget


def pretrained_agent(source: SourcePlan, seed: int, model_dir: Path, backend: str = DEFAULT_BACKEND,
                     tensorboard_log: Optional[str] = None) -> Tuple[Agent, int]:
    """The transfer agent of ``seed``, learnt on the transfer source on ``backend`` (once: the
    file ``model_dir/<label>-seed<seed>[-<backend>].npz`` is reused by every later task and by a
    resumed run, as long as the profile learns it alike: :func:`model_ready`). A learning of the
    file writes TensorBoard logs to ``tensorboard_log``, where one is given; the file is the same.

    Returns:
        The agent built from that file (:meth:`~vilc_tasks.agents.base.Agent.from_model`, not
        yet bound to a task) and the samples its learning used on the source.
    """
    path = model_path(source.label, seed, model_dir, backend)
    stats_path = path.with_suffix(".json")
    cls = agent_class(source.agent)
    if not model_ready(source, seed, model_dir, backend):
        env = build_env(source.task, backend, source.env_kwargs, source.common)
        checkpoint = checkpoint_path(source.label, entry_task(source.task, backend), seed, cls, source.checkpoints,
                                     Path(model_dir).parent / CHECKPOINT_DIR)
        try:
            learner = cls(**source.options, **({"tensorboard_log": tensorboard_log} if tensorboard_log else {}))
            if checkpoint is not None:
                learner.use_checkpoint(checkpoint)
            stats = learner.train(env, source.budget, seed)
        finally:
            env.close()
        path.parent.mkdir(parents=True, exist_ok=True)
        # Stats first, each file complete or absent: the model file's existence means "learnt".
        tmp_stats = stats_path.with_name(f"{stats_path.name}.{os.getpid()}.tmp")
        tmp_stats.write_text(json.dumps({"samples": int(stats["samples"]), "protocol": source.protocol}))
        os.replace(tmp_stats, stats_path)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        learner.save(tmp)
        os.replace(tmp, path)
        remove_path(checkpoint)
    source_samples = int(json.loads(stats_path.read_text())["samples"]) if stats_path.exists() else 0
    return cls.from_model(str(path), **source.options), source_samples


# -- fine-tuning: a transferred agent trained further, in evaluated chunks -------------
def fine_tune(agent: Agent, env: gym.Env, plan: EntryPlan,
              folder: Optional[Path] = None) -> Tuple[Agent, Dict[str, Any]]:
    """Train a transferred ``agent`` further on ``env`` as the fine-tuning entry ``plan`` says
    (:class:`~vilc_tasks.bench.profiles.FineTune`), evaluating it before and after every chunk
    of ``eval_every`` env steps on the entry's first ``curve_episodes`` evaluation seeds.

    Fine-tuning is continued training: between chunks the agent is written to ``folder`` and
    read back with :meth:`~vilc_tasks.agents.base.Agent.continue_from` (its file keeps all the
    data so far: a model's transitions, a replay buffer), so every chunk learns from all the
    fine-tuning data so far and a killed entry resumes from its last chunk (with no
    ``folder``, a temporary one); chunk ``c`` trains with seed ``seed + 1000 * (c + 1)``.

    Returns:
        The fine-tuned agent and its training stats: ``samples`` (fine-tuning env steps),
        ``curve`` (one point per evaluation: ``samples`` and ``return_mean`` over the curve
        episodes; the first, at 0 samples, is the transferred agent's) and ``chunks`` (each
        chunk's own stats) and ``curve_reset_seeds`` (the evaluation seeds of every point).
    """
    tune, seed, seeds = plan.agent.finetune, plan.seed, plan.curve_seeds
    if tune is None:
        raise ValueError(f"{plan.label!r} is not a fine-tuning")
    cls = agent_class(plan.agent.agent)
    options = plan.agent.options
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(folder) if folder is not None else Path(scratch)
        state_file = folder / "state.json"

        def reload(name: str) -> Agent:
            fresh = cls.continue_from(str(folder / name), **options)
            fresh.bind(env, seed)
            return fresh

        def evaluate(who: Agent) -> None:
            returns = [run_episode(who, env, s, max_steps=plan.max_episode_steps)[0]["return"] for s in seeds]
            state["curve"].append({"samples": state["samples"], "return_mean": float(np.mean(returns))})

        if state_file.exists():  # resume after the last finished chunk
            state = json.loads(state_file.read_text())
            agent = reload(state["agent_file"])
        else:
            # the transferred agent, bound to this task and read back as a continued training (its
            # file keeps the first chunk's data too)
            state = {"samples": 0, "curve": [], "chunks": [], "agent_file": "agent-0.npz"}
            agent.bind(env, seed)
            folder.mkdir(parents=True, exist_ok=True)
            agent.save(folder / state["agent_file"])
            agent = reload(state["agent_file"])
            evaluate(agent)
        while state["samples"] < tune.budget:
            chunk = len(state["chunks"])
            stats = agent.train(env, min(tune.eval_every, tune.budget - state["samples"]), seed + 1000 * (chunk + 1))
            if int(stats["samples"]) <= 0:
                raise RuntimeError(f"{plan.label}: fine-tuning chunk {chunk} trained no samples")
            # Each chunk's agent in its own file, the state (naming it) written last: a kill at
            # any point resumes from a consistent pair.
            name, previous = f"agent-{chunk + 1}.npz", state["agent_file"]
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f"agent.{os.getpid()}.tmp.npz"
            agent.save(tmp)
            os.replace(tmp, folder / name)
            state["samples"] += int(stats["samples"])
            state["chunks"].append(jsonable({k: v for k, v in stats.items() if k != "samples"}))
            state["agent_file"] = name
            agent = reload(name)  # go on from the file, exactly as a resumed entry does
            evaluate(agent)
            tmp = folder / f"state.{os.getpid()}.tmp"
            tmp.write_text(json.dumps(state))
            os.replace(tmp, state_file)
            if previous is not None:
                (folder / previous).unlink(missing_ok=True)
        if folder != Path(scratch):
            remove_path(folder)
    return agent, {"samples": state["samples"], "curve": state["curve"], "chunks": state["chunks"],
                   "curve_reset_seeds": [int(s) for s in seeds]}


__all__ = ["checkpoint_path", "fine_tune", "model_path", "model_ready", "pretrained_agent", "remove_path", "slug"]
