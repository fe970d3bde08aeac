"""The agent registry: agent name -> class, filled from the ``vilc_tasks.agents`` entry points.

An entry point is the one way an agent is registered. Every installed distribution may add
agents by declaring entry points in the group ``vilc_tasks.agents``, each naming an
:class:`~vilc_tasks.agents.base.Agent` subclass whose ``name`` is the entry point's name;
vilc-tasks declares its own agents the same way (in ``pyproject.toml``)::

    [project.entry-points."vilc_tasks.agents"]
    my_agent = "my_package.agents:MyAgent"

The entry points are loaded on the first registry use (:func:`agent_names`,
:func:`agent_class`, :func:`make_agent`), so ``import vilc_tasks.agents`` stays cheap; an
installed agent then runs everywhere a built-in one does (``make_agent``, ``Agent.load``,
the leaderboard).

This module sits below :mod:`~vilc_tasks.agents.base` (which looks classes up here to load
agent files): it checks a loaded class by the protocol's methods, not by its base class.
"""
from __future__ import annotations

import warnings
from collections.abc import MutableMapping
from importlib import metadata
from typing import Any, Dict, Iterator, Optional, Tuple

from vilc_tasks.errors import UnknownNameError

ENTRY_POINT_GROUP = "vilc_tasks.agents"
#: what every agent class offers (:class:`~vilc_tasks.agents.base.Agent`'s protocol)
PROTOCOL = ("train", "bind", "act", "reset", "save", "load", "why_not_applicable")

#: agent name -> class, as the entry points loaded so far registered them
_REGISTERED: Dict[str, type] = {}
#: entry point name -> why it could not be loaded
_BROKEN: Dict[str, str] = {}
_discovered = False


def _add(name: str, cls: Any) -> None:
    """Register the class an entry point named ``name`` loaded, or raise why it cannot be."""
    lacking = [m for m in PROTOCOL if not callable(getattr(cls, m, None))]
    if not isinstance(cls, type) or lacking:
        raise TypeError(f"{cls!r} is not an agent class (it lacks {lacking or list(PROTOCOL)})")
    if getattr(cls, "name", None) != name:
        raise ValueError(f"{cls.__module__}.{cls.__qualname__}.name is {getattr(cls, 'name', None)!r}, "
                         f"not the entry point's name {name!r}")
    _REGISTERED[name] = cls


def _load_entry_point(ep: metadata.EntryPoint) -> None:
    """Load one entry point and register its class; a failure is kept in ``_BROKEN`` and warned."""
    try:
        _add(ep.name, ep.load())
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
            if ep.name not in _REGISTERED and ep.name not in _BROKEN:
                _load_entry_point(ep)
        _discovered = True
    return tuple(sorted(_REGISTERED))


class _Agents(MutableMapping):
    """Agent name -> class of every installed entry point, read on first use."""

    def __getitem__(self, name: str) -> type:
        discover_agents()
        return _REGISTERED[name]

    def __setitem__(self, name: str, cls: type) -> None:
        _REGISTERED[name] = cls

    def __delitem__(self, name: str) -> None:
        del _REGISTERED[name]

    def __iter__(self) -> Iterator[str]:
        discover_agents()
        return iter(dict(_REGISTERED))

    def __len__(self) -> int:
        discover_agents()
        return len(_REGISTERED)

    def __repr__(self) -> str:
        return repr(dict(self))


#: agent name -> class of every installed agent (the entry points are loaded on first use)
AGENTS: MutableMapping = _Agents()


def agent_names() -> Tuple[str, ...]:
    """Names of all registered agents, sorted."""
    return discover_agents()


def agent_class(name: str) -> Any:
    """The agent class registered under ``name``.

    Raises:
        UnknownNameError: (a KeyError and ValueError) listing the valid names.
        ImportError: if ``name`` is installed but its entry point fails to load.
    """
    discover_agents()
    try:
        return _REGISTERED[name]
    except (KeyError, TypeError):
        pass
    if name in _BROKEN:
        raise ImportError(f"agent {name!r}: {_BROKEN[name]}")
    valid = ", ".join(sorted(_REGISTERED))
    if not valid:
        valid = (f"none (no entry points in the group {ENTRY_POINT_GROUP!r}: "
                 "is vilc-tasks installed? pip install -e .)")
    raise UnknownNameError(f"unknown agent {name!r}; valid agents are: {valid}")


def make_agent(name: str, **options: Any) -> Any:
    """Construct the agent registered under ``name`` with its config ``options``.

    Raises:
        UnknownNameError: for an unknown name (the message lists the valid ones).
        ValueError: for an unknown or invalid option (the message lists the valid ones).
    """
    return agent_class(name)(**options)


def agents_where(attribute: str) -> Tuple[str, ...]:
    """Names (sorted) of the registered agents whose class declares ``attribute`` true (e.g.
    ``"planner"``: :class:`~vilc_tasks.agents.base.Agent`'s declared attributes)."""
    return tuple(name for name in agent_names() if getattr(_REGISTERED[name], attribute, False))


def why_not_applicable(agent_name: str, env: Any) -> Optional[str]:
    """Why agent ``agent_name`` cannot run on ``env``, or ``None`` if it can."""
    return agent_class(agent_name).why_not_applicable(env)


def applicable(agent_name: str, env: Any) -> bool:
    """Whether agent ``agent_name`` can run on ``env`` (e.g. "adaptive" needs an adaptive law)."""
    return why_not_applicable(agent_name, env) is None


__all__ = [
    "AGENTS", "ENTRY_POINT_GROUP", "PROTOCOL", "agent_class", "agent_names", "agents_where",
    "applicable", "discover_agents", "make_agent", "why_not_applicable",
]
