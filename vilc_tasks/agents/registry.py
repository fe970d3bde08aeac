"""The agent registry: agent name -> class, filled from the ``vilc_tasks.agents`` entry points.

Every installed distribution may add agents by declaring entry points in the group
``vilc_tasks.agents``, each naming an :class:`~vilc_tasks.agents.base.Agent` subclass whose
``name`` is the entry point's name; vilc-tasks declares its own agents the same way (in
``pyproject.toml``)::

    [project.entry-points."vilc_tasks.agents"]
    my_agent = "my_package.agents:MyAgent"

The entry points are loaded on the first registry use (:func:`agent_names`,
:func:`agent_class`, :func:`make_agent`), so ``import vilc_tasks.agents`` stays cheap; an
installed agent then runs everywhere a built-in one does (``make_agent``, ``Agent.load``,
the leaderboard). A class decorated with :func:`register_agent` is registered on import too.
"""
from __future__ import annotations

import warnings
from importlib import metadata
from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple, Type, TypeVar

if TYPE_CHECKING:  # base re-exports this module, so it imports base lazily
    import gymnasium as gym

    from vilc_tasks.agents.base import Agent

ENTRY_POINT_GROUP = "vilc_tasks.agents"

A = TypeVar("A", bound="Agent")


class UnknownNameError(KeyError, ValueError):
    """An unknown registry name (agent, profile, task); the message lists the valid choices.

    Subclasses both ``KeyError`` (it is a failed lookup) and ``ValueError`` (it is
    a bad argument), and prints its message without ``KeyError``'s quoting.
    """

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


#: agent name -> class
AGENTS: Dict[str, Type["Agent"]] = {}
#: entry point name -> why it could not be loaded
_BROKEN: Dict[str, str] = {}
_discovered = False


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


def _load_entry_point(ep: metadata.EntryPoint) -> None:
    """Load one entry point and register its class; a failure is kept in ``_BROKEN`` and warned."""
    from vilc_tasks.agents.base import Agent

    try:
        obj = ep.load()
        if not (isinstance(obj, type) and issubclass(obj, Agent)):
            raise TypeError(f"{ep.value} is not an Agent subclass")
        if obj.name != ep.name:
            raise ValueError(f"{ep.value}.name is {obj.name!r}, not the entry point's name {ep.name!r}")
        register_agent(obj)
    except Exception as exc:  # an installed package's bug must not take the other agents down
        _BROKEN[ep.name] = f"entry point {ep.name} = {ep.value!r} failed to load: {type(exc).__name__}: {exc}"
        warnings.warn(_BROKEN[ep.name], RuntimeWarning, stacklevel=3)


def discover_agents(refresh: bool = False) -> Tuple[str, ...]:
    """Load the agents of every ``vilc_tasks.agents`` entry point (once; ``refresh`` looks again,
    e.g. after installing a package). Returns the registered names, sorted."""
    global _discovered
    if refresh:
        _BROKEN.clear()
    if refresh or not _discovered:
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name not in AGENTS and ep.name not in _BROKEN:
                _load_entry_point(ep)
        _discovered = True
    return tuple(sorted(AGENTS))


def agent_names() -> Tuple[str, ...]:
    """Names of all registered agents, sorted."""
    return discover_agents()


def agent_class(name: str) -> Type["Agent"]:
    """The agent class registered under ``name``.

    Raises:
        UnknownNameError: (a KeyError and ValueError) listing the valid names.
        ImportError: if ``name`` is installed but its entry point fails to load.
    """
    discover_agents()
    try:
        return AGENTS[name]
    except (KeyError, TypeError):
        pass
    if name in _BROKEN:
        raise ImportError(f"agent {name!r}: {_BROKEN[name]}")
    valid = ", ".join(sorted(AGENTS))
    if not valid:
        valid = (f"none (no entry points in the group {ENTRY_POINT_GROUP!r}: "
                 "is vilc-tasks installed? pip install -e .)")
    raise UnknownNameError(f"unknown agent {name!r}; valid agents are: {valid}")


def make_agent(name: str, **options: Any) -> "Agent":
    """Construct the agent registered under ``name`` with its config ``options``.

    Raises:
        UnknownNameError: for an unknown name (the message lists the valid ones).
        ValueError: for an unknown or invalid option (the message lists the valid ones).
    """
    return agent_class(name)(**options)


def why_not_applicable(agent_name: str, env: "gym.Env") -> Optional[str]:
    """Why agent ``agent_name`` cannot run on ``env``, or ``None`` if it can."""
    return agent_class(agent_name).why_not_applicable(env)


def applicable(agent_name: str, env: "gym.Env") -> bool:
    """Whether agent ``agent_name`` can run on ``env`` (e.g. "adaptive" needs an adaptive law)."""
    return why_not_applicable(agent_name, env) is None


__all__ = [
    "AGENTS", "ENTRY_POINT_GROUP", "UnknownNameError", "agent_class", "agent_names", "applicable",
    "discover_agents", "make_agent", "register_agent", "why_not_applicable",
]
