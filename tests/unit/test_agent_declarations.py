"""What an agent class declares for the leaderboard, and the protocol methods those declarations
name: binding, reuse of a learnt file, continued training, checkpoints (on the toys)."""
from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.pets import PETSAgent
from vilc_tasks.agents.registry import agent_class, agent_names, agents_where, make_agent
from vilc_tasks.agents.rollout import BUDGET_UNITS
from vilc_tasks.toys.impedance import ImpedanceToy

SMALL = {"hidden": (16,), "population": 20, "elites": 4, "iterations": 2, "particles": 5, "max_epochs": 2}
#: each declaration and the method it promises
PROMISES = {"transfers": "from_model", "fine_tunes": "continue_from", "checkpoints": "use_checkpoint",
            "explores": "explore_act", "privileged": "plan_episode"}


def toy() -> ImpedanceToy:
    return ImpedanceToy(dofs=("z",), force_profile="step", horizon=20)


@pytest.mark.parametrize("name", agent_names())
def test_every_declaration_comes_with_its_method(name: str) -> None:
    cls = agent_class(name)
    assert cls.budget_units and set(cls.budget_units) <= set(BUDGET_UNITS)
    for flag, method in PROMISES.items():
        overrides = inspect.getattr_static(cls, method) is not inspect.getattr_static(Agent, method)
        assert getattr(cls, flag) == overrides, (f"{name}: {flag} is {getattr(cls, flag)}, "
                                                 f"{method} overridden: {overrides}")


def test_the_builtin_declarations() -> None:
    assert agents_where("planner") == ("mpvic", "pets")
    assert agents_where("transfers") == ("mpvic", "pets", "sac")
    assert agents_where("fine_tunes") == ("pets", "sac")
    assert agents_where("checkpoints") == ("mpvic", "pets", "sac")
    assert agents_where("privileged") == ("oracle",)
    assert {n for n in agent_names() if not agent_class(n).learns} == {"adaptive", "compliant", "fixed",
                                                                         "force_scheduled", "stiff"}
    assert make_agent("pilco", budget_unit="episodes").budget_unit == "episodes"
    assert make_agent("devilc").budget_unit == "steps" and make_agent("pets").budget_unit == "steps"
    assert make_agent("sac", learning_starts=70).warmup_steps == 70 and make_agent("pets").warmup_steps == 0


def test_an_agent_that_declares_nothing_refuses_the_methods() -> None:
    stiff = make_agent("stiff")
    for call in (lambda: type(stiff).from_model("x.npz"), lambda: type(stiff).continue_from("x.npz"),
                 lambda: stiff.use_checkpoint("x"), lambda: stiff.explore_act(np.zeros(3))):
        with pytest.raises(TypeError, match="does not declare"):
            call()


@pytest.mark.parametrize("name", agents_where("checkpoints"))
def test_use_checkpoint_is_the_checkpoint_option(name: str, tmp_path) -> None:
    agent = make_agent(name)
    agent.use_checkpoint(tmp_path / "run")
    expected = make_agent(name, checkpoint=str(tmp_path / "run")).config
    assert dataclasses.asdict(agent.config) == dataclasses.asdict(expected)


def test_bind_acts_with_the_file_and_reports_what_a_train_of_nothing_did(tmp_path) -> None:
    env = toy()
    source = PETSAgent(**SMALL)
    source.train(env, 40, 0)
    source.save(tmp_path / "pets.npz")
    bound = PETSAgent.from_model(str(tmp_path / "pets.npz"), **SMALL)
    stats = bound.bind(env, 0)
    assert stats == PETSAgent.from_model(str(tmp_path / "pets.npz"), **SMALL).train(env, 0, 0)
    assert stats["samples"] == 0 and stats["fine_tuned_from"] == str(tmp_path / "pets.npz")
    obs, info = env.reset(seed=5)
    assert np.array_equal(bound.act(obs, info), source.act(obs, info))
    # continue_from: the next train goes on from the file, and the file it writes keeps its data
    tuned = PETSAgent.continue_from(str(tmp_path / "pets.npz"), **SMALL)
    assert tuned.config.save_data and tuned.config.init_from == str(tmp_path / "pets.npz")
    assert tuned.train(env, 20, 1)["prior_samples"] == 0  # the source kept no transitions


@pytest.mark.parametrize("cls_name", ["pets", "mpvic"])
def test_a_train_resumed_after_its_last_checkpoint_records_what_an_uninterrupted_one_does(cls_name, tmp_path,
                                                                                          monkeypatch) -> None:
    """A run killed after its last episode's checkpoint (in the final fit) resumes to the same
    statistics, fits counted across the interruption: the leaderboard's records of a killed and
    rerun entry are then those of an uninterrupted one."""
    cls = agent_class(cls_name)
    env = ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", horizon=20) if cls_name == "mpvic" else toy()
    options = dict(SMALL, **({"explore_particles": 5} if cls_name == "mpvic" else {}))
    whole = cls(**options).train(env, 40, 0)
    real, calls = cls._fit, []

    def killed_in_the_final_fit(self, data, seed):
        calls.append(sum(len(d[0]) for d in data))
        if len(calls) == 2:  # the fit on all 40 steps after the last episode
            raise KeyboardInterrupt
        return real(self, data, seed)

    monkeypatch.setattr(cls, "_fit", killed_in_the_final_fit)
    agent = cls(**options)
    agent.use_checkpoint(tmp_path / "run.npz")
    with pytest.raises(KeyboardInterrupt):
        agent.train(env, 40, 0)
    assert calls == [20, 40] and (tmp_path / "run.npz").exists()
    monkeypatch.setattr(cls, "_fit", real)
    again = cls(**options)
    again.use_checkpoint(tmp_path / "run.npz")
    resumed = again.train(env, 40, 0)
    drop = {"fit_seconds"}
    assert {k: v for k, v in resumed.items() if k not in drop} == {k: v for k, v in whole.items() if k not in drop}
    assert resumed["fits"] == whole["fits"] == 2
