"""Benchmark profiles: which agents x tasks x seeds to run, with what budgets, and their registry.

A profile is a frozen dataclass; the CLI's ``--tasks/--agents/--seeds/...`` flags derive a new
one with :meth:`Profile.with_overrides`. The built-in profiles are not defined here: every
installed distribution adds profiles (and groups of them) by declaring an entry point in the
group ``vilc_tasks.profiles`` that names a :class:`Catalog`; vilc-tasks declares its own (the
study's: :mod:`vilc_tasks.study.profiles`) the same way in ``pyproject.toml``::

    [project.entry-points."vilc_tasks.profiles"]
    my_study = "my_package.profiles:CATALOG"

:data:`PROFILES` and :data:`GROUPS` read the catalogs on first use. A group runs its profiles
one after another, each into its own subfolder of the output folder (``leaderboard/<group>/``
by default).
"""
from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

from vilc_tasks.agents.registry import agents_where
from vilc_tasks.envs import BACKENDS
from vilc_tasks.errors import UnknownNameError

ENTRY_POINT_GROUP = "vilc_tasks.profiles"


@dataclass(frozen=True)
class ReportExtras:
    """What a profile's reports add to the generic leaderboard (a study's own tables).

    Attributes:
        sections: functions of the task summaries (task id -> rows of
            :class:`~vilc_tasks.bench.summary.AgentSummary`) returning Markdown lines: tables
            printed after the headroom table of the leaderboard and of a README block.
        plot_references: a function of the task summaries returning task -> {label: return}:
            the dashed reference returns of the learning-curve plots (None: none).
        group_sections: functions of every current record of a group's members returning
            Markdown lines, appended to the group's README and its README block (once per
            group, however many members name them).
    """

    sections: Tuple[Callable[[Mapping[str, Sequence[Any]]], List[str]], ...] = ()
    plot_references: Optional[Callable[[Mapping[str, Sequence[Any]]], Dict[str, Dict[str, float]]]] = None
    group_sections: Tuple[Callable[[Sequence[Mapping[str, Any]]], List[str]], ...] = ()


@dataclass(frozen=True)
class Variant:
    """A registered agent run under its own label, e.g. with gains chosen at every step.

    Attributes:
        agent: the registered agent name (``make_agent``).
        options: options passed to ``make_agent``, over the profile's ``agent_kwargs`` of ``agent``.
        env_kwargs: ``gym.make`` kwargs over the profile's ``env_kwargs`` of each task (e.g. an
            env that accepts gains at every step for a state-feedback policy).
    """

    agent: str
    options: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FineTune:
    """A transfer agent's learnt file trained further on each task.

    The entry starts from the file of the transfer agent ``source`` (learnt on the profile's
    ``transfer_source``), trains on the entry's task in chunks of ``eval_every`` env steps up
    to ``budget``, and after each chunk evaluates on the first ``curve_episodes`` evaluation
    seeds of the entry (the seeds every agent is evaluated on), so that the report reads the
    samples it needs to reach another agent's evaluated return off evaluation returns.

    Attributes:
        source: label of a transfer agent of the profile (its options and wrapper carry over).
        budget: fine-tuning env steps per (task, seed).
        eval_every: env steps between two evaluations (> 0).
        curve_episodes: evaluation episodes per point of the curve (>= 1).
    """

    source: str
    budget: int
    eval_every: int
    curve_episodes: int = 5


@dataclass(frozen=True)
class Profile:
    """One leaderboard configuration.

    Attributes:
        name: profile name; also the default output folder ``results/<name>/``.
        description: one line shown by ``vilc-bench --list``.
        tasks: gymnasium ids of the tasks.
        agents: registered agent names.
        seeds: training seeds; each (agent, task, seed) is one independent run.
        eval_episodes: evaluation episodes per (agent, task, seed).
        train_budget: training sample budget per (agent, task, seed), in env steps.
        env_kwargs: task id -> extra ``gym.make`` kwargs (e.g. ``alpha_R``, ``horizon``).
        agent_kwargs: agent name -> options passed to ``make_agent``.
        max_episode_steps: safety cap on an evaluation episode's length (env steps),
            against an env whose episode never ends.
        eval_seed_offset: evaluation episode i of seed s resets the env with seed
            ``eval_seed_offset + 1000 * s + i``: the same conditions for every agent,
            and apart from the training seeds.
        agent_budgets: agent name -> its training budget (env steps), replacing
            ``train_budget`` for that agent.
        transfer_source: task id on which the ``transfer_agents`` learn, once per seed;
            the learnt file is then reused on every task of the profile with no retraining
            (one model for all tasks).
        transfer_agents: agents trained on ``transfer_source`` only; their classes must
            declare ``transfers`` (:meth:`~vilc_tasks.agents.base.Agent.from_model`).
        transfer_env_kwargs: ``gym.make`` kwargs of the source env (e.g. its training mode).
        agent_tasks: agent name -> the only tasks it runs on (e.g. the tasks a slow learner is
            studied on); agents not listed run on every task.
        backends: simulator backends every entry runs on ("robosuite", "maniskill"); with
            several, the report adds a parity table of each metric side by side.
        checkpoints: learning agents that can (their class declares ``checkpoints``) write
            training checkpoints under ``<out>/checkpoints/`` and an
            interrupted entry (or transfer model) resumes from its checkpoint; it is deleted
            once the entry is recorded (the transfer model written).
        agent_cpus: agent name -> CPUs each of its entries asks for (default 1); torch and
            BLAS run that many threads inside the entry under every executor, so a record does
            not depend on where it ran.
        variants: label -> :class:`Variant`: a label in ``agents`` that runs a registered agent
            with other options or env kwargs (its records carry the label).
        common_agents: labels whose entries (and transfer source) see every stiffness task
            through :class:`~vilc_tasks.wrappers.CommonStiffness` (3-axis action, one shared
            observation), so that one learnt policy or model runs on every task.
        source_env_kwargs: transfer agent -> the ``gym.make`` kwargs of its source env, replacing
            ``transfer_env_kwargs`` (e.g. one agent learns on the task itself, another on its training mode).
        finetune: label -> :class:`FineTune`: labels in ``agents`` that fine-tune a transfer
            agent's learnt file on each task other than the transfer source.
        agent_eval_episodes: label -> evaluation episodes of its entries, the first of
            ``eval_episodes`` (e.g. the oracle, which optimises each episode in hindsight at
            the cost of many replays; at most ``eval_episodes``); the reports pair every agent
            with it on those.
        report: what the profile's reports add to the generic leaderboard (a study's own
            tables and claims: :class:`ReportExtras`); None adds nothing. Records do not depend
            on it.
    """

    name: str
    description: str
    tasks: Tuple[str, ...]
    agents: Tuple[str, ...]
    seeds: Tuple[int, ...]
    eval_episodes: int
    train_budget: int
    env_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    agent_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    max_episode_steps: int = 10_000
    eval_seed_offset: int = 1_000_000
    agent_budgets: Mapping[str, int] = field(default_factory=dict)
    transfer_source: Optional[str] = None
    transfer_agents: Tuple[str, ...] = ()
    transfer_env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    agent_tasks: Mapping[str, Tuple[str, ...]] = field(default_factory=dict)
    backends: Tuple[str, ...] = ("robosuite",)
    checkpoints: bool = False
    agent_cpus: Mapping[str, int] = field(default_factory=dict)
    variants: Mapping[str, Variant] = field(default_factory=dict)
    common_agents: Tuple[str, ...] = ()
    source_env_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    finetune: Mapping[str, FineTune] = field(default_factory=dict)
    agent_eval_episodes: Mapping[str, int] = field(default_factory=dict)
    report: Optional[ReportExtras] = None

    def __post_init__(self) -> None:
        problems = []
        for attr in ("tasks", "agents", "seeds", "backends"):
            values = tuple(getattr(self, attr))
            object.__setattr__(self, attr, values)
            if not values:
                problems.append(f"{attr} is empty")
            if len(set(values)) != len(values):
                problems.append(f"{attr} has duplicates: {list(values)}")
        if not all(isinstance(s, int) and s >= 0 for s in self.seeds):
            problems.append(f"seeds must be non-negative integers, got {list(self.seeds)}")
        elif any(s >= 1000 for s in self.seeds):
            problems.append("seeds must be below 1000 (evaluation seeds are spaced 1000 apart)")
        if self.eval_episodes < 1 or self.eval_episodes > 1000:
            problems.append(f"eval_episodes must be in [1, 1000], got {self.eval_episodes}")
        if self.train_budget < 0:
            problems.append(f"train_budget must be >= 0 env steps, got {self.train_budget}")
        object.__setattr__(self, "transfer_agents", tuple(self.transfer_agents))
        bad_budgets = {a: b for a, b in self.agent_budgets.items() if not (isinstance(b, int) and b >= 0)}
        if bad_budgets:
            problems.append(f"agent_budgets must be non-negative env steps, got {bad_budgets}")
        if self.transfer_agents and self.transfer_source is None:
            problems.append(f"transfer_agents {list(self.transfer_agents)} need a transfer_source task")
        bad_backends = [b for b in self.backends if b not in BACKENDS]
        if bad_backends:
            problems.append(f"unknown backend(s) {bad_backends}; valid backends are {list(BACKENDS)}")
        bad_cpus = {a: c for a, c in self.agent_cpus.items()
                    if isinstance(c, bool) or not isinstance(c, int) or c < 1}
        if bad_cpus:
            problems.append(f"agent_cpus must be whole numbers >= 1, got {bad_cpus}")
        bad_episodes = {a: n for a, n in self.agent_eval_episodes.items()
                        if isinstance(n, bool) or not isinstance(n, int) or n < 1}
        if bad_episodes:
            problems.append(f"agent_eval_episodes must be whole numbers >= 1 (at most eval_episodes of them run), "
                            f"got {bad_episodes}")
        if self.max_episode_steps < 1:
            problems.append(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")
        object.__setattr__(self, "common_agents", tuple(self.common_agents))
        problems += self._label_problems()
        if problems:
            raise ValueError(f"profile {self.name!r}: " + "; ".join(problems))

    def _label_problems(self) -> list:
        problems = []
        clash = sorted(set(self.variants) & set(self.finetune))
        if clash:
            problems.append(f"labels {clash} are both a variant and a fine-tuning")
        for label, variant in self.variants.items():
            if not isinstance(variant, Variant):
                problems.append(f"variants[{label!r}] must be a Variant, got {variant!r}")
        for label, tune in self.finetune.items():
            if not isinstance(tune, FineTune):
                problems.append(f"finetune[{label!r}] must be a FineTune, got {tune!r}")
                continue
            if tune.source not in self.transfer_agents:
                problems.append(f"finetune[{label!r}] starts from {tune.source!r}, which is not a transfer agent "
                                f"(transfer_agents: {list(self.transfer_agents)})")
            if not (isinstance(tune.budget, int) and isinstance(tune.eval_every, int) and tune.budget >= 1
                    and 1 <= tune.eval_every <= tune.budget):
                problems.append(f"finetune[{label!r}]: budget must be >= 1 and eval_every in [1, budget] env steps, "
                                f"got {tune.budget} and {tune.eval_every}")
            if not (isinstance(tune.curve_episodes, int) and 1 <= tune.curve_episodes <= self.eval_episodes):
                problems.append(f"finetune[{label!r}]: curve_episodes must be in [1, eval_episodes="
                                f"{self.eval_episodes}], got {tune.curve_episodes}")
        unknown = sorted(set(self.source_env_kwargs) - set(self.transfer_agents))
        if unknown:
            problems.append(f"source_env_kwargs for {unknown}, which are not transfer agents")
        return problems

    # -- what a label runs ------------------------------------------------------
    def agent_of(self, label: str) -> str:
        """The registered agent a label of ``agents`` runs (itself unless a variant or fine-tuning)."""
        if label in self.finetune:
            return self.agent_of(self.finetune[label].source)
        if label in self.variants:
            return self.variants[label].agent
        return label

    def options(self, label: str) -> Dict[str, Any]:
        """``make_agent`` options of a label: the agent's ``agent_kwargs``, then the variant's
        options, then ``agent_kwargs`` of the label itself (a fine-tuning: its source's)."""
        if label in self.finetune:
            return self.options(self.finetune[label].source)
        base = self.agent_of(label)
        out = dict(self.agent_kwargs.get(base, {}))
        if label in self.variants:
            out.update(self.variants[label].options)
        if label != base:
            out.update(self.agent_kwargs.get(label, {}))
        return out

    def task_kwargs(self, label: str, task_id: str) -> Dict[str, Any]:
        """``gym.make`` kwargs of ``task_id`` for the entries of ``label``."""
        out = dict(self.env_kwargs.get(task_id, {}))
        if label in self.variants:
            out.update(self.variants[label].env_kwargs)
        return out

    def common(self, label: str) -> bool:
        """Whether ``label``'s entries see their tasks through CommonStiffness."""
        if label in self.finetune:
            return self.common(self.finetune[label].source)
        return label in self.common_agents

    def source_kwargs(self, label: str) -> Dict[str, Any]:
        """``gym.make`` kwargs of the transfer source env of the transfer agent ``label``."""
        if label in self.source_env_kwargs:
            return dict(self.source_env_kwargs[label])
        return dict(self.transfer_env_kwargs)

    def with_overrides(
        self,
        *,
        tasks: Optional[Sequence[str]] = None,
        agents: Optional[Sequence[str]] = None,
        seeds: Optional[Sequence[int]] = None,
        eval_episodes: Optional[int] = None,
        train_budget: Optional[int] = None,
        backends: Optional[Sequence[str]] = None,
        planner_cpus: Optional[int] = None,
    ) -> "Profile":
        """A copy with the given fields replaced (``None`` keeps the profile's value); a
        ``train_budget`` replaces the per-agent budgets too; ``planner_cpus`` sets the CPUs of
        entry of every planner agent (its class declares ``planner``) and its labels."""
        changes: Dict[str, Any] = {
            "tasks": None if tasks is None else tuple(tasks),
            "agents": None if agents is None else tuple(agents),
            "seeds": None if seeds is None else tuple(int(s) for s in seeds),
            "eval_episodes": eval_episodes,
            "train_budget": train_budget,
            "backends": None if backends is None else tuple(backends),
        }
        if train_budget is not None:
            changes["agent_budgets"] = {}
        if planner_cpus is not None:
            changes["agent_cpus"] = {**self.agent_cpus, **{a: int(planner_cpus) for a in agents_where("planner")}}
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def runs(self, agent: str, task: str) -> bool:
        """Whether ``agent`` runs on ``task`` (see ``agent_tasks``; a fine-tuning runs on
        every task but the transfer source)."""
        if agent in self.finetune and task == self.transfer_source:
            return False
        return agent not in self.agent_tasks or task in self.agent_tasks[agent]

    def budget(self, agent: str) -> int:
        """Training budget of ``agent`` on each (task, seed) - or, for a transfer agent, on the
        transfer source once per seed; a fine-tuning's budget per task. It counts env steps,
        or episodes for an agent whose options say so (its ``budget_unit``)."""
        if agent in self.finetune:
            return int(self.finetune[agent].budget)
        return int(self.agent_budgets.get(agent, self.train_budget))

    def cpus(self, agent: str) -> int:
        """CPUs each entry of ``agent`` asks for (its torch / BLAS threads)."""
        return int(self.agent_cpus.get(agent, self.agent_cpus.get(self.agent_of(agent), 1)))

    def eval_seeds(self, seed: int, label: Optional[str] = None) -> Tuple[int, ...]:
        """Env reset seeds of the evaluation episodes of training seed ``seed`` (of ``label``'s
        entries: the first ``agent_eval_episodes[label]`` where it has a number)."""
        episodes = min(self.eval_episodes, self.agent_eval_episodes.get(label, self.eval_episodes))
        return tuple(self.eval_seed_offset + 1000 * seed + i for i in range(episodes))

    @property
    def n_entries(self) -> int:
        """Number of (agent, task, seed) entries, applicable or not."""
        return len(self.tasks) * len(self.agents) * len(self.seeds)


@dataclass(frozen=True)
class Catalog:
    """Profiles and groups one distribution adds (an entry point of :data:`ENTRY_POINT_GROUP`).

    Attributes:
        profiles: name -> profile (its ``name``), in the order ``vilc-bench --list`` shows them.
        groups: group name -> the names of its member profiles, run in that order.
    """

    profiles: Mapping[str, Profile]
    groups: Mapping[str, Tuple[str, ...]] = field(default_factory=dict)


_registry: Optional[Tuple[Dict[str, Profile], Dict[str, Tuple[str, ...]]]] = None


def _catalogs() -> Tuple[Dict[str, Profile], Dict[str, Tuple[str, ...]]]:
    """Every installed catalog's profiles and groups (read once; a broken entry point is warned
    about and skipped, a name two catalogs give keeps the first)."""
    global _registry
    if _registry is None:
        profiles: Dict[str, Profile] = {}
        groups: Dict[str, Tuple[str, ...]] = {}
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            try:
                catalog = ep.load()
                if not isinstance(catalog, Catalog):
                    raise TypeError(f"{ep.value} is a {type(catalog).__name__}, not a Catalog")
            except Exception as exc:  # an installed package's bug must not take the other profiles down
                warnings.warn(f"entry point {ep.name} = {ep.value!r} failed to load: {type(exc).__name__}: {exc}",
                              RuntimeWarning, stacklevel=3)
                continue
            for kind, mine, theirs in (("profile", profiles, catalog.profiles), ("group", groups, catalog.groups)):
                for name, value in theirs.items():
                    if name in mine:
                        warnings.warn(f"{ep.name} gives the {kind} {name!r} again: keeping the first",
                                      RuntimeWarning, stacklevel=3)
                        continue
                    mine[name] = value if kind == "profile" else tuple(value)
        _registry = profiles, groups
    return _registry


class _View(Mapping):
    """A read-only view of one part of the registry, read on first use."""

    def __init__(self, part: int) -> None:
        self._part = part

    def __getitem__(self, name: str) -> Any:
        return _catalogs()[self._part][name]

    def __iter__(self) -> Iterator[str]:
        return iter(_catalogs()[self._part])

    def __len__(self) -> int:
        return len(_catalogs()[self._part])

    def __repr__(self) -> str:
        return f"{dict(self)!r}"


#: name -> profile, of every installed catalog
PROFILES: Mapping[str, Profile] = _View(0)
#: group name -> the names of its member profiles
GROUPS: Mapping[str, Tuple[str, ...]] = _View(1)


def profile_names() -> Tuple[str, ...]:
    """Names of the installed profiles."""
    return tuple(PROFILES)


def get_profile(name: str) -> Profile:
    """The installed profile ``name``.

    Raises:
        UnknownNameError: (a KeyError and ValueError) listing the valid profiles.
    """
    try:
        return PROFILES[name]
    except KeyError:
        raise UnknownNameError(
            f"unknown profile {name!r}; valid profiles are: {', '.join(PROFILES)}"
        ) from None


__all__ = ["ENTRY_POINT_GROUP", "GROUPS", "PROFILES", "Catalog", "FineTune", "Profile", "ReportExtras", "Variant",
           "get_profile", "profile_names"]
