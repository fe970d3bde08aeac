"""A profile resolved into plans: what each label runs and what each entry is made with.

:func:`validate_profile` checks a profile before anything runs (task names, agents, their
options and what the profile asks of their classes). :func:`agent_plan` then resolves a label
once into an :class:`AgentPlan` (the registered agent, its options, budget, CPUs, wrapper, and
the transfer source or fine-tuning it starts from), :func:`entry_plan` one (label, task, seed)
entry into an :class:`EntryPlan` (its env's keyword arguments, evaluation seeds and the
protocol its record must carry), and :func:`model_plan` a transfer agent's learning on the
transfer source into a :class:`ModelPlan`. The plans are frozen and picklable: they are what an
executor's worker runs.

Within :func:`tensorboard_logs` (``vilc-bench --tensorboard DIR``) the entry plans made also
carry the folder of their TensorBoard logs, and within :func:`videos` (``vilc-bench --video
DIR``) the folder of the video of their first evaluation episode; neither is part of a protocol.
"""
from __future__ import annotations

import dataclasses
import os
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

from vilc_tasks.agents.registry import agent_class, make_agent
from vilc_tasks.bench.profiles import FineTune, Profile
from vilc_tasks.bench.tasks import entry_task, resolve_task_id, split_entry_task
from vilc_tasks.checks import jsonable
from vilc_tasks.errors import UnknownNameError
from vilc_tasks.forwarding import Forwarded

EntryKey = Tuple[str, str, int]

#: the folder below which the entry plans made now put their TensorBoard logs (tensorboard_logs)
_TENSORBOARD: ContextVar[Optional[str]] = ContextVar("vilc_bench_tensorboard", default=None)


#: the folder below which the entry plans made now write a video of their first evaluation episode (videos)
_VIDEOS: ContextVar[Optional[str]] = ContextVar("vilc_bench_videos", default=None)


@contextmanager
def _folder_set(var: ContextVar, folder: Optional[Union[str, os.PathLike]]) -> Iterator[None]:
    token = var.set(None if folder is None else os.fspath(Path(folder).resolve()))
    try:
        yield
    finally:
        var.reset(token)


@contextmanager
def videos(folder: Optional[Union[str, os.PathLike]]) -> Iterator[None]:
    """Within the block, every entry plan made (:func:`entry_plan`) carries ``folder`` (made
    absolute, :attr:`EntryPlan.video`): the entry then writes its first evaluation episode,
    replayed with the trained agent on the simulator's renderer, as
    ``<folder>/<profile>/<label>-<task>-seed<seed>.mp4``. None: no videos. Part of no protocol."""
    with _folder_set(_VIDEOS, folder):
        yield


@contextmanager
def tensorboard_logs(folder: Optional[Union[str, os.PathLike]]) -> Iterator[None]:
    """Within the block, every entry plan made (:func:`entry_plan`) carries ``folder`` (made
    absolute) as the top of its TensorBoard logs (:attr:`EntryPlan.tensorboard`): a learning
    agent's entry then trains with ``tensorboard_log`` at
    ``<folder>/<profile>/<label>-<task>-seed<seed>``. None: no logs. The folder is part of no
    protocol, so the records are those of a run without it."""
    with _folder_set(_TENSORBOARD, folder):
        yield


def validate_profile(profile: Profile) -> Profile:
    """Resolve task names and check agent names and options before anything runs.

    Raises:
        UnknownNameError: for an unknown task or agent (listing the valid ones).
        ValueError: for an unknown agent option, a transfer agent whose class does not declare
            ``transfers``, or a fine-tuning of one that does not declare ``fine_tunes``.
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
        if not agent_class(profile.agent_of(name)).transfers:
            raise ValueError(f"transfer agent {name!r} cannot reuse a learnt file on other tasks: its class does "
                             "not declare transfers (from_model(path, **options))")
    for label, tune in profile.finetune.items():
        if not agent_class(profile.agent_of(tune.source)).fine_tunes:
            raise ValueError(f"fine-tuning {label!r} starts from {tune.source!r}, whose class does not declare "
                             "fine_tunes (continue_from(path, **options))")
    return dataclasses.replace(profile, tasks=tasks, env_kwargs=env_kwargs, transfer_source=source,
                               agent_tasks=agent_tasks)


def entry_keys(profile: Profile) -> List[EntryKey]:
    """Every (label, task, seed) entry of a validated profile, in run order (backend, task, label, seed)."""
    return [(a, entry_task(t, b), s) for b in profile.backends for t in profile.tasks for a in profile.agents
            for s in profile.seeds if profile.runs(a, t)]


@dataclass(frozen=True)
class SourcePlan:
    """How a transfer agent learns its file on the transfer source (once per seed and backend).

    Attributes:
        label: the transfer agent's label (its files are named after it).
        agent: the registered agent it runs.
        options: its ``make_agent`` options.
        budget: its training budget on the source (its ``budget_unit``).
        task: the transfer source's task id.
        env_kwargs: ``gym.make`` kwargs of the source env.
        common: whether it sees the source through CommonStiffness.
        cpus: CPUs its learning asks for.
        checkpoints: whether the profile keeps training checkpoints.
    """

    label: str
    agent: str
    options: Dict[str, Any]
    budget: int
    task: str
    env_kwargs: Dict[str, Any]
    common: bool
    cpus: int
    checkpoints: bool

    @property
    def protocol(self) -> Dict[str, Any]:
        """What the learnt file must have been learnt with to serve the profile: the agent's
        options and budget, the source task, its keyword arguments and the common wrapper."""
        return jsonable({"agent_kwargs": self.options, "budget": self.budget, "task": self.task,
                         "env_kwargs": self.env_kwargs, "common_stiffness": self.common})


@dataclass(frozen=True)
class AgentPlan:
    """What a label of a profile runs, resolved once.

    Attributes:
        label: the label (records carry it).
        agent: the registered agent it runs.
        options: its ``make_agent`` options.
        budget: its training budget (a fine-tuning's: its fine-tuning budget); a transferred
            agent trains nothing on its entries (:attr:`train_budget`).
        common: whether its entries see their tasks through CommonStiffness.
        cpus: CPUs each of its entries asks for.
        transferred: a transfer agent of the profile: learnt once on the transfer source.
        source: the learning on the transfer source whose file the label starts from (its own,
            or a fine-tuning's source's); None for a label trained on each task.
        finetune: the fine-tuning the label is (None if none).
    """

    label: str
    agent: str
    options: Dict[str, Any]
    budget: int
    common: bool
    cpus: int
    transferred: bool
    source: Optional[SourcePlan]
    finetune: Optional[FineTune]

    @property
    def train_budget(self) -> int:
        """Env steps (or episodes) its entries train: none for a transferred agent."""
        return self.budget if self.finetune is not None or self.source is None else 0


@dataclass(frozen=True)
class EntryPlan:
    """One (label, task, seed) entry of a profile, as its record will show it.

    Attributes:
        profile: the profile's name.
        agent: the label's :class:`AgentPlan`.
        task: the entry's task as recorded (``"<id>"`` or ``"<id>@<backend>"``).
        seed: training seed.
        env_kwargs: ``gym.make`` kwargs of the entry's env.
        eval_seeds: reset seeds of its evaluation episodes.
        curve_seeds: a fine-tuning's: the reset seeds of every point of its curve.
        max_episode_steps: cap on an evaluation episode (env steps).
        checkpoints: whether the profile keeps training checkpoints.
        record_trace: record the per-step trace of the first evaluation episode.
        tensorboard: the folder below which its training writes TensorBoard logs (absolute;
            :func:`tensorboard_logs`), or None; part of no protocol.
        video: the folder below which it writes a video of its first evaluation episode
            (absolute; :func:`videos`), or None; part of no protocol.
    """

    profile: str
    agent: AgentPlan
    task: str
    seed: int
    env_kwargs: Dict[str, Any]
    eval_seeds: Tuple[int, ...]
    curve_seeds: Tuple[int, ...]
    max_episode_steps: int
    checkpoints: bool
    record_trace: bool = False
    tensorboard: Optional[str] = None
    video: Optional[str] = None

    label = Forwarded("agent", "The agent's label.")
    cpus = Forwarded("agent", "CPUs the entry asks for.")

    @property
    def task_id(self) -> str:
        return split_entry_task(self.task)[0]

    @property
    def backend(self) -> str:
        return split_entry_task(self.task)[1]

    @property
    def key(self) -> EntryKey:
        """(label, task, seed): the entry's key in the results."""
        return self.label, self.task, self.seed

    @property
    def protocol(self) -> Dict[str, Any]:
        """What the record of the entry must have been made with to stand for it: its budget, the
        agent's options, the env's keyword arguments, the evaluation reset seeds, for a
        transferred or fine-tuned agent the source's options, budget and task, and for a
        fine-tuning its evaluation grid. A record made otherwise (the profile changed since) is
        run again on resume (:func:`~vilc_tasks.bench.records.record_matches`)."""
        a = self.agent
        out: Dict[str, Any] = {"budget": a.train_budget, "agent_kwargs": a.options, "env_kwargs": self.env_kwargs,
                               "eval_seeds": list(self.eval_seeds)}
        if a.source is not None:
            out["source"] = {"agent_kwargs": a.source.options, "budget": a.source.budget, "task": a.source.task}
        if a.finetune is not None:
            out["finetune"] = {"eval_every": a.finetune.eval_every, "curve_episodes": a.finetune.curve_episodes}
        return jsonable(out)


@dataclass(frozen=True)
class ModelPlan:
    """A transfer agent's learning on the transfer source of one backend, for one seed; with the
    folder below which it writes TensorBoard logs (:func:`tensorboard_logs`), or None."""

    profile: str
    source: SourcePlan
    backend: str
    seed: int
    tensorboard: Optional[str] = None

    label = Forwarded("source", "The transfer agent's label.")
    cpus = Forwarded("source", "CPUs the source learning asks for.")
    key = EntryPlan.key

    @property
    def task(self) -> str:
        """The transfer source on this backend, as recorded (``"<id>"`` or ``"<id>@<backend>"``)."""
        return entry_task(self.source.task, self.backend)


def source_plan(profile: Profile, label: str) -> SourcePlan:
    """How the transfer agent ``label`` learns on ``profile``'s transfer source."""
    return SourcePlan(label, profile.agent_of(label), profile.options(label), profile.budget(label),
                      str(profile.transfer_source), profile.source_kwargs(label), profile.common(label),
                      profile.cpus(label), profile.checkpoints)


def agent_plan(profile: Profile, label: str) -> AgentPlan:
    """What ``label`` runs in ``profile``."""
    tune = profile.finetune.get(label)
    learner = tune.source if tune is not None else label
    source = source_plan(profile, learner) if learner in profile.transfer_agents else None
    return AgentPlan(label, profile.agent_of(label), profile.options(label), profile.budget(label),
                     profile.common(label), profile.cpus(label), label in profile.transfer_agents, source, tune)


def entry_plan(profile: Profile, label: str, task: str, seed: int, *, record_trace: bool = False,
               agent: Optional[AgentPlan] = None) -> EntryPlan:
    """The entry (``label``, ``task``, ``seed``) of ``profile`` (``agent``: the label's plan, if
    resolved already); ``task`` as recorded (:func:`~vilc_tasks.bench.tasks.entry_task`); with the
    folder of :func:`tensorboard_logs`, if one is set."""
    agent = agent if agent is not None else agent_plan(profile, label)
    tune = agent.finetune
    curve = profile.eval_seeds(seed)[: tune.curve_episodes] if tune is not None else ()
    return EntryPlan(profile.name, agent, task, int(seed), profile.task_kwargs(label, split_entry_task(task)[0]),
                     profile.eval_seeds(seed, label), tuple(curve), profile.max_episode_steps, profile.checkpoints,
                     record_trace, _TENSORBOARD.get(), _VIDEOS.get())


def model_plan(profile: Profile, source: SourcePlan, seed: int, backend: str) -> ModelPlan:
    """The learning of ``source``'s file for ``seed`` on ``backend`` (with the folder of
    :func:`tensorboard_logs`, if one is set)."""
    return ModelPlan(profile.name, source, backend, int(seed), _TENSORBOARD.get())


__all__ = ["AgentPlan", "EntryKey", "EntryPlan", "ModelPlan", "SourcePlan", "agent_plan", "entry_keys", "entry_plan",
           "model_plan", "source_plan", "tensorboard_logs", "validate_profile", "videos"]
