"""Agents that set the stiffness: the shared protocol (:mod:`.base`) and the baselines."""
from vilc_tasks.agents.base import AGENTS, Agent, agent_names, applicable, make_agent

__all__ = ["AGENTS", "Agent", "agent_names", "applicable", "make_agent"]
