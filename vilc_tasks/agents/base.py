"""Agent protocol: the interface every VILC agent implements.

An agent chooses the stiffness of a task's adapted DoFs. It sees the env's flat
observation vector and answers with a normalised action in [-1, 1]^n that the
env maps linearly to [K_min, K_max] (N/m). The life cycle is::

    agent = make_agent("force_scheduled", d_allow=0.01)
    stats = agent.train(env, budget=10_000, seed=0)   # binds the env; learns if it can
    agent.reset()                                     # start of every episode
    action = agent.act(obs, info)                     # deterministic
    agent.save("agent.npz"); same = Agent.load("agent.npz", env=env)

and, for the agents that declare it (:attr:`Agent.transfers`, :attr:`Agent.fine_tunes`,
:attr:`Agent.checkpoints`)::

    agent = SomeAgent.from_model("agent.npz", **options)   # reuse a learnt file
    stats = agent.bind(env, seed=0)                         # act on env, learning nothing
    agent = SomeAgent.continue_from("agent.npz", **options) # fine-tune: train goes on from the file
    agent.use_checkpoint("run.npz")                         # a train writes and resumes a checkpoint

What a caller needs to know about an agent without building one (the leaderboard's runner
and estimate) is declared on its class: the budget's unit, whether it learns, plans,
transfers, fine-tunes or checkpoints (see the class attributes of :class:`Agent`).

The parts live in their own modules, and this one re-exports their names:
:mod:`~vilc_tasks.agents.binding` (:class:`EnvBinding`: what ``train`` records of the env
and the agent file saves, so a loaded agent acts without an env and refuses an env of
other dimensions) and :mod:`~vilc_tasks.agents.files` (the ``.npz`` file format). The
registry (name -> class, filled from the ``vilc_tasks.agents`` entry points: ``make_agent``,
``agent_names``, ``agent_class``) is :mod:`~vilc_tasks.agents.registry`.
"""
from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple, Type, TypeVar

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.binding import TRANSLATIONAL_AXES, EnvBinding, env_name
from vilc_tasks.agents.files import FILE_FORMAT, FILE_FORMAT_VERSION, PathLike, read_agent_file, write_agent_file
from vilc_tasks.agents.registry import agent_class
from vilc_tasks.checks import build_config, jsonable

#: units of a training budget: env steps (the agent protocol's default) or whole episodes
BUDGET_UNITS = ("steps", "episodes")

A = TypeVar("A", bound="Agent")


@dataclass
class NoConfig:
    """Config of an agent that takes no options."""


class Agent(ABC):
    """Base class of all agents: a stiffness policy with train / act / save / load.

    Subclasses set ``name`` (registry key, the name of the agent's entry point), ``version``
    (bump when the saved arrays change meaning) and ``Config`` (a dataclass of constructor
    options), and implement :meth:`train` and :meth:`act`. Agents with learnt state override
    :meth:`_arrays` / :meth:`_restore_arrays` so that save / load round-trips it. What the
    class offers beyond that it declares in the class attributes below, and implements the
    methods they name.

    Construction: ``Agent(config)`` or ``Agent(**options)``; an unknown option
    raises ``ValueError`` naming the valid ones.
    """

    name: ClassVar[str] = ""
    version: ClassVar[int] = 1
    Config: ClassVar[type] = NoConfig
    #: a privileged agent reads the env before each evaluation episode (:meth:`plan_episode`):
    #: a bound for the scores, not a policy a robot could run; reports label it so
    privileged: ClassVar[bool] = False
    #: what ``train``'s budget may count (the first is the default; :attr:`budget_unit` says
    #: which one an agent's options chose): "steps" (env steps) or "episodes" (whole episodes)
    budget_units: ClassVar[Tuple[str, ...]] = ("steps",)
    #: whether :meth:`train` learns from the env (spends env steps); False: it only binds
    learns: ClassVar[bool] = True
    #: whether the agent plans with a learnt model at every step (CEM-MPC): each :meth:`act`
    #: costs a plan, so its entries may take several CPUs, and its model is refitted on a
    #: schedule (:func:`~vilc_tasks.agents.model_based.fit_schedule`)
    planner: ClassVar[bool] = False
    #: whether its training steps act otherwise than :meth:`act` does (:meth:`explore_act`)
    explores: ClassVar[bool] = False
    #: whether its model fits (a GP's) grow with its data beyond what a short training shows
    growing_fits: ClassVar[bool] = False
    #: whether :meth:`train` writes a checkpoint and resumes from it (:meth:`use_checkpoint`)
    checkpoints: ClassVar[bool] = False
    #: whether a learnt file of it acts on other tasks with no more training (:meth:`from_model`,
    #: then :meth:`bind`): a transfer agent of the leaderboard
    transfers: ClassVar[bool] = False
    #: whether it continues a saved training on a new task (:meth:`continue_from`, then
    #: :meth:`train`): fine-tuning
    fine_tunes: ClassVar[bool] = False

    def __init__(self, config: Any = None, **options: Any) -> None:
        self.config = _build_config(type(self), config, options)
        self.binding: Optional[EnvBinding] = None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"

    @classmethod
    def why_not_applicable(cls, env: gym.Env) -> Optional[str]:
        """Why this agent cannot run on ``env``, or ``None`` if it can.

        The env must follow the vilc env contract (its :class:`EnvBinding` must read);
        the agent's own conditions on that binding are :meth:`_why_not`.
        """
        try:
            binding = EnvBinding.from_env(env)
        except ValueError as exc:
            return str(exc)
        return cls._why_not(binding, env)

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        """Why this agent cannot run on ``env``, whose contract reads as ``binding``, or ``None``.

        Subclasses with conditions of their own override this (not :meth:`why_not_applicable`)
        and chain to the parent's where it has conditions too. The base class has none.
        """
        return None

    @abstractmethod
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Bind to ``env`` and learn from at most ``budget`` env steps.

        Args:
            env: the task env (it may be reset and stepped freely).
            budget: sample budget, in env steps (agent decisions); an agent whose
                :attr:`budget_units` include "episodes" counts whole episodes where its options
                say so (:attr:`budget_unit`).
            seed: seed of all the agent's randomness.

        Returns:
            Training statistics; always includes ``"samples"``: env steps used.
        """

    def bind(self, env: gym.Env, seed: int) -> Dict[str, Any]:
        """Bind ``env`` and act on it with what the agent holds (loaded, learnt before, or the
        file of :meth:`from_model` / :meth:`continue_from`), learning nothing.

        Args:
            env: the task env (its dimensions must fit what the agent holds).
            seed: seed of the agent's acting (a planner's random stream).

        Returns:
            Statistics of the binding; always includes ``"samples"``: 0.

        Raises:
            ValueError: if the agent cannot run on ``env`` or holds nothing to act with.
        """
        held = self.binding
        binding = self._bind(env)
        diffs = held.differences(binding) if held is not None else []
        if diffs:
            self.binding = held
            raise ValueError(f"agent {self.name!r} holds what it learnt for other dimensions than "
                             f"{env_name(env)} (held vs env): " + "; ".join(diffs))
        return {"samples": 0}

    @classmethod
    def from_model(cls: Type[A], path: str, **options: Any) -> A:
        """Transfer agents (:attr:`transfers`): an agent with ``options`` that acts with what the
        agent file ``path`` learnt, on any task it fits; :meth:`bind` then binds it to one.

        Raises:
            TypeError: for an agent that does not declare :attr:`transfers`.
        """
        raise TypeError(f"agent {cls.name!r} cannot reuse a learnt file on other tasks (it does not declare "
                        "transfers)")

    @classmethod
    def continue_from(cls: Type[A], path: str, **options: Any) -> A:
        """Fine-tunable agents (:attr:`fine_tunes`): an agent with ``options`` whose :meth:`train`
        continues the training saved in the agent file ``path`` (its learnt state and the data
        the file keeps, like stable-baselines3's ``learn(reset_num_timesteps=False)``), and
        whose :meth:`save` keeps all its data, so that a chain of ``continue_from`` / ``train`` /
        ``save`` learns from everything seen so far.

        Raises:
            TypeError: for an agent that does not declare :attr:`fine_tunes`.
        """
        raise TypeError(f"agent {cls.name!r} cannot continue a saved training (it does not declare fine_tunes)")

    def use_checkpoint(self, path: PathLike) -> None:
        """Agents that checkpoint (:attr:`checkpoints`): :meth:`train` writes its training state to
        ``path`` as it goes and a ``train`` of the same run resumes from it, with the result of an
        uninterrupted one.

        Raises:
            TypeError: for an agent that does not declare :attr:`checkpoints`.
        """
        raise TypeError(f"agent {self.name!r} writes no training checkpoints (it does not declare checkpoints)")

    @property
    def budget_unit(self) -> str:
        """What this agent's ``train`` budget counts, one of :attr:`budget_units`."""
        return self.budget_units[0]

    @property
    def warmup_steps(self) -> int:
        """Env steps of a ``train`` that act at random before any learning (0 for most agents)."""
        return 0

    @abstractmethod
    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Normalised stiffness action (n,) in [-1, 1] for ``obs``; deterministic."""

    def explore_act(self, obs: np.ndarray) -> np.ndarray:
        """Agents that explore otherwise (:attr:`explores`): the action a training step takes.

        Raises:
            TypeError: for an agent whose training steps act as :meth:`act` does.
        """
        raise TypeError(f"agent {self.name!r} explores with its own act (it does not declare explores)")

    def reset(self) -> None:
        """Start of an episode: forget per-episode memory (none for stateless agents)."""

    def simulated_episodes(self, action_dim: int) -> Tuple[int, int]:
        """Whole episodes this agent runs on the env besides its budget and its evaluation: (in
        ``train``, e.g. a search; per evaluation episode, e.g. the oracle's replays), for an
        agent of ``action_dim`` adapted DoFs. Costing a run (``vilc-bench --estimate``) counts them."""
        return 0, 0

    def plan_episode(self, env: gym.Env, reset_seed: int) -> Dict[str, Any]:
        """Privileged agents only: prepare for the episode ``env.reset(seed=reset_seed)`` will
        play, before it starts (the evaluation loop calls it, then resets ``env`` with that seed).

        Returns:
            What the preparation found, for the episode's record (JSON-friendly values).

        Raises:
            TypeError: for an agent that is not :attr:`privileged`.
        """
        raise TypeError(f"agent {self.name!r} is not privileged: it acts on its observations only")

    # -- state that save / load round-trips; override in agents with learnt state ---
    def _arrays(self) -> Dict[str, np.ndarray]:
        """Learnt arrays to save (name -> array)."""
        return {}

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Restore what :meth:`_arrays` saved; ``self.binding`` is already set.

        Raises:
            ValueError: if a name is missing or unexpected, or a shape does not fit
                the binding's dimensions.
        """
        if arrays:
            raise ValueError(f"{type(self).__name__} saves no arrays, but the file holds {sorted(arrays)}")

    # -- helpers for subclasses -------------------------------------------------------
    def _bind(self, env: gym.Env) -> EnvBinding:
        """Record the env's dimensions and bounds; call at the start of :meth:`train`."""
        reason = type(self).why_not_applicable(env)
        if reason is not None:
            raise ValueError(f"agent {self.name!r} cannot run on {env_name(env)}: {reason}")
        self.binding = EnvBinding.from_env(env)
        return self.binding

    def _require_binding(self) -> EnvBinding:
        if self.binding is None:
            raise RuntimeError(
                f"agent {self.name!r} is not bound to an env: call train(env, budget, seed) or load() first"
            )
        return self.binding

    def _check_obs(self, obs: np.ndarray) -> np.ndarray:
        binding = self._require_binding()
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (binding.obs_dim,):
            raise ValueError(
                f"agent {self.name!r} expects an observation of shape ({binding.obs_dim},), got {obs.shape}"
            )
        return obs

    def _saved_action(self, arrays: Mapping[str, np.ndarray], key: str, dtype: Any) -> np.ndarray:
        """The normalised action saved as ``arrays[key]``, the file's only array, as ``dtype``;
        ``ValueError`` unless it has the action's shape and lies in [-1, 1]."""
        self._expect_arrays(arrays, {key: (self.binding.action_dim,)})
        action = np.asarray(arrays[key], dtype=dtype)
        if not np.all(np.abs(action) <= 1.0):
            raise ValueError(f"saved {key.replace('_', ' ')} {action.tolist()} lies outside [-1, 1]")
        return action

    def _expect_arrays(self, arrays: Mapping[str, np.ndarray], shapes: Mapping[str, Tuple[int, ...]]) -> None:
        """Check that ``arrays`` holds exactly ``shapes``' names with those shapes."""
        if set(arrays) != set(shapes):
            raise ValueError(
                f"{type(self).__name__} file holds arrays {sorted(arrays)}, expected {sorted(shapes)}"
            )
        action_dim = self.binding.action_dim if self.binding else "?"
        for key, shape in shapes.items():
            if tuple(arrays[key].shape) != tuple(shape):
                raise ValueError(
                    f"{type(self).__name__} array {key!r} has shape {tuple(arrays[key].shape)}, expected "
                    f"{tuple(shape)} for the saved dimensions (action_dim={action_dim})"
                )

    # -- persistence ------------------------------------------------------------------
    def save(self, path: PathLike) -> None:
        """Write the agent to ``path`` (an ``.npz`` archive; the name is used as given)."""
        binding = self._require_binding()
        meta = {
            "agent": self.name,
            "class": f"{type(self).__module__}.{type(self).__qualname__}",
            "version": self.version,
            "config": jsonable(dataclasses.asdict(self.config)),
            "binding": binding.to_dict(),
        }
        write_agent_file(path, meta, self._arrays())

    @classmethod
    def load(cls: Type[A], path: PathLike, env: Optional[gym.Env] = None) -> A:
        """Restore an agent saved by :meth:`save`; it acts identically.

        ``Agent.load`` returns whichever agent class the file names;
        ``SomeAgent.load`` also insists that the file holds a ``SomeAgent``.

        Args:
            path: file written by :meth:`save`.
            env: optional env to check the saved dimensions against.

        Raises:
            FileNotFoundError: if ``path`` does not exist.
            ValueError: for a corrupt or foreign file, another agent class or
                version, or (with ``env``) dimensions that differ from the env's.
        """
        path = Path(path)
        meta, arrays = read_agent_file(path)
        agent_cls = agent_class(meta["agent"])
        where = f"{path}: "
        if not issubclass(agent_cls, cls):
            raise ValueError(f"{where}holds a {agent_cls.__name__} ({meta['agent']!r}), not a {cls.__name__}")
        if meta["version"] != agent_cls.version:
            raise ValueError(
                f"{where}saved by {agent_cls.__name__} version {meta['version']}, "
                f"this code is version {agent_cls.version}"
            )
        try:
            if not isinstance(meta["config"], Mapping):
                raise ValueError(f"config must be a mapping, got {type(meta['config']).__name__}")
            agent = agent_cls(**meta["config"])
            agent.binding = EnvBinding.from_dict(meta["binding"])
            agent._restore_arrays(arrays)
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{where}{exc}") from exc
        if env is not None:
            diffs = agent.binding.differences(EnvBinding.from_env(env))
            if diffs:
                raise ValueError(
                    f"{where}saved for other dimensions than {env_name(env)} (saved vs env): " + "; ".join(diffs)
                )
        return agent


class EpisodeBudgetAgent(Agent):
    """An agent whose budget may count whole episodes (its config's ``budget_unit`` option, read
    by :class:`~vilc_tasks.agents.rollout.TrainingBudget`) and whose GP fits grow with its data:
    the base of PILCO and DEVILC."""

    budget_units: ClassVar[Tuple[str, ...]] = BUDGET_UNITS
    growing_fits: ClassVar[bool] = True

    @property
    def budget_unit(self) -> str:
        """What ``train``'s budget counts: the ``budget_unit`` option."""
        return self.config.budget_unit


def _build_config(cls: type, config: Any, options: Mapping[str, Any]) -> Any:
    """Config dataclass instance from ``config`` (instance, mapping or None) plus ``options``."""
    return build_config(f"agent {cls.name or cls.__name__!r}", cls.Config, config, options)


__all__ = ["BUDGET_UNITS", "FILE_FORMAT", "FILE_FORMAT_VERSION", "TRANSLATIONAL_AXES", "Agent", "EnvBinding",
           "EpisodeBudgetAgent", "NoConfig", "PathLike"]
