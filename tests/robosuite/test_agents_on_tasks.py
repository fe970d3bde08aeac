"""Learning agents on the real robosuite tasks, with tiny budgets: PETS on force tracking (its
planned reward is the env's), PILCO's two phase models and both gain modes on the sweep, DEVILC
on its thesis tasks with a budget counted in episodes. Functional checks, no learning claims."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import vilc_tasks  # noqa: F401  (registers the envs)
from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.devilc import DevilcAgent
from vilc_tasks.agents.pets import PETSAgent
from vilc_tasks.agents.pilco import PILCOAgent

SWEEPS = ("vilc/SweepForceTracking-v0", "vilc/SweepForceTracking-HFMC-v0")
TINY_PETS = dict(hidden=(16, 16), ensemble_size=2, particles=2, population=16, elites=4, iterations=2, horizon=2,
                 max_epochs=2)
TINY_PILCO = dict(n_basis=5, max_points=40, gp_iterations=10, lbfgs_iterations=2, restarts=0, horizon=20,
                  random_episodes=1, budget_unit="episodes")
TINY_DEVILC = dict(n_random_episodes=1, mc_samples=2, gp_iterations=5, cma_max_iter=2, cma_popsize=8,
                   cma_restarts=0, search_evals=16, final_search=False, budget_unit="episodes")


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _as_tensor(rows):
    return torch.as_tensor(np.array(rows), dtype=torch.float32)


@pytest.mark.parametrize("task", SWEEPS)
def test_pets_trains_on_force_tracking_and_plans_on_the_env_reward(task, tmp_path):
    env = gym.make(task)
    assert PETSAgent.why_not_applicable(env) is None
    agent = PETSAgent(**TINY_PETS)
    stats = agent.train(env, budget=60, seed=0)  # one random episode (50 steps), one planned
    assert stats["samples"] == 60 and stats["episodes"] == 2
    obs, _ = env.reset(seed=5)
    agent.reset()
    rows = []
    for _ in range(6):
        action = agent.act(obs)
        assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1.0)
        nxt, r, *_ = env.step(action)
        rows.append((obs, action, nxt, r))
        obs = nxt
    o, a, n, r = zip(*rows)
    assert np.ptp(r) > 0  # the transitions differ: the comparison below is not of constants
    planned = agent.reward_fn(_as_tensor(o), _as_tensor(a), _as_tensor(n)).numpy()
    np.testing.assert_allclose(planned, r, rtol=1e-5, atol=1e-6)
    # The file's binding rebuilds the same reward: a loaded agent plans on the same objective.
    agent.save(tmp_path / "pets.npz")
    loaded = Agent.load(tmp_path / "pets.npz", env=env)
    np.testing.assert_allclose(loaded.reward_fn(_as_tensor(o), _as_tensor(a), _as_tensor(n)).numpy(), r,
                               rtol=1e-5, atol=1e-6)
    env.close()


@pytest.mark.parametrize("param_mode", ["episode", "step"])
def test_pilco_two_models_both_get_data_on_the_sweep_in_either_gain_mode(param_mode):
    env = gym.make("vilc/SweepForceTracking-v0", param_mode=param_mode)  # the env's own mode matches
    agent = PILCOAgent(two_models=True, param_mode=param_mode, **TINY_PILCO)
    stats = agent.train(env, budget=2, seed=0)
    assert stats["episodes"] == 2 and stats["samples"] == 2 * 50
    assert stats["hold_action"] is (param_mode == "episode")
    # The task reports phases 1 (contact) and 2 (sweep): each model gets the steps of its phase.
    assert agent.contact_phase == 1.0 and len(agent.models) == 2
    (points,) = stats["model_points"]
    assert points[0] >= 2 and points[1] >= 2 and sum(points) == 50
    obs, _ = env.reset(seed=3)
    agent.reset()
    actions = []
    for _ in range(4):
        actions.append(agent.act(obs))
        obs, *_ = env.step(actions[-1])
    actions = np.array(actions)
    assert np.all(np.abs(actions) <= 1.0)
    if param_mode == "episode":
        assert (actions == actions[0]).all()
    else:  # state feedback: the gains follow the contact state
        assert np.ptp(actions, axis=0).max() > 0
    env.close()


def test_pilco_follows_the_sweep_envs_default_of_held_gains():
    env = gym.make("vilc/SweepForceTracking-v0")  # param_mode "episode" by default
    with pytest.raises(ValueError, match="param_mode='step'.*holds the first action"):
        PILCOAgent(param_mode="step", **TINY_PILCO).train(env, 1, 0)
    stats = PILCOAgent(**TINY_PILCO).train(env, 1, 0)
    assert stats["hold_action"] is True
    env.close()


@pytest.mark.parametrize("task", ["FallingObject", "Push", "WaterFilling", "WaterPouring"])
def test_devilc_runs_on_its_tasks_with_a_budget_in_episodes(task):
    env = gym.make(f"vilc/{task}-v0", horizon=12)
    assert DevilcAgent.why_not_applicable(env) is None
    episodes = 3 if task == "FallingObject" else 2
    stats = DevilcAgent(**TINY_DEVILC).train(env, episodes, seed=0)
    assert stats["episodes"] == episodes and len(stats["episode_costs"]) == episodes
    assert stats["samples"] == 12 * episodes  # whole episodes, not a step count
    assert stats["episode_kinds"] == ["random"] + ["policy"] * (episodes - 1)
    env.close()


def test_tuned_and_oracle_on_a_real_push_the_oracle_replaying_its_plan_exactly():
    """robosuite reproduces an episode from its reset seed, so the oracle's planned episode is
    the one the leaderboard records, and it costs no more than the tuned constant it starts from."""
    from vilc_tasks.agents import make_agent
    from vilc_tasks.bench.episodes import run_episode

    env = gym.make("vilc/CartesianCompliance-v0", horizon=15, force_profile="pulses", frequency=1.0)
    tuned = make_agent("tuned", grid=3, refine=1, refine_axis=0, search_episodes=1)
    stats = tuned.train(env, 0, seed=0)
    assert len(stats["search"]) == 4 and stats["samples"] == 4 * 15
    k_min, k_max = env.unwrapped.action_low, env.unwrapped.action_high
    assert np.all(tuned.stiffness >= k_min) and np.all(tuned.stiffness <= k_max)
    oracle = make_agent("oracle", max_evals=4, tuned=dict(grid=3, refine=1, refine_axis=0, search_episodes=1))
    oracle.train(env, 0, seed=0)
    obs, _ = env.reset(seed=3)
    oracle.reset()  # an episode it did not plan: it plays its tuned constant, the same search's
    assert np.allclose(oracle.binding.action_to_stiffness(oracle.act(obs)), tuned.stiffness, rtol=1e-5)
    episode, _ = run_episode(oracle, env, 1_000_000, max_steps=100)
    plan = episode["plan"]
    assert plan["evaluations"] == 3  # the tuned constant twice, the quasi-static schedule once
    assert episode["return"] == pytest.approx(plan["planned_return"], abs=1e-9)
    assert episode["return"] >= plan["tuned_return"]
