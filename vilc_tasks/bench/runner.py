"""Run agents x tasks x seeds and append one JSON line per (agent, task, seed).

Each entry: build its own env and the agent, ``train`` it with the profile's sample
budget, then evaluate ``eval_episodes`` deterministic episodes whose env resets are
seeded (the same seeds for every agent, see :meth:`Profile.eval_seeds`). Entries share
no state, so they run anywhere (:mod:`vilc_tasks.bench.executors`: in this process,
``--jobs N`` local workers, or Ray) with the same records.

Results go to ``<out>/results.jsonl``, one record per entry, written by the driver alone
as soon as the entry ends, so an interrupted run resumes by skipping the (agent, task,
seed) entries already recorded as done ("ok" or "not_applicable"); failed
entries are recorded too and retried on the next run.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Set, Tuple

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents.base import Agent, UnknownNameError, agent_class, make_agent
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.checks import jsonable
from vilc_tasks.wrappers import CommonStiffness

RESULTS_FILE = "results.jsonl"
MODEL_DIR = "models"  # learnt files of the transfer agents, one per (agent, seed)
CHECKPOINT_DIR = "checkpoints"  # training checkpoints of unfinished entries (profiles with checkpoints)
RECORD_SCHEMA = 1
DONE_STATUSES = ("ok", "not_applicable")
# Per-step info entries kept in the recorded trace (the thesis's fig. 10.3 / 11.3 rows).
TRACE_INFO_KEYS = ("stiffness", "f_ext", "eef_pos", "goal_pos", "deviation")

Log = Callable[[str], None]
EntryKey = Tuple[str, str, int]
DEFAULT_BACKEND = "robosuite"


def entry_task(task_id: str, backend: str) -> str:
    """The task of an entry as recorded: the id on robosuite, ``"<id>@<backend>"`` on another
    backend (so every table and plot keeps the backends apart)."""
    return task_id if backend == DEFAULT_BACKEND else f"{task_id}@{backend}"


def split_entry_task(task: str) -> Tuple[str, str]:
    """Inverse of :func:`entry_task`: (task id, backend)."""
    task_id, _, backend = task.partition("@")
    return task_id, backend or DEFAULT_BACKEND


def backend_has_task(task_id: str, backend: str) -> Optional[str]:
    """None if ``task_id`` runs on ``backend``, else the reason it does not."""
    if backend == DEFAULT_BACKEND:
        return None
    try:
        from vilc_tasks.maniskill.tasks import TASKS
    except ImportError as e:
        return f"the maniskill backend needs mani-skill ({e})"
    name = gym.registry[task_id].kwargs.get("task") if task_id in gym.registry else None
    return None if name in TASKS else f"{task_label_of(task_id)} has no ManiSkill version"


def task_label_of(task_id: str) -> str:
    return task_id.split("/")[-1]


def make_task_env(task: str, profile: Profile, agent: Optional[str] = None) -> gym.Env:
    """The env of an entry task (see :func:`entry_task`) with the profile's kwargs for the
    entries of ``agent`` (a label of the profile; None: the task's own kwargs), seen through
    CommonStiffness where the profile says so."""
    task_id, backend = split_entry_task(task)
    kwargs = profile.env_kwargs.get(task_id, {}) if agent is None else profile.task_kwargs(agent, task_id)
    return build_env(task_id, backend, kwargs, common=agent is not None and profile.common(agent))


def build_env(task_id: str, backend: str, kwargs: Mapping[str, Any], common: bool) -> gym.Env:
    """``gym.make(task_id, **kwargs)`` on ``backend``, seen through CommonStiffness if ``common``."""
    env = gym.make(task_id, **kwargs, **({} if backend == DEFAULT_BACKEND else {"backend": backend}))
    return CommonStiffness(env) if common else env


# -- tasks --------------------------------------------------------------------------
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


def validate_profile(profile: Profile) -> Profile:
    """Resolve task names and check agent names and options before anything runs.

    Raises:
        UnknownNameError: for an unknown task or agent (listing the valid ones).
        ValueError: for an unknown agent option.
    """
    tasks = tuple(resolve_task_id(t) for t in profile.tasks)
    env_kwargs = {}
    for key, kwargs in profile.env_kwargs.items():
        try:
            env_kwargs[resolve_task_id(key)] = dict(kwargs)
        except UnknownNameError:
            # Settings for a task that is not registered (yet) only matter if it runs.
            if key in profile.tasks:
                raise
    for name in profile.agents:
        agent_class(profile.agent_of(name))
        make_agent(profile.agent_of(name), **profile.options(name))
    source = resolve_task_id(profile.transfer_source) if profile.transfer_source else None
    agent_tasks = {a: tuple(resolve_task_id(t) for t in ts) for a, ts in profile.agent_tasks.items()}
    for name in profile.transfer_agents:
        if not callable(getattr(agent_class(profile.agent_of(name)), "from_model", None)):
            raise ValueError(f"transfer agent {name!r} cannot reuse a learnt file on other tasks "
                             "(its class has no from_model(path, **options))")
    return dataclasses.replace(profile, tasks=tasks, env_kwargs=env_kwargs, transfer_source=source,
                               agent_tasks=agent_tasks)


def model_path(agent_name: str, seed: int, model_dir: Path, backend: str = DEFAULT_BACKEND) -> Path:
    """The learnt file of a transfer agent's ``seed`` on ``backend``."""
    suffix = "" if backend == DEFAULT_BACKEND else f"-{backend}"
    return Path(model_dir) / f"{agent_name}-seed{seed}{suffix}.npz"


def source_protocol(profile: Profile, agent_name: str) -> Dict[str, Any]:
    """What a transfer agent's learnt file must have been learnt with to serve ``profile``: the
    agent's options and budget, the source task, its keyword arguments and the common wrapper."""
    return jsonable({"agent_kwargs": profile.options(agent_name), "budget": profile.budget(agent_name),
                     "task": profile.transfer_source, "env_kwargs": profile.source_kwargs(agent_name),
                     "common_stiffness": profile.common(agent_name)})


def model_ready(agent_name: str, seed: int, profile: Profile, model_dir: Path,
                backend: str = DEFAULT_BACKEND) -> bool:
    """Whether the learnt file of ``seed`` exists and was learnt as ``profile`` now learns it
    (:func:`source_protocol`; a file from before the stats kept it: its samples are the budget).
    A file learnt otherwise is learnt again, in place."""
    path = model_path(agent_name, seed, model_dir, backend)
    stats_path = path.with_suffix(".json")
    if not path.exists():
        return False
    if not stats_path.exists():  # a file without stats: nothing to compare
        return True
    stats = json.loads(stats_path.read_text())
    if "protocol" in stats:
        return stats["protocol"] == source_protocol(profile, agent_name)
    return int(stats.get("samples", -1)) == profile.budget(agent_name)


def pretrained_agent(agent_name: str, seed: int, profile: Profile, model_dir: Path,
                     backend: str = DEFAULT_BACKEND) -> Tuple[Agent, int]:
    """The transfer agent of ``seed``, learnt on the profile's transfer source on ``backend``
    (once: the file ``model_dir/<agent>-seed<seed>[-<backend>].npz`` is reused by every later
    task and by a resumed run, as long as the profile learns it alike: :func:`model_ready`).

    Returns:
        The agent built from that file (not yet bound to a task) and the samples its
        learning used on the source.
    """
    path = model_path(agent_name, seed, model_dir, backend)
    stats_path = path.with_suffix(".json")
    base, options = profile.agent_of(agent_name), profile.options(agent_name)
    if not model_ready(agent_name, seed, profile, model_dir, backend):
        env = build_env(profile.transfer_source, backend, profile.source_kwargs(agent_name), profile.common(agent_name))
        checkpoint = _checkpoint_path(agent_name, entry_task(profile.transfer_source, backend), seed, profile,
                                      Path(model_dir).parent / CHECKPOINT_DIR)
        try:
            learner = make_agent(base, **options, **({} if checkpoint is None else {"checkpoint": str(checkpoint)}))
            stats = learner.train(env, profile.budget(agent_name), seed)
        finally:
            env.close()
        path.parent.mkdir(parents=True, exist_ok=True)
        # Stats first, each file complete or absent: the model file's existence means "learnt".
        tmp_stats = stats_path.with_name(f"{stats_path.name}.{os.getpid()}.tmp")
        tmp_stats.write_text(json.dumps({"samples": int(stats["samples"]),
                                         "protocol": source_protocol(profile, agent_name)}))
        os.replace(tmp_stats, stats_path)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        learner.save(tmp)
        os.replace(tmp, path)
        _remove(checkpoint)
    source_samples = int(json.loads(stats_path.read_text())["samples"]) if stats_path.exists() else 0
    return agent_class(base).from_model(str(path), **options), source_samples


# -- results file -------------------------------------------------------------------
def read_records(path: Path, log: Optional[Log] = None) -> List[Dict[str, Any]]:
    """All records of a JSONL results file; unreadable lines (a run killed mid-write) are skipped."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                if log is not None:
                    log(f"{path}:{lineno}: ignoring an unreadable line (interrupted write?)")
                continue
            if isinstance(record, dict) and {"agent", "task", "seed", "status"} <= set(record):
                records.append(record)
    return records


def append_record(path: Path, record: Mapping[str, Any]) -> None:
    """Append ``record`` as one JSON line and flush it to disk."""
    path = Path(path)
    text = json.dumps(jsonable(record)) + "\n"
    # A run killed mid-line leaves no newline; start afresh so this record stays parseable.
    if path.exists() and path.stat().st_size > 0:
        with open(path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                text = "\n" + text
    # One write() of the whole line to an O_APPEND file: a killed driver leaves the line
    # complete or absent.
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = text.encode("utf-8")
        written = os.write(fd, data)
        while written < len(data):
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)


def entry_key(record: Mapping[str, Any]) -> EntryKey:
    """The (agent, task, seed) identity of a record (the task names its backend, :func:`entry_task`)."""
    return str(record["agent"]), str(record["task"]), int(record["seed"])


def _numeric(mapping: Mapping[str, Any]) -> Dict[str, float]:
    """The scalar numeric entries of ``mapping`` as floats (bools become 0 / 1)."""
    out = {}
    for key, value in mapping.items():
        if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)) or (
            isinstance(value, np.ndarray) and value.size == 1
        ):
            out[str(key)] = float(np.asarray(value).reshape(()))
    return out


# -- one entry ----------------------------------------------------------------------
def run_episode(
    agent: Agent,
    env: gym.Env,
    reset_seed: int,
    *,
    max_steps: int,
    record_trace: bool = False,
) -> Tuple[Dict[str, Any], Optional[Dict[str, Any]]]:
    """One deterministic evaluation episode.

    Returns:
        The episode record (return, mean cost per step, length, task metrics from
        ``env.unwrapped.episode_metrics()``) and, if ``record_trace``, the per-step
        trace (time in s, action, reward and the info entries of TRACE_INFO_KEYS).
    """
    plan = None
    if agent.privileged:  # e.g. the oracle: it optimises this episode before it starts
        plan = jsonable(agent.plan_episode(env, reset_seed))
    obs, info = env.reset(seed=reset_seed)
    agent.reset()
    dt = float(getattr(env.unwrapped, "control_dt", 1.0))
    trace: Optional[Dict[str, Any]] = None
    if record_trace:
        trace = {"dt": dt, "adapted_dofs": list(getattr(env.unwrapped, "adapted_dofs", ())),
                 "t": [], "action": [], "reward": [], **{k: [] for k in TRACE_INFO_KEYS}}
    rewards: List[float] = []
    terminated = truncated = False
    while not (terminated or truncated) and len(rewards) < max_steps:
        action = agent.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if trace is not None:
            trace["t"].append(len(rewards) * dt)
            trace["action"].append(np.asarray(action, dtype=float).tolist())
            trace["reward"].append(float(reward))
            for key in TRACE_INFO_KEYS:
                if key in info:
                    trace[key].append(np.asarray(info[key], dtype=float).tolist())
    metrics_fn = getattr(env.unwrapped, "episode_metrics", None)
    metrics = _numeric(metrics_fn()) if callable(metrics_fn) else {}
    episode = {
        "reset_seed": reset_seed,
        "return": float(np.sum(rewards)),
        # Reward is -cost, so the mean cost per step is minus the mean reward.
        "mean_cost": float(-np.mean(rewards)) if rewards else math.nan,
        "length": len(rewards),
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "capped": not (terminated or truncated),
        "metrics": metrics,
    }
    if plan is not None:
        episode["plan"] = plan
    return episode, trace


def entry_protocol(profile: Profile, agent_name: str, task_id: str, seed: int) -> Dict[str, Any]:
    """What the record of an entry must have been made with to stand for it in ``profile``:
    its budget, the agent's options, the env's keyword arguments, the evaluation reset seeds,
    for a transferred or fine-tuned agent the source's options, budget and task, and for a
    fine-tuning its evaluation grid. A record made otherwise (the profile changed since) is
    run again on resume (:func:`record_matches`)."""
    base_id, _ = split_entry_task(task_id)
    source = profile.finetune[agent_name].source if agent_name in profile.finetune else agent_name
    transferred = source in profile.transfer_agents
    out: Dict[str, Any] = {
        "budget": profile.budget(agent_name) if agent_name in profile.finetune or not transferred else 0,
        "agent_kwargs": profile.options(agent_name),
        "env_kwargs": profile.task_kwargs(agent_name, base_id),
        "eval_seeds": list(profile.eval_seeds(seed, agent_name)),
    }
    if transferred:
        out["source"] = {"agent_kwargs": profile.options(source), "budget": profile.budget(source),
                         "task": profile.transfer_source}
    if agent_name in profile.finetune:
        tune = profile.finetune[agent_name]
        out["finetune"] = {"eval_every": tune.eval_every, "curve_episodes": tune.curve_episodes}
    return jsonable(out)


def record_matches(record: Mapping[str, Any], protocol: Mapping[str, Any]) -> bool:
    """Whether a done record was made with ``protocol`` (:func:`entry_protocol`). A record from
    before records carried their protocol is compared on what it holds: budget, options, env
    keyword arguments, evaluation seeds and, for a transfer, the source's samples; a record of
    an entry found not applicable always matches."""
    if record.get("status") != "ok":
        return True
    if "protocol" in record:
        return jsonable(record["protocol"]) == protocol
    held = {"budget": record.get("budget"), "agent_kwargs": record.get("agent_kwargs"),
            "env_kwargs": record.get("env_kwargs"),
            "eval_seeds": [ep.get("reset_seed") for ep in record.get("episodes", [])]}
    if any(jsonable(value) != protocol[key] for key, value in held.items()):
        return False
    source = protocol.get("source")
    return source is None or not record.get("source_samples") or int(record["source_samples"]) == source["budget"]


def current_records(records: Sequence[Mapping[str, Any]], profile: Optional[Profile]) -> List[Dict[str, Any]]:
    """``records`` without those of the profile's planned entries that it now makes otherwise
    (:func:`record_matches`): a report of the profile shows what its protocol gives, the
    entries made otherwise count as pending until they are run again. Without a profile, all."""
    if profile is None:
        return [dict(r) for r in records]
    planned = set(plan_entries(profile))
    return [dict(r) for r in records
            if entry_key(r) not in planned or record_matches(r, entry_protocol(profile, *entry_key(r)))]


def run_entry(
    agent_name: str,
    task_id: str,
    seed: int,
    profile: Profile,
    env: gym.Env,
    *,
    record_trace: bool = False,
    on_episode: Optional[Callable[[], None]] = None,
    model_dir: Optional[Path] = None,
    checkpoint_dir: Optional[Path] = None,
) -> Dict[str, Any]:
    """Train and evaluate one (agent, task, seed) on ``env``; returns its "ok" record.

    A transfer agent of the profile is learnt on the transfer source (see
    :func:`pretrained_agent`, files under ``model_dir``) and only bound to ``env``. With the
    profile's ``checkpoints`` and a ``checkpoint_dir``, an agent whose config takes a
    ``checkpoint`` trains with one there (resuming an interrupted entry), deleted at the end.
    """
    started = time.perf_counter()
    agent_kwargs = profile.options(agent_name)
    base_id, backend = split_entry_task(task_id)
    trained_on, source_samples, checkpoint = task_id, 0, None
    source = profile.finetune[agent_name].source if agent_name in profile.finetune else agent_name
    if source in profile.transfer_agents:
        if model_dir is None:
            raise ValueError(f"transfer agent {source!r} needs a model_dir for its learnt files")
        agent, source_samples = pretrained_agent(source, seed, profile, model_dir, backend)
        trained_on = entry_task(profile.transfer_source, backend)
        budget = 0
    else:
        checkpoint = _checkpoint_path(agent_name, task_id, seed, profile, checkpoint_dir)
        agent = make_agent(profile.agent_of(agent_name), **agent_kwargs,
                           **({} if checkpoint is None else {"checkpoint": str(checkpoint)}))
        budget = profile.budget(agent_name)
    if agent_name in profile.finetune:
        budget = profile.budget(agent_name)
        folder = checkpoint_dir / _slug(f"{agent_name}-{task_id}-seed{seed}") if checkpoint_dir is not None else None
        agent, train_stats = fine_tune(agent, env, agent_name, seed, profile, folder)
    else:
        train_stats = agent.train(env, budget, seed)
    _remove(checkpoint)  # the entry is done: its record replaces the checkpoint
    if not isinstance(train_stats, Mapping) or "samples" not in train_stats:
        raise TypeError(f"{type(agent).__name__}.train() must return a dict with 'samples', got {train_stats!r}")
    samples = int(train_stats["samples"])
    trained = time.perf_counter()
    episodes, trace = [], None
    for i, reset_seed in enumerate(profile.eval_seeds(seed, agent_name)):
        episode, ep_trace = run_episode(
            agent, env, reset_seed, max_steps=profile.max_episode_steps, record_trace=record_trace and i == 0
        )
        episodes.append(episode)
        trace = trace or ep_trace
        if on_episode is not None:
            on_episode()
    finished = time.perf_counter()
    metric_names = sorted({k for ep in episodes for k in ep["metrics"]})
    return {
        "schema": RECORD_SCHEMA,
        "status": "ok",
        "profile": profile.name,
        "agent": agent_name,
        "task": task_id,
        "backend": backend,
        "seed": seed,
        "agent_kwargs": agent_kwargs,
        "env_kwargs": profile.task_kwargs(agent_name, base_id),
        "budget": budget,
        "samples": samples,
        "trained_on": trained_on,
        "transferred": agent_name in profile.transfer_agents,
        "fine_tuned_from": source if agent_name in profile.finetune else None,
        "common_stiffness": profile.common(agent_name),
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
        "protocol": entry_protocol(profile, agent_name, task_id, seed),
        "code": code_version(),
        "finished_at": _now(),
    }


def fine_tune(agent: Agent, env: gym.Env, label: str, seed: int, profile: Profile,
              folder: Optional[Path] = None) -> Tuple[Agent, Dict[str, Any]]:
    """Train a transferred ``agent`` further on ``env`` as the profile's fine-tuning ``label``
    says (:class:`~vilc_tasks.bench.profiles.FineTune`), evaluating it before and after every
    chunk of ``eval_every`` env steps on the entry's first ``curve_episodes`` evaluation seeds.

    Between chunks the agent is written to ``folder`` and read back with ``from_model`` (a
    PETS agent keeps its transitions: ``save_data``), so a killed entry resumes from its last
    chunk (with no ``folder``, a temporary one); chunk ``c`` trains with seed
    ``seed + 1000 * (c + 1)``. An agent whose options have ``save_data`` (PETS's transitions,
    SAC's replay buffer) writes its data with it, so every chunk learns from all the
    fine-tuning data so far.

    Returns:
        The fine-tuned agent and its training stats: ``samples`` (fine-tuning env steps),
        ``curve`` (one point per evaluation: ``samples`` and ``return_mean`` over the curve
        episodes; the first, at 0 samples, is the transferred agent's) and ``chunks`` (each
        chunk's own stats) and ``curve_reset_seeds`` (the evaluation seeds of every point).
    """
    tune = profile.finetune[label]
    cls = agent_class(profile.agent_of(label))
    options = profile.options(label)
    if "save_data" in {f.name for f in dataclasses.fields(cls.Config)}:
        options["save_data"] = True
    seeds = profile.eval_seeds(seed)[: tune.curve_episodes]
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(folder) if folder is not None else Path(scratch)
        state_file = folder / "state.json"

        def reload(name: str) -> Agent:
            fresh = cls.from_model(str(folder / name), **options)
            fresh.train(env, 0, seed)
            return fresh

        def evaluate(who: Agent) -> None:
            returns = [run_episode(who, env, s, max_steps=profile.max_episode_steps)[0]["return"] for s in seeds]
            state["curve"].append({"samples": state["samples"], "return_mean": float(np.mean(returns))})

        if state_file.exists():  # resume after the last finished chunk
            state = json.loads(state_file.read_text())
            agent = reload(state["agent_file"])
        else:
            # the transferred agent, bound to this task and rebuilt with the fine-tuning options
            # (save_data: the first chunk's data is kept too)
            state = {"samples": 0, "curve": [], "chunks": [], "agent_file": "agent-0.npz"}
            agent.train(env, 0, seed)
            folder.mkdir(parents=True, exist_ok=True)
            agent.save(folder / state["agent_file"])
            agent = reload(state["agent_file"])
            evaluate(agent)
        while state["samples"] < tune.budget:
            chunk = len(state["chunks"])
            stats = agent.train(env, min(tune.eval_every, tune.budget - state["samples"]), seed + 1000 * (chunk + 1))
            if int(stats["samples"]) <= 0:
                raise RuntimeError(f"{label}: fine-tuning chunk {chunk} trained no samples")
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
            _remove(folder)
    return agent, {"samples": state["samples"], "curve": state["curve"], "chunks": state["chunks"],
                   "curve_reset_seeds": [int(s) for s in seeds]}


def rerun_entry(profile: Profile, out_dir: Path, agent: str, task: str, seed: int) -> Dict[str, Any]:
    """Run the recorded entry (agent, task, seed) of ``out_dir`` again, in this process and in a
    scratch folder (a transfer agent reuses the recorded learnt file, copied there), and say how
    far the new record lands from the recorded one.

    Returns:
        ``recorded`` and ``rerun`` (the two records) and ``difference``: the absolute and
        relative difference of the mean return, the largest absolute difference of an episode
        return, and of each mean metric.

    Raises:
        KeyError: (an UnknownNameError) if ``out_dir`` holds no finished record of that entry,
            listing the entries it holds.
    """
    from vilc_tasks.bench.executors import ENTRY, Job, execute

    profile = validate_profile(profile)
    task = entry_task(resolve_task_id(split_entry_task(task)[0]), split_entry_task(task)[1])
    records = {entry_key(r): r for r in read_records(Path(out_dir) / RESULTS_FILE) if r["status"] == "ok"}
    recorded = records.get((agent, task, int(seed)))
    if recorded is None:
        held = ", ".join(f"{a} {t} {s}" for a, t, s in sorted(records)) or "(none)"
        raise UnknownNameError(f"{out_dir} has no finished record of {agent} {task} seed {seed}; it holds: {held}")
    with tempfile.TemporaryDirectory() as scratch:
        models = Path(out_dir) / MODEL_DIR
        if models.is_dir():
            shutil.copytree(models, Path(scratch) / MODEL_DIR)
        job = Job(ENTRY, agent, task, int(seed), profile, scratch, cpus=profile.cpus(agent),
                  record_trace=recorded.get("trace") is not None)
        rerun = execute(job, "inprocess", catch=False)
    ep_diff = max((abs(a["return"] - b["return"]) for a, b in zip(recorded["episodes"], rerun["episodes"])),
                  default=math.nan)
    diff = abs(rerun["return_mean"] - recorded["return_mean"])
    return {"recorded": recorded, "rerun": rerun, "difference": {
        "return_mean": diff, "return_mean_relative": diff / max(abs(recorded["return_mean"]), 1e-12),
        "episode_return_max": ep_diff,
        "metrics": {m: abs(rerun["metrics"].get(m, math.nan) - v) for m, v in recorded["metrics"].items()}}}


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def _checkpoint_path(agent_name: str, task: str, seed: int, profile: Profile,
                     checkpoint_dir: Optional[Path]) -> Optional[Path]:
    """Where the entry's training checkpoint goes, or None (no checkpoints, or the agent takes none)."""
    if not profile.checkpoints or checkpoint_dir is None:
        return None
    fields = {f.name for f in dataclasses.fields(agent_class(profile.agent_of(agent_name)).Config)}
    if "checkpoint" not in fields:
        return None
    Path(checkpoint_dir).mkdir(parents=True, exist_ok=True)
    return Path(checkpoint_dir) / f"{_slug(agent_name)}-{_slug(task)}-seed{seed}"


def _remove(checkpoint: Optional[Path]) -> None:
    if checkpoint is not None and checkpoint.exists():
        shutil.rmtree(checkpoint) if checkpoint.is_dir() else checkpoint.unlink()


#: tracked folders of results, left out of a record's ``modified``: a run appends to them
RESULT_FOLDERS = ("leaderboard", "results")


@functools.lru_cache(maxsize=1)
def code_version() -> Dict[str, Any]:
    """What code made a record: the package version and, in a git checkout, the commit and
    whether tracked files outside :data:`RESULT_FOLDERS` differed from it (``None`` where git
    cannot tell): the results files a run writes into do not make its code modified."""
    from vilc_tasks import __version__

    return _code_version(Path(__file__).resolve().parents[2], __version__)


def _code_version(root: Path, version: str) -> Dict[str, Any]:

    def git(*args: str) -> Optional[str]:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    outside = [f":(exclude){folder}" for folder in RESULT_FOLDERS]
    status = git("status", "--porcelain", "--untracked-files=no", "--", ".", *outside) if commit else None
    return {"version": version, "commit": commit, "modified": None if status is None else bool(status)}


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _status_record(status: str, agent: str, task: str, seed: int, profile: Profile, **extra: Any) -> Dict[str, Any]:
    return {"schema": RECORD_SCHEMA, "status": status, "profile": profile.name, "agent": agent,
            "task": task, "seed": seed, "finished_at": _now(), **extra}


# -- the whole benchmark ------------------------------------------------------------
@dataclass
class RunSummary:
    """What :func:`run_benchmark` did.

    Attributes:
        results_path: the JSONL results file.
        ran: entries trained and evaluated in this run.
        resumed: entries skipped because the file already recorded them as done.
        not_applicable: (agent, task, reason) pairs skipped in this run.
        failed: (agent, task, seed, error) entries that raised or whose worker kept dying.
        executor: the executor's name.
        retried: jobs started again after their worker died.
        wall_time_s: the run's wall time.
    """

    results_path: Path
    ran: int = 0
    resumed: int = 0
    not_applicable: List[Tuple[str, str, str]] = field(default_factory=list)
    failed: List[Tuple[str, str, int, str]] = field(default_factory=list)
    executor: str = "inprocess"
    retried: int = 0
    wall_time_s: float = 0.0


def _entry_line(record: Mapping[str, Any], attempts: int) -> str:
    """The log line of a finished entry: agent, task, seed, return, time."""
    what = f"{record['agent']} | {record['task']} | seed {record['seed']}"
    tries = f" (attempt {attempts})" if attempts > 1 else ""
    if record["status"] == "ok":
        return (f"done    {what} | return {record.get('return_mean', math.nan):.4g} | "
                f"{record.get('wall_time_s', 0.0):.1f} s{tries}")
    if record["status"] == "not_applicable":
        return f"n/a     {what} | {record.get('reason', '')}"
    return f"FAILED  {what} | {record.get('error', '')} | {record.get('wall_time_s', 0.0):.1f} s{tries}"


def plan_entries(profile: Profile) -> List[EntryKey]:
    """Every (agent, task, seed) entry of a validated profile, in run order (backend, task, agent, seed)."""
    return [(a, entry_task(t, b), s) for b in profile.backends for t in profile.tasks for a in profile.agents
            for s in profile.seeds if profile.runs(a, t)]


def run_benchmark(
    profile: Profile,
    out_dir: Path,
    *,
    fresh: bool = False,
    fail_fast: bool = False,
    progress: bool = True,
    log: Optional[Log] = None,
    executor: Any = None,
    jobs: Optional[int] = None,
    address: Optional[str] = None,
    max_retries: Optional[int] = None,
    on_submit: Optional[Callable[[Any, Any], None]] = None,
) -> RunSummary:
    """Run every (agent, task, seed) of ``profile`` not yet in ``out_dir/results.jsonl``.

    Entries run on an executor (:mod:`vilc_tasks.bench.executors`): by default one after
    another in this process; ``jobs`` > 1 local worker processes; ``executor="ray"`` Ray tasks
    (a local cluster, or the one at ``address``). Each entry builds its own env and seeds
    itself, so its record is the same under every executor. Transfer agents' source models
    are learnt first (once per agent and seed, unless the file exists) and the entries using
    them start once their file is there.

    This process alone writes the results file, one complete line per finished entry. A job
    whose worker dies is started again up to ``max_retries`` times (from its checkpoint, with
    the profile's ``checkpoints``), then recorded as an error with the reason.

    Args:
        profile: what to run (validated first; task names are resolved to ids).
        out_dir: output folder (created).
        fresh: move an existing results file aside (timestamped) and start over.
        fail_fast: stop at the first failing entry (in-process: re-raise its exception).
        progress: show a tqdm bar over entries.
        log: where the per-entry lines go (default: ``tqdm.write``).
        executor: an :class:`~vilc_tasks.bench.executors.Executor`, or a name ("inprocess",
            "local", "ray"), or None (from ``jobs``).
        jobs: worker processes (local) or CPUs (Ray's local cluster).
        address: Ray cluster address (``executor="ray"`` only).
        max_retries: starts after a worker died, per job (default: the executor's).
        on_submit: called with (executor, job) after each job is handed to the executor.
    """
    from vilc_tasks.bench.executors import Executor, describe, make_executor

    started = time.perf_counter()
    log = log or tqdm.write
    profile = validate_profile(profile)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / RESULTS_FILE
    own_executor = not isinstance(executor, Executor)
    if own_executor:
        executor = make_executor(executor, jobs=jobs, address=address, fail_fast=fail_fast,
                                 **({} if max_retries is None else {"max_retries": max_retries}))
    elif max_retries is not None:
        executor.max_retries = max_retries
    try:
        executor.check_storage(out_dir)
        if fresh and path.exists():
            backup = path.with_name(f"results.{datetime.now().strftime('%Y%m%d-%H%M%S')}.jsonl")
            path.rename(backup)
            log(f"moved the previous results to {backup}")
        summary = RunSummary(results_path=path, executor=executor.name)
        latest = {entry_key(r): r for r in read_records(path, log) if r["status"] in DONE_STATUSES}
        wanted = plan_entries(profile)
        stale = [k for k in wanted if k in latest and not record_matches(latest[k], entry_protocol(profile, *k))]
        pending = [k for k in wanted if k not in latest or k in stale]
        summary.resumed = len(wanted) - len(pending)
        if summary.resumed:
            log(f"resuming {path}: {summary.resumed} of {len(wanted)} entries already done, skipping them")
        if stale:
            log(f"{len(stale)} recorded entries were made with another budget, options, env or evaluation "
                f"seeds than the profile now gives: running them again ({', '.join(map(str, stale[:5]))}"
                f"{', ...' if len(stale) > 5 else ''})")
        with tqdm(total=len(pending), unit="entry", desc=profile.name, disable=not progress) as bar:
            writer = _ResultsWriter(path, summary, bar, log)
            plan = _Schedule.of(profile, pending, out_dir, writer, log)
            _drive(executor, plan, writer, profile, fail_fast=fail_fast, progress=progress, bar=bar,
                   log=log, on_submit=on_submit)
        summary.wall_time_s = time.perf_counter() - started
        log(f"{describe(executor)}: {summary.ran} entries ran in {summary.wall_time_s:.1f} s")
        return summary
    finally:
        if own_executor:
            executor.close()


class _ResultsWriter:
    """The only writer of the results file: one complete line per finished entry, never two
    for one entry in a run; keeps the run's summary and progress bar up to date."""

    def __init__(self, path: Path, summary: RunSummary, bar: Any, log: Log) -> None:
        self.path, self.summary, self.bar, self.log = path, summary, bar, log
        self.written: Set[EntryKey] = set()
        self.na_pairs: Set[Tuple[str, str]] = set()

    def record(self, record: Dict[str, Any], attempts: int = 1) -> None:
        key = entry_key(record)
        if key in self.written:
            return
        self.written.add(key)
        if attempts > 1:
            record["attempts"] = attempts
        append_record(self.path, record)
        self.bar.update(1)
        status, summary = record["status"], self.summary
        if status == "ok":
            summary.ran += 1
        elif status == "not_applicable":
            pair = (record["agent"], record["task"])
            if pair not in self.na_pairs:
                self.na_pairs.add(pair)
                summary.not_applicable.append((*pair, str(record.get("reason", ""))))
                self.log(f"skipping {pair[0]} on {pair[1]}: not applicable ({record.get('reason', '')})")
            return
        else:
            summary.failed.append((record["agent"], record["task"], record["seed"], str(record.get("error", ""))))
            if record.get("stage") == "make_env":
                self.log(f"could not make {record['task']}: {record.get('error', '')}")
        self.log(_entry_line(record, attempts))


@dataclass
class _Schedule:
    """What to submit: the transfer source models to learn (first) and the entries ready to
    run (``todo``), and the entries waiting for a model, by (agent, source task, seed)."""

    todo: List[Any]
    waiting: Dict[Tuple[str, str, int], List[Any]]

    @classmethod
    def of(cls, profile: Profile, pending: Sequence[EntryKey], out_dir: Path, writer: _ResultsWriter,
           log: Log) -> "_Schedule":
        from vilc_tasks.bench.executors import ENTRY, MODEL, Job

        trace_seed = min(profile.seeds)
        models, ready, waiting = [], [], {}
        for agent, task, seed in pending:
            missing = backend_has_task(*split_entry_task(task))
            if missing is not None:  # a task the backend lacks: recorded at once, nothing to run
                writer.record(_status_record("not_applicable", agent, task, seed, profile, reason=missing))
                continue
            job = Job(ENTRY, agent, task, seed, profile, str(out_dir), cpus=profile.cpus(agent),
                      record_trace=seed == trace_seed)
            learner = profile.finetune[agent].source if agent in profile.finetune else agent
            backend = split_entry_task(task)[1]
            if learner not in profile.transfer_agents or model_ready(learner, seed, profile, out_dir / MODEL_DIR,
                                                                      backend):
                ready.append(job)
                continue
            source = entry_task(profile.transfer_source, backend)
            key = (learner, source, seed)
            if key not in waiting:  # each missing model is learnt once
                waiting[key] = []
                models.append(Job(MODEL, learner, source, seed, profile, str(out_dir), cpus=profile.cpus(learner)))
            waiting[key].append(job)
        if models:
            log(f"learning {len(models)} transfer model(s) first: " + ", ".join(f"{m.agent} seed {m.seed}"
                                                                              for m in models))
        return cls(models + ready, waiting)


def _drive(executor: Any, plan: _Schedule, writer: _ResultsWriter, profile: Profile, *, fail_fast: bool,
           progress: bool, bar: Any, log: Log, on_submit: Optional[Callable[[Any, Any], None]]) -> None:
    """Submit jobs while the executor has CPUs free, record what comes back, start a crashed
    job again up to the executor's retries, release the entries waiting for a learnt model."""
    from vilc_tasks.bench.executors import MODEL, numba_cache_is_cold, warm_numba_cache

    todo = plan.todo
    if todo and executor.name != "inprocess" and numba_cache_is_cold():
        warm_numba_cache(profile, list(dict.fromkeys(j.task for j in todo)), log)
    running: Dict[Tuple[str, str, str, int], Any] = {}
    attempts: Dict[Tuple[str, str, str, int], int] = {}
    stop = False

    def finish(job: Any, record: Dict[str, Any]) -> None:
        nonlocal stop
        if job.kind != MODEL:
            writer.record(record, attempts.get(job.key, 1))
            stop = stop or (record["status"] == "error" and fail_fast)
            return
        dependents = plan.waiting.pop((job.agent, job.task, job.seed), [])
        if record["status"] == "ok":
            log(f"done    {job.label} | {record.get('wall_time_s', 0.0):.1f} s")
            todo.extend(dependents)
            return
        log(f"FAILED  {job.label} | {record.get('error', '')}")
        for dep in dependents:
            writer.record(_status_record(
                "error", dep.agent, dep.task, dep.seed, profile, stage="source_model",
                error=f"learning the transfer source model failed: {record.get('error', '')}",
                traceback=record.get("traceback")))
        stop = stop or fail_fast

    while (todo or running) and not (stop and not running):
        used = sum(j.cpus for j in running.values())
        while todo and not stop and (not running or used + todo[0].cpus <= executor.capacity):
            job = todo.pop(0)
            attempts[job.key] = attempts.get(job.key, 0) + 1
            running[job.key] = job
            used += job.cpus
            if progress:
                bar.set_postfix_str(job.label)
            executor.submit(job)
            if on_submit is not None:
                on_submit(executor, job)
        for outcome in executor.wait(timeout=1.0):
            job = outcome.job
            running.pop(job.key, None)
            if outcome.crash is None:
                finish(job, outcome.record)
                continue
            tries = attempts[job.key]
            if tries <= executor.max_retries:
                writer.summary.retried += 1
                log(f"retry   {job.label}: {outcome.crash}; starting it again "
                    f"(attempt {tries + 1} of {executor.max_retries + 1})")
                todo.insert(0, job)
                continue
            finish(job, _status_record(
                "error", job.agent, job.task, job.seed, profile, stage="worker",
                error=f"the worker running it died {tries} time(s), last: {outcome.crash}",
                executor=executor.name))
    if stop:
        log(f"stopped at the first failed entry (fail_fast); {len(todo)} not started")
