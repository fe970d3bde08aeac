"""The agent registry is filled from entry points: ours (pyproject.toml) and any installed package's."""
from __future__ import annotations

import sys
import types
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import tomllib

from vilc_tasks.agents import registry
from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.registry import agent_class, agent_names, make_agent
from vilc_tasks.errors import UnknownNameError

PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"
BUILTIN = ("adaptive", "compliant", "devilc", "fixed", "force_scheduled", "mpvic", "oracle", "pets", "pilco", "sac",
           "stiff", "tuned")


def _declared() -> dict:
    with open(PYPROJECT, "rb") as f:
        return tomllib.load(f)["project"]["entry-points"][registry.ENTRY_POINT_GROUP]


def test_pyproject_declares_every_builtin_agent_under_its_name():
    declared = _declared()
    assert sorted(declared) == sorted(BUILTIN)
    for name, value in declared.items():
        cls = metadata.EntryPoint(name, value, registry.ENTRY_POINT_GROUP).load()
        assert issubclass(cls, Agent) and cls.name == name


def test_installed_entry_points_register_the_builtin_agents():
    installed = {ep.name for ep in metadata.entry_points(group=registry.ENTRY_POINT_GROUP)}
    assert set(BUILTIN) <= installed, "reinstall the package (pip install -e .) to refresh its entry points"
    assert set(BUILTIN) <= set(agent_names())


@dataclass
class _PluginConfig:
    stiffness: float = 500.0


class _PluginAgent(Agent):
    """A third-party agent: a constant stiffness (N/m), declared only by an entry point."""

    name = "plugin_constant"
    Config = _PluginConfig

    def train(self, env, budget, seed):
        self._bind(env)
        return {"samples": 0}

    def act(self, obs, info=None):
        b = self._require_binding()
        return b.stiffness_to_action(np.full(b.action_dim, self.config.stiffness))


@pytest.fixture
def plugin(monkeypatch):
    """A package ``thirdparty_vilc`` that declares ``plugin_constant`` and a broken entry point."""
    module = types.ModuleType("thirdparty_vilc")
    module.PluginAgent = _PluginAgent
    monkeypatch.setitem(sys.modules, "thirdparty_vilc", module)
    group = registry.ENTRY_POINT_GROUP
    extra = [
        metadata.EntryPoint("plugin_constant", "thirdparty_vilc:PluginAgent", group),
        metadata.EntryPoint("plugin_broken", "thirdparty_vilc_missing:Agent", group),
    ]
    real = metadata.entry_points

    def entry_points(**kwargs):  # other callers (e.g. fsspec, loaded with tensorboard) get the real answer
        eps = real(**kwargs)
        return list(eps) + extra if kwargs.get("group") == group else eps

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)
    monkeypatch.setattr(registry, "_discovered", False)
    yield
    registry.AGENTS.pop("plugin_constant", None)
    registry._BROKEN.pop("plugin_broken", None)


def test_a_third_party_entry_point_adds_an_agent(plugin):
    with pytest.warns(RuntimeWarning, match="plugin_broken"):
        names = agent_names()
    assert "plugin_constant" in names and set(BUILTIN) <= set(names)
    assert agent_class("plugin_constant") is _PluginAgent
    agent = make_agent("plugin_constant", stiffness=800.0)
    assert isinstance(agent, _PluginAgent) and agent.config.stiffness == 800.0
    with pytest.raises(ValueError, match=r"unknown option.*'k'.*stiffness"):
        make_agent("plugin_constant", k=1.0)


def test_a_broken_entry_point_names_itself_and_spares_the_others(plugin):
    with pytest.warns(RuntimeWarning):
        agent_names()
    with pytest.raises(ImportError, match=r"plugin_broken.*thirdparty_vilc_missing"):
        agent_class("plugin_broken")
    assert agent_class("stiff").name == "stiff"


def test_an_unknown_name_lists_the_valid_agents_including_installed_ones(plugin):
    with pytest.warns(RuntimeWarning):
        agent_names()
    with pytest.raises(UnknownNameError, match=r"unknown agent 'nope'; valid agents are: .*plugin_constant.*stiff"):
        make_agent("nope")
