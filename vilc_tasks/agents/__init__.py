"""Agents that set the stiffness: the shared protocol (:mod:`.base`), the registry filled from
the ``vilc_tasks.agents`` entry points (:mod:`.registry`) and one module per agent."""
from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.registry import AGENTS, agent_names, applicable, make_agent

__all__ = ["AGENTS", "Agent", "agent_names", "applicable", "make_agent"]
