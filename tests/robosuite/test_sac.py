"""SAC agent on a real task: FallingObject (30-step episodes, one adapted DoF z)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Tuple

import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.sac import SACAgent

TASK = "vilc/FallingObject-v0"
BUDGET = 300
OPTIONS = {"net_arch": (64, 64), "batch_size": 64, "learning_starts": 100, "eval_freq": 150, "n_eval_episodes": 1}


@pytest.fixture(scope="module")
def env() -> gym.Env:
    env = gym.make(TASK)
    yield env
    env.close()


@pytest.fixture(scope="module")
def trained(env: gym.Env) -> Tuple[SACAgent, Dict[str, Any]]:
    agent = SACAgent(**OPTIONS)
    return agent, agent.train(env, budget=BUDGET, seed=0)


def episode(agent: Agent, env: gym.Env, seed: int) -> Tuple[np.ndarray, np.ndarray]:
    """Observations and actions of one deterministic episode."""
    obs, info = env.reset(seed=seed)
    agent.reset()
    observations, actions, done = [], [], False
    while not done:
        action = agent.act(obs, info)
        observations.append(obs)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return np.array(observations), np.array(actions)


def test_sac_trains_on_the_task_and_evaluates(trained: Tuple[SACAgent, Dict[str, Any]]) -> None:
    agent, stats = trained
    horizon = 30
    assert stats["samples"] == BUDGET
    assert stats["episodes"] == BUDGET // horizon
    assert stats["gradient_steps"] == BUDGET - OPTIONS["learning_starts"]
    assert [r["samples"] for r in stats["eval"]] == [150, 300]
    # Rewards are -cost <= 0; a 30-step episode of finite cost.
    assert all(np.isfinite(r["mean_return"]) and r["mean_return"] <= 0.0 for r in stats["eval"])
    assert agent.binding.task_id == TASK and agent.binding.adapted_dofs == ("z",)


def test_actions_stay_in_bounds_and_survive_save_load(trained, env: gym.Env, tmp_path: Path) -> None:
    agent, _ = trained
    observations, actions = episode(agent, env, seed=7)
    assert actions.shape == (30, 1) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    path = tmp_path / "sac_falling_object.npz"
    agent.save(path)
    loaded = Agent.load(path, env=env)
    assert isinstance(loaded, SACAgent)
    np.testing.assert_array_equal(np.array([loaded.act(o) for o in observations]), actions)
    # The loaded agent replays the same episode: same actions, hence the same observations.
    replay_obs, replay_actions = episode(loaded, env, seed=7)
    np.testing.assert_array_equal(replay_actions, actions)
    np.testing.assert_array_equal(replay_obs, observations)


def test_env_of_other_dimensions_is_refused(trained, tmp_path: Path) -> None:
    agent, _ = trained
    path = tmp_path / "sac.npz"
    agent.save(path)
    push = gym.make("vilc/Push-v0")
    try:
        with pytest.raises(ValueError, match=r"saved for other dimensions than vilc/Push-v0.*action_dim 1 vs 2"):
            SACAgent.load(path, env=push)
    finally:
        push.close()
