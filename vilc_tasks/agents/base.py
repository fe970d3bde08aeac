"""Agent protocol: the interface every VILC agent implements, its file format and registry.

An agent chooses the stiffness of a task's adapted DoFs. It sees the env's flat
observation vector and answers with a normalised action in [-1, 1]^n that the
env maps linearly to [K_min, K_max] (N/m). The life cycle is::

    agent = make_agent("force_scheduled", d_allow=0.01)
    stats = agent.train(env, budget=10_000, seed=0)   # binds the env; learns if it can
    agent.reset()                                     # start of every episode
    action = agent.act(obs, info)                     # deterministic
    agent.save("agent.npz"); same = Agent.load("agent.npz", env=env)

``train`` is where an agent meets its env: it records an :class:`EnvBinding`
(dimensions, observation layout, stiffness bounds) that is saved with the agent,
so a loaded agent acts without an env and refuses an env of other dimensions.

File format: a NumPy ``.npz`` archive (no pickle, so loading runs no code) with
one JSON entry ``__meta__`` (agent name, class, version, config, binding) and
the agent's learnt arrays.
"""
from __future__ import annotations

import dataclasses
import importlib
import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple, Type, TypeVar, Union

import gymnasium as gym
import numpy as np

from vilc_tasks.specs.base import ACTION_KINDS, ACTION_MAPS, action_to_values, values_to_action

FILE_FORMAT = "vilc-agent"
FILE_FORMAT_VERSION = 1
_META_KEY = "__meta__"
_REQUIRED_META = ("format", "format_version", "agent", "class", "version", "config", "binding")

TRANSLATIONAL_AXES: Tuple[str, ...] = ("x", "y", "z")

# Modules whose import registers the built-in agents; imported on first registry use
# so that ``import vilc_tasks.agents.base`` stays cheap (no torch for the baselines).
_BUILTIN_AGENT_MODULES: Tuple[str, ...] = (
    "vilc_tasks.agents.baselines",
    "vilc_tasks.agents.pets",
    "vilc_tasks.agents.mpvic",
    "vilc_tasks.agents.pilco",
    "vilc_tasks.agents.sac",
    "vilc_tasks.agents.devilc",
)

PathLike = Union[str, Path]
A = TypeVar("A", bound="Agent")


class UnknownNameError(KeyError, ValueError):
    """An unknown registry name (agent, profile, task); the message lists the valid choices.

    Subclasses both ``KeyError`` (it is a failed lookup) and ``ValueError`` (it is
    a bad argument), and prints its message without ``KeyError``'s quoting.
    """

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


@dataclass
class NoConfig:
    """Config of an agent that takes no options."""


@dataclass(frozen=True)
class EnvBinding:
    """What an agent knows about the env it was trained on; saved with the agent.

    Attributes:
        obs_dim: length of the flat observation vector.
        action_dim: number n of adapted DoFs (= action length).
        adapted_dofs: names of the adapted DoFs, e.g. ``("z",)`` or ``("x", "y")``.
        stiffness_min: (n,) stiffness at action -1 (N/m).
        stiffness_max: (n,) stiffness at action +1 (N/m).
        obs_layout: observation part name -> ``(start, stop)`` index range.
        control_dt: agent decision period (s).
        supports_adaptive_law: whether the task's controller has its own adaptive law.
        task_id: registered gymnasium id of the env, if it has one (informative only:
            an agent may be used on another task of the same dimensions).
        action_kind: ``"stiffness"`` (the action sets K of ``adapted_dofs``) or ``"force_gains"``
            (it sets force-controller gains named by ``adapted_dofs``; the bounds are theirs).
        action_map: ``"linear"`` or ``"log"``: how [-1, 1] maps onto the bounds.
    """

    obs_dim: int
    action_dim: int
    adapted_dofs: Tuple[str, ...]
    stiffness_min: Tuple[float, ...]
    stiffness_max: Tuple[float, ...]
    obs_layout: Mapping[str, Tuple[int, int]]
    control_dt: float
    supports_adaptive_law: bool = False
    task_id: Optional[str] = None
    action_kind: str = "stiffness"
    action_map: str = "linear"

    def __post_init__(self) -> None:
        n = self.action_dim
        problems = []
        if self.action_kind not in ACTION_KINDS:
            problems.append(f"action_kind {self.action_kind!r} is not one of {ACTION_KINDS}")
        if self.action_map not in ACTION_MAPS:
            problems.append(f"action_map {self.action_map!r} is not one of {ACTION_MAPS}")
        if self.action_map == "log" and not all(lo > 0 for lo in self.stiffness_min):
            problems.append(f"a log action map needs positive lower bounds, got {self.stiffness_min}")
        if self.obs_dim <= 0 or n <= 0:
            problems.append(f"obs_dim={self.obs_dim} and action_dim={n} must be positive")
        if len(self.adapted_dofs) != n:
            problems.append(f"{len(self.adapted_dofs)} adapted_dofs {self.adapted_dofs} for action_dim={n}")
        if len(self.stiffness_min) != n or len(self.stiffness_max) != n:
            problems.append(
                f"stiffness bounds of lengths {len(self.stiffness_min)}/{len(self.stiffness_max)} "
                f"for action_dim={n}"
            )
        elif not all(0.0 <= lo < hi and math.isfinite(hi) for lo, hi in zip(self.stiffness_min, self.stiffness_max)):
            problems.append(
                f"stiffness bounds must satisfy 0 <= K_min < K_max < inf, got "
                f"K_min={self.stiffness_min}, K_max={self.stiffness_max}"
            )
        for key, (start, stop) in self.obs_layout.items():
            if not 0 <= start < stop <= self.obs_dim:
                problems.append(f"obs_layout[{key!r}] = [{start}, {stop}) lies outside obs_dim={self.obs_dim}")
        if not (math.isfinite(self.control_dt) and self.control_dt > 0):
            problems.append(f"control_dt must be a positive number of seconds, got {self.control_dt}")
        if problems:
            raise ValueError("inconsistent env binding: " + "; ".join(problems))

    @classmethod
    def from_env(cls, env: gym.Env) -> "EnvBinding":
        """Read the binding from an env that follows the vilc env contract.

        Raises:
            ValueError: naming the first contract attribute the env lacks or breaks.
        """
        base = env.unwrapped
        missing = [
            attr
            for attr in ("obs_layout", "adapted_dofs", "stiffness_min", "stiffness_max",
                         "stiffness_to_action", "action_to_stiffness")
            if not hasattr(base, attr)
        ]
        if missing:
            raise ValueError(f"{type(base).__name__} lacks {missing} required by the vilc env contract")
        obs_space, act_space = env.observation_space, env.action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"observation space must be a 1-D Box, got {obs_space}")
        if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
            raise ValueError(f"action space must be a 1-D Box, got {act_space}")
        layout = {}
        for key, part in base.obs_layout.items():
            start, stop, step = part.indices(obs_space.shape[0])
            if step != 1:
                raise ValueError(f"obs_layout[{key!r}] must be a contiguous slice, got {part}")
            layout[str(key)] = (int(start), int(stop))
        spec = getattr(env, "spec", None)
        binding = cls(
            obs_dim=int(obs_space.shape[0]),
            action_dim=int(act_space.shape[0]),
            adapted_dofs=tuple(str(d) for d in base.adapted_dofs),
            stiffness_min=tuple(float(k) for k in np.ravel(base.stiffness_min)),
            stiffness_max=tuple(float(k) for k in np.ravel(base.stiffness_max)),
            obs_layout=layout,
            control_dt=float(getattr(base, "control_dt", 0.1)),
            supports_adaptive_law=bool(getattr(base, "supports_adaptive_law", False)),
            task_id=spec.id if spec is not None else None,
            action_kind=str(getattr(base, "action_kind", "stiffness")),
            action_map=str(getattr(base, "action_map", "linear")),
        )
        binding._check_action_map(base)
        return binding

    def _check_action_map(self, base: Any) -> None:
        """Agents replicate the env's stiffness <-> action map to act without an env;
        make sure that map is the (linear or log) one the binding records."""
        k_min, k_max = np.asarray(self.stiffness_min), np.asarray(self.stiffness_max)
        mid = np.sqrt(k_min * k_max) if self.action_map == "log" else 0.5 * (k_min + k_max)
        for k, a in ((k_min, -1.0), (k_max, 1.0), (mid, 0.0)):
            got = np.asarray(base.stiffness_to_action(k), dtype=float)
            if got.shape != k.shape or not np.allclose(got, a, atol=1e-5):
                raise ValueError(
                    f"env.stiffness_to_action({k.tolist()}) = {got.tolist()}, expected {a}: "
                    f"the stiffness map is not the {self.action_map} [-1, 1] -> [K_min, K_max] map of the contract"
                )

    def to_dict(self) -> Dict[str, Any]:
        data = dataclasses.asdict(self)
        data["obs_layout"] = {k: list(v) for k, v in self.obs_layout.items()}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "EnvBinding":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        missing = sorted(f.name for f in dataclasses.fields(cls)
                         if f.default is dataclasses.MISSING and f.name not in data)
        if unknown or missing:
            raise ValueError(f"env binding: unknown keys {unknown}, missing keys {missing}")
        return cls(
            obs_dim=int(data["obs_dim"]),
            action_dim=int(data["action_dim"]),
            adapted_dofs=tuple(data["adapted_dofs"]),
            stiffness_min=tuple(float(k) for k in data["stiffness_min"]),
            stiffness_max=tuple(float(k) for k in data["stiffness_max"]),
            obs_layout={str(k): (int(v[0]), int(v[1])) for k, v in data["obs_layout"].items()},
            control_dt=float(data["control_dt"]),
            supports_adaptive_law=bool(data.get("supports_adaptive_law", False)),
            task_id=data.get("task_id"),
            action_kind=str(data.get("action_kind", "stiffness")),
            action_map=str(data.get("action_map", "linear")),
        )

    def differences(self, other: "EnvBinding") -> list:
        """Human-readable list of the ways ``other`` is incompatible with this binding."""
        diffs = []
        for name in ("obs_dim", "action_dim", "adapted_dofs", "action_kind", "action_map"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if mine != theirs:
                diffs.append(f"{name} {mine} vs {theirs}")
        if len(self.stiffness_min) == len(other.stiffness_min) and not (
            np.allclose(self.stiffness_min, other.stiffness_min)
            and np.allclose(self.stiffness_max, other.stiffness_max)
        ):
            diffs.append(
                f"stiffness range [{list(self.stiffness_min)}, {list(self.stiffness_max)}] vs "
                f"[{list(other.stiffness_min)}, {list(other.stiffness_max)}] N/m"
            )
        if dict(self.obs_layout) != dict(other.obs_layout):
            diffs.append(f"obs_layout {dict(self.obs_layout)} vs {dict(other.obs_layout)}")
        return diffs

    def obs_part(self, obs: np.ndarray, key: str) -> np.ndarray:
        """The named part of a flat observation (e.g. ``"f_ext"``, N, world frame)."""
        start, stop = self.obs_layout[key]
        return obs[start:stop]

    def non_translational_dofs(self) -> Tuple[str, ...]:
        """The adapted DoFs that are not world axes (e.g. rotations or force gains), in order."""
        return tuple(d for d in self.adapted_dofs if d not in TRANSLATIONAL_AXES)

    def axis_indices(self) -> Tuple[int, ...]:
        """World-axis index (x=0, y=1, z=2) of each adapted DoF.

        Raises:
            ValueError: if an adapted DoF is not translational (see :meth:`non_translational_dofs`).
        """
        other = self.non_translational_dofs()
        if other:
            raise ValueError(f"adapted DoFs {list(other)} are not translational")
        return tuple(TRANSLATIONAL_AXES.index(d) for d in self.adapted_dofs)

    def stiffness_to_action(self, stiffness: np.ndarray) -> np.ndarray:
        """Map stiffness (n,) in N/m (or gains) to the normalised action in [-1, 1] (clipped)."""
        return values_to_action(stiffness, np.asarray(self.stiffness_min), np.asarray(self.stiffness_max),
                                self.action_map).astype(np.float32)

    def action_to_stiffness(self, action: np.ndarray) -> np.ndarray:
        """Map a normalised action (n,) to stiffness in N/m (or gains)."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return action_to_values(a, np.asarray(self.stiffness_min), np.asarray(self.stiffness_max), self.action_map)


class Agent(ABC):
    """Base class of all agents: a stiffness policy with train / act / save / load.

    Subclasses set ``name`` (registry key), ``version`` (bump when the saved arrays
    change meaning) and ``Config`` (a dataclass of constructor options), and
    implement :meth:`train` and :meth:`act`. Agents with learnt state override
    :meth:`_arrays` / :meth:`_restore_arrays` so that save / load round-trips it.

    Construction: ``Agent(config)`` or ``Agent(**options)``; an unknown option
    raises ``ValueError`` naming the valid ones.
    """

    name: ClassVar[str] = ""
    version: ClassVar[int] = 1
    Config: ClassVar[type] = NoConfig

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
            budget: sample budget, in env steps (agent decisions); agents whose config has
                ``budget_unit`` (DEVILC, PILCO) count whole episodes with ``budget_unit="episodes"``.
            seed: seed of all the agent's randomness.

        Returns:
            Training statistics; always includes ``"samples"``: env steps used.
        """

    @abstractmethod
    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Normalised stiffness action (n,) in [-1, 1] for ``obs``; deterministic."""

    def reset(self) -> None:
        """Start of an episode: forget per-episode memory (none for stateless agents)."""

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
            raise ValueError(f"agent {self.name!r} cannot run on {_env_name(env)}: {reason}")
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
            "format": FILE_FORMAT,
            "format_version": FILE_FORMAT_VERSION,
            "agent": self.name,
            "class": f"{type(self).__module__}.{type(self).__qualname__}",
            "version": self.version,
            "config": _jsonable(dataclasses.asdict(self.config)),
            "binding": binding.to_dict(),
        }
        arrays = {k: np.asarray(v) for k, v in self._arrays().items()}
        if _META_KEY in arrays:
            raise ValueError(f"array name {_META_KEY!r} is reserved")
        # A file object stops np.savez from appending ".npz" to the caller's name.
        with open(path, "wb") as fh:
            np.savez(fh, **{_META_KEY: np.array(json.dumps(meta))}, **arrays)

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
        meta, arrays = _read_agent_file(path)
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
                    f"{where}saved for other dimensions than {_env_name(env)} (saved vs env): " + "; ".join(diffs)
                )
        return agent


def _env_name(env: gym.Env) -> str:
    spec = getattr(env, "spec", None)
    return spec.id if spec is not None else type(env.unwrapped).__name__


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_agent_file(path: Path) -> Tuple[Dict[str, Any], Dict[str, np.ndarray]]:
    """Read meta and arrays; every way a file can be unreadable becomes a ValueError."""
    if not path.is_file():
        raise FileNotFoundError(f"no agent file at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile) or _META_KEY not in data.files:
                raise ValueError(f"no {_META_KEY!r} entry")
            meta = json.loads(str(data[_META_KEY]))
            arrays = {k: np.array(data[k]) for k in data.files if k != _META_KEY}
    # Damaged archives fail in many ways (BadZipFile, CRC, zlib, NotImplementedError for a
    # garbled compression method, ...); to the caller they all mean "this file is corrupt".
    except Exception as exc:
        raise ValueError(f"{path}: not a readable {FILE_FORMAT} file (corrupt or truncated?): {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: {_META_KEY} is not a JSON object")
    missing = [k for k in _REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"{path}: not a {FILE_FORMAT} file: its metadata lacks {missing}")
    if meta["format"] != FILE_FORMAT:
        raise ValueError(f"{path}: format {meta['format']!r}, expected {FILE_FORMAT!r}")
    if not isinstance(meta["format_version"], int) or meta["format_version"] > FILE_FORMAT_VERSION:
        raise ValueError(
            f"{path}: file format version {meta['format_version']!r}; this code reads up to {FILE_FORMAT_VERSION}"
        )
    return meta, arrays


def _build_config(cls: type, config: Any, options: Mapping[str, Any]) -> Any:
    """Config dataclass instance from ``config`` (instance, mapping or None) plus ``options``."""
    config_cls = cls.Config
    valid = [f.name for f in dataclasses.fields(config_cls)]
    if config is None:
        config = {}
    if isinstance(config, Mapping):
        options = {**config, **options}
        config = None
    elif not isinstance(config, config_cls):
        raise TypeError(
            f"{cls.__name__} config must be a {config_cls.__name__} or a mapping, got {type(config).__name__}"
        )
    unknown = sorted(set(options) - set(valid))
    if unknown:
        choices = f"valid options are {valid}" if valid else "it takes no options"
        raise ValueError(f"agent {cls.name or cls.__name__!r}: unknown option(s) {unknown}; {choices}")
    if config is None:
        return config_cls(**options)
    return dataclasses.replace(config, **options)


# -- registry -------------------------------------------------------------------------
AGENTS: Dict[str, Type[Agent]] = {}


def register_agent(cls: Type[A]) -> Type[A]:
    """Class decorator: add ``cls`` to :data:`AGENTS` under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} must set a non-empty class attribute 'name'")
    existing = AGENTS.get(cls.name)
    # Re-importing a module (e.g. importlib.reload) re-registers the same class: allow that.
    if existing is not None and (existing.__module__, existing.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ValueError(f"agent name {cls.name!r} is taken by {existing.__module__}.{existing.__qualname__}")
    AGENTS[cls.name] = cls
    return cls


def _load_builtin_agents() -> None:
    for module in _BUILTIN_AGENT_MODULES:
        importlib.import_module(module)


def agent_names() -> Tuple[str, ...]:
    """Names of all registered agents, sorted."""
    _load_builtin_agents()
    return tuple(sorted(AGENTS))


def agent_class(name: str) -> Type[Agent]:
    """The agent class registered under ``name``.

    Raises:
        UnknownNameError: (a KeyError and ValueError) listing the valid names.
    """
    _load_builtin_agents()
    try:
        return AGENTS[name]
    except KeyError:
        raise UnknownNameError(f"unknown agent {name!r}; valid agents are: {', '.join(sorted(AGENTS))}") from None


def make_agent(name: str, **options: Any) -> Agent:
    """Construct the agent registered under ``name`` with its config ``options``.

    Raises:
        UnknownNameError: for an unknown name (the message lists the valid ones).
        ValueError: for an unknown or invalid option (the message lists the valid ones).
    """
    return agent_class(name)(**options)


def why_not_applicable(agent_name: str, env: gym.Env) -> Optional[str]:
    """Why agent ``agent_name`` cannot run on ``env``, or ``None`` if it can."""
    return agent_class(agent_name).why_not_applicable(env)


def applicable(agent_name: str, env: gym.Env) -> bool:
    """Whether agent ``agent_name`` can run on ``env`` (e.g. "adaptive" needs an adaptive law)."""
    return why_not_applicable(agent_name, env) is None
