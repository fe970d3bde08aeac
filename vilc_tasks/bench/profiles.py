"""Benchmark profiles: which agents x tasks x seeds to run, with what budgets.

A profile is a frozen dataclass; the CLI's ``--tasks/--agents/--seeds/...``
flags derive a new one with :meth:`Profile.with_overrides`. A group (:data:`GROUPS`)
runs several profiles, each into its own folder: ``reference`` and ``thesis`` hold the
thesis's three experiments (ch. 9, 10, 11) at budgets these machines carry and at the
thesis's own.

"quick" is the smoke run of ``make demo``: every registered task x the four baselines and
``tuned`` (a small search), SAC, PILCO and MPVIC at budgets of a few hundred steps (each applicable where it
applies), DEVILC on FallingObject and Push, 2 seeds x 3 evaluation episodes.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

from vilc_tasks.agents.base import UnknownNameError
from vilc_tasks.agents.mpvic import PRESETS as PLANNER_PRESETS
from vilc_tasks.envs import BACKENDS, registered_task_ids

#: every registered task (each task and controller variant registers itself with its spec)
BASELINE_TASKS: Tuple[str, ...] = registered_task_ids()
BASELINE_AGENTS: Tuple[str, ...] = ("compliant", "stiff", "force_scheduled", "adaptive")
#: learning agents of the quick profile, with budgets (env steps) and settings sized for minutes
QUICK_LEARNERS: Tuple[str, ...] = ("sac", "pilco", "mpvic", "devilc")
QUICK_BUDGETS: Dict[str, int] = {"sac": 300, "pilco": 300, "mpvic": 300, "devilc": 150}
QUICK_AGENT_KWARGS: Dict[str, Dict[str, Any]] = {
    "sac": {"learning_starts": 100, "eval_freq": 0},
    "pilco": {"lbfgs_iterations": 15, "gp_iterations": 50, "max_points": 150},
    "mpvic": {"preset": "fast"},
    "pets": {"iterations": 5, "population": 100, "elites": 20, "particles": 5},
    "devilc": {"cma_max_iter": 30, "search_evals": 1500},
    # the reference constant from a small search: 7 candidates x 1 training episode
    "tuned": {"grid": 5, "refine": 2, "refine_axis": 0, "search_episodes": 1},
}
#: DEVILC runs on its thesis tasks (ch. 10: falling object, push)
DEVILC_TASKS = {"devilc": ("vilc/FallingObject-v0", "vilc/Push-v0")}
#: MPVIC learns its impedance model once per seed on CartesianCompliance's training mode
#: (thesis Alg. 6: a new random push and goal offset at every control step) and is reused on
#: every task; its model pairs each transition with the push and goal that acted during it
#: (those the observation ending the step senses)
TRANSFER = dict(transfer_source="vilc/CartesianCompliance-v0", transfer_agents=("mpvic",),
                transfer_env_kwargs={"force_profile": "train"})
TRANSFER_TASKS: Tuple[str, ...] = ("vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0")
#: the thesis's budgets (ch. 11 prose: SAC 500 000, PETS / MPVIC 100 000 steps; ch. 9: PILCO
#: a handful of episodes; ch. 10: DEVILC about 12 episodes of FallingObject)
#: agents that plan with CEM-MPC at every step: their entries may ask for more than one CPU
#: (``Profile.agent_cpus``, the CLI's ``--planner-cpus``); every other agent takes one
PLANNERS: Tuple[str, ...] = ("pets", "mpvic")
THESIS_BUDGETS: Dict[str, int] = {"sac": 500_000, "pets": 100_000, "mpvic": 100_000, "pilco": 750, "devilc": 360}


@dataclass(frozen=True)
class Variant:
    """A registered agent run under its own label, e.g. PILCO with state-feedback gains.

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
    """A transfer agent's learnt file trained further on each task (thesis Table 11.2).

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
            (thesis ch. 11: one impedance model for all tasks).
        transfer_agents: agents trained on ``transfer_source`` only; they must offer
            ``from_model(path, **options)``.
        transfer_env_kwargs: ``gym.make`` kwargs of the source env (e.g. its training mode).
        agent_tasks: agent name -> the only tasks it runs on (e.g. the thesis's tasks of a slow
            learner); agents not listed run on every task.
        backends: simulator backends every entry runs on ("robosuite", "maniskill"); with
            several, the report adds a parity table of each metric side by side.
        checkpoints: learning agents that can (their config has a ``checkpoint`` field: SAC,
            PETS, MPVIC) write training checkpoints under ``<out>/checkpoints/`` and an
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
            ``transfer_env_kwargs`` (e.g. SAC learns on the task itself, MPVIC on its training mode).
        finetune: label -> :class:`FineTune`: labels in ``agents`` that fine-tune a transfer
            agent's learnt file on each task other than the transfer source.
        agent_eval_episodes: label -> evaluation episodes of its entries, the first of
            ``eval_episodes`` (e.g. the oracle, which optimises each episode in hindsight at
            the cost of many replays; at most ``eval_episodes``); the reports pair every agent
            with it on those.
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
        every :data:`PLANNERS` entry."""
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
            changes["agent_cpus"] = {**self.agent_cpus, **{a: int(planner_cpus) for a in PLANNERS}}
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
        or episodes for an agent whose options say ``budget_unit="episodes"``."""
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


PROFILES: Dict[str, Profile] = {
    "quick": Profile(
        name="quick",
        description="smoke leaderboard: every task x (4 baselines, tuned + SAC, PILCO, MPVIC at a few hundred steps; DEVILC "
                    "on FallingObject and Push) x 2 seeds x 3 episodes",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS + ("tuned",) + QUICK_LEARNERS,
        seeds=(0, 1),
        eval_episodes=3,
        train_budget=2_000,
        agent_budgets=QUICK_BUDGETS,
        agent_kwargs=QUICK_AGENT_KWARGS,
        agent_tasks=DEVILC_TASKS,
        **TRANSFER,
    ),
    "transfer": Profile(
        name="transfer",
        description="thesis table 11.2 in small: MPVIC learnt on CartesianCompliance (300 steps) vs PETS and SAC "
                    "trained on each task (1000 steps), 2 seeds x 3 episodes",
        tasks=TRANSFER_TASKS,
        agents=("stiff", "force_scheduled", "mpvic", "pets", "sac"),
        seeds=(0, 1),
        eval_episodes=3,
        train_budget=1_000,
        agent_budgets={"mpvic": 300},
        # SAC evaluates during training so that the report can read off the samples it needs
        agent_kwargs={**QUICK_AGENT_KWARGS, "sac": {"learning_starts": 100, "eval_freq": 200, "n_eval_episodes": 2}},
        **TRANSFER,
    ),
    "parity": Profile(
        name="parity",
        description="cross-simulator parity: every task x the fixed-stiffness and adaptive baselines on robosuite "
                    "and ManiSkill, 1 seed x 2 episodes, each metric side by side",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS,
        seeds=(0,),
        eval_episodes=2,
        train_budget=0,
        backends=("robosuite", "maniskill"),
    ),
    "full": Profile(
        name="full",
        description="reported leaderboard: 8 task variants x 4 baselines x 5 seeds x 20 episodes (thesis: 20 trials)",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS,
        seeds=(0, 1, 2, 3, 4),
        eval_episodes=20,
        # The thesis's PETS / MPVIC budget (ch. 11); the baselines use none of it.
        train_budget=100_000,
    ),
}


# -- the thesis's three experiments (ch. 9, 10, 11), as profile groups ------------------
CH9_TASKS: Tuple[str, ...] = ("vilc/SweepForceTracking-v0", "vilc/SweepForceTracking-HFMC-v0")
CH10_TASKS: Tuple[str, ...] = ("vilc/FallingObject-v0", "vilc/Push-v0", "vilc/WaterFilling-v0",
                               "vilc/WaterPouring-v0")
#: ch. 11's tasks: a = CartesianCompliance (evaluation pushes), b = FallingObject in its ch. 11
#: form (four objects, one every 2 s), c = Push; DrawerOpening joins as d
CH11_TASKS: Tuple[str, ...] = ("vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0",
                               "vilc/DrawerOpening-v0")
CH11_ENV: Dict[str, Dict[str, Any]] = {"vilc/FallingObject-v0": {"variant": "sequence"}}
#: ch. 10's Push draws its cube's mass from U(0.5, 1.0) kg (ch. 11's, the task's default: U(0.5, 3.0))
CH10_ENV: Dict[str, Dict[str, Any]] = {"vilc/Push-v0": {"mass_range": (0.5, 1.0)}}
FIXED_BASELINES: Tuple[str, ...] = ("compliant", "stiff", "force_scheduled")
#: the two ends of every score of ch. 10 and 11: the constant tuned on training episodes (the
#: reference) and the privileged oracle, which optimises each of its evaluation episodes in
#: hindsight with ``ORACLE_REPLAYS`` replays, on the first ``ORACLE_EPISODES`` of every seed
BOUNDS: Tuple[str, ...] = ("tuned", "oracle")
ORACLE_EPISODES = 3
ORACLE_REPLAYS = 120
#: ch. 9: hand-set gains (the controller's own adaptive law) against PILCO's, held per episode
#: ("pilco") or chosen from the state at every step ("pilco-feedback"); 15 episodes, of which
#: PILCO's defaults make 2 random and 13 learnt (the thesis: 14 learning iterations)
CH9_VARIANTS = {"pilco-feedback": Variant("pilco", {"param_mode": "step"}, {"param_mode": "step"})}
#: ch. 9's phase 1 establishes contact (the tip starts on the surface, ``approach_gap=0``): from
#: the tasks' default 5 mm gap HFMC's force loop needs 0.38 s of free-space travel (VIC-force
#: 0.10 s), each sample scoring (3 N)^2, so its whole-episode force MSE is 0.82 N^2 there and
#: 0.23 N^2 from the surface (thesis 0.28; VIC-force 0.29 and 0.22, thesis 0.26)
CH9_ENV = {task: {"approach_gap": 0.0} for task in CH9_TASKS}
CH9_KWARGS = {"pilco": {"budget_unit": "episodes"}}
#: ch. 11: MPVIC's model learnt on task a's training mode (random pushes U(-20, 20) N and goal
#: offsets U(-10, 10) cm, redrawn every control step: see TRANSFER); SAC and PETS learnt on task a itself
#: through CommonStiffness, run on b-d with no retraining, then fine-tuned on each
CH11_TRANSFER = dict(
    transfer_source="vilc/CartesianCompliance-v0", transfer_agents=("mpvic", "sac", "pets"),
    transfer_env_kwargs=TRANSFER["transfer_env_kwargs"], common_agents=("sac", "pets"),
    source_env_kwargs={"sac": {}, "pets": {}},
)


def _chapters(prefix: str, budgets: Mapping[str, int], seeds9: Tuple[int, ...], seeds11: Tuple[int, ...],
              finetune: Mapping[str, FineTune], kwargs11: Mapping[str, Mapping[str, Any]], note: str) -> Dict[str, Profile]:
    """The three experiments' profiles ``<prefix>-ch9`` / ``-ch10`` / ``-ch11`` at ``budgets``."""
    return {
        f"{prefix}-ch9": Profile(
            name=f"{prefix}-ch9", description=f"ch. 9 force tracking: hand-set vs PILCO gains, VIC-force and HFMC, "
                                              f"{len(seeds9)} seeds x 20 trials ({note})",
            tasks=CH9_TASKS, agents=("adaptive", "pilco", "pilco-feedback"), seeds=seeds9, eval_episodes=20,
            train_budget=0, agent_budgets={"pilco": budgets["pilco"], "pilco-feedback": budgets["pilco"]},
            agent_kwargs=CH9_KWARGS, variants=CH9_VARIANTS, env_kwargs=CH9_ENV),
        f"{prefix}-ch10": Profile(
            name=f"{prefix}-ch10", description=f"ch. 10 DEVILC (10 learnt episodes) vs fixed stiffness on its four "
                                               f"tasks, {len(seeds9)} seeds x 20 trials ({note})",
            tasks=CH10_TASKS, agents=FIXED_BASELINES + BOUNDS + ("devilc",), seeds=seeds9, eval_episodes=20,
            env_kwargs=CH10_ENV,
            train_budget=0, agent_budgets={"devilc": budgets["devilc"]},
            agent_kwargs={"devilc": {"budget_unit": "episodes"}, "oracle": {"max_evals": ORACLE_REPLAYS}},
            agent_eval_episodes={"oracle": ORACLE_EPISODES}),
        f"{prefix}-ch11": Profile(
            name=f"{prefix}-ch11", description=f"ch. 11 MPVIC vs SAC and PETS on tasks a-d: performance, transfer "
                                               f"and fine-tuning, {len(seeds11)} seeds x 20 trials ({note})",
            tasks=CH11_TASKS, agents=FIXED_BASELINES + BOUNDS + ("mpvic", "sac", "pets") + tuple(finetune),
            seeds=seeds11, eval_episodes=20, train_budget=0, env_kwargs=CH11_ENV,
            agent_budgets={a: budgets[a] for a in ("mpvic", "sac", "pets")},
            agent_kwargs={**kwargs11, "oracle": {"max_evals": ORACLE_REPLAYS}},
            agent_eval_episodes={"oracle": ORACLE_EPISODES},
            finetune=finetune, checkpoints=True, **CH11_TRANSFER),
    }


#: budgets that fit these machines. PILCO and DEVILC as the thesis; ch. 11 at 5 seeds, MPVIC and
#: PETS at equal budgets (the thesis gives both 100 000 samples): 20 000 each, with the fast
#: planner, SAC 100k on task a; fine-tuning up to 20k (PETS) and 50k (SAC) per task, both
#: evaluated on one grid (every 5 000 samples) on 10 episodes per point. MPVIC's exploration
#: scores every member on every member's trajectory (the disagreement, eq. 11.1): about 5x the
#: work of a control step, so its source model is the longest entry. MPVIC and PETS refit their
#: model once its data has grown by 10% (``refit_growth``; the thesis refits after every
#: episode): over 20k samples that fits about 10x the final data in all instead of about 100x
REFERENCE_REFIT_GROWTH = 0.1
#: evaluation grid of both fine-tunings (env steps) and episodes per point of their curves
REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES = 5_000, 10
REFERENCE = _chapters(
    "reference", {"pilco": 15, "devilc": 12, "mpvic": 20_000, "pets": 20_000, "sac": 100_000}, (0, 1, 2, 3, 4),
    (0, 1, 2, 3, 4),
    {"sac-finetune": FineTune("sac", 50_000, REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES),
     "pets-finetune": FineTune("pets", 20_000, REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES)},
    {"mpvic": {"preset": "fast", "refit_growth": REFERENCE_REFIT_GROWTH},
     "pets": {**PLANNER_PRESETS["fast"], "refit_growth": REFERENCE_REFIT_GROWTH}, "sac": {"eval_freq": 0}},
    "reference budgets")
#: the thesis's budgets (SAC 500k, PETS and MPVIC 100k, 20 trials), thesis planner settings
THESIS = _chapters(
    "thesis", {"pilco": 15, "devilc": 12, "mpvic": 100_000, "pets": 100_000, "sac": 500_000}, (0, 1, 2, 3, 4),
    (0, 1, 2, 3, 4),
    {"sac-finetune": FineTune("sac", 500_000, 50_000), "pets-finetune": FineTune("pets", 100_000, 10_000)},
    {"sac": {"eval_freq": 0}}, "the thesis's budgets")
PROFILES.update(REFERENCE)
PROFILES.update(THESIS)
#: a group runs its profiles one after another, each into its own subfolder of the output
#: folder; ``leaderboard/<group>/`` by default
GROUPS: Dict[str, Tuple[str, ...]] = {"reference": tuple(REFERENCE), "thesis": tuple(THESIS)}


def profile_names() -> Tuple[str, ...]:
    """Names of the built-in profiles."""
    return tuple(PROFILES)


def get_profile(name: str) -> Profile:
    """The built-in profile ``name``.

    Raises:
        UnknownNameError: (a KeyError and ValueError) listing the valid profiles.
    """
    try:
        return PROFILES[name]
    except KeyError:
        raise UnknownNameError(
            f"unknown profile {name!r}; valid profiles are: {', '.join(PROFILES)}"
        ) from None
