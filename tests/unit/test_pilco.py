"""PILCO on the 1-D force-regulation toy: it learns, beats the default adaptive law, and round-trips."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from vilc_tasks.agents.base import Agent, EnvBinding
from vilc_tasks.agents.baselines import AdaptiveLawAgent
from vilc_tasks.agents.pilco import PILCOAgent
from vilc_tasks.toys.contact import ForceContactToyEnv

# Small model and search so that training on 8 episodes takes seconds.
FAST = dict(n_basis=10, max_points=60, gp_iterations=50, lbfgs_iterations=10, restarts=0)
EVAL_SEEDS = (100, 101, 102)


@pytest.fixture(autouse=True)
def _threads():
    # The moment-matching tensors are small: one thread avoids thread contention.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def evaluate(agent: Agent, env: ForceContactToyEnv, seeds=EVAL_SEEDS) -> float:
    """Mean force MSE (N^2) of ``agent`` over episodes with the given seeds."""
    mse = []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        agent.reset()
        truncated = False
        while not truncated:
            obs, _, _, truncated, info = env.step(agent.act(obs, info))
        mse.append(info["episode_metrics"]["force_mse"])
    return float(np.mean(mse))


#: Learning claims hold for the median over these training seeds, never on one seed's path
#: (float rounding differs between CPUs and torch's kernel paths, and so does each run).
SEEDS = (0, 1, 2)


def _train(seed):
    torch.set_num_threads(1)
    env = ForceContactToyEnv()
    agent = PILCOAgent(**FAST)
    stats = agent.train(env, budget=8 * env.horizon, seed=seed)
    return agent, env, stats


@pytest.fixture(scope="module")
def trained_seeds():
    return [_train(seed) for seed in SEEDS]


@pytest.fixture(scope="module")
def trained(trained_seeds):
    return trained_seeds[0]


def test_toy_follows_the_env_contract():
    env = ForceContactToyEnv()
    check_env(env, skip_render_check=True)
    binding = EnvBinding.from_env(env)
    assert binding.adapted_dofs == ("gamma_p", "gamma_d")
    np.testing.assert_allclose(env.action_to_stiffness(env.adaptive_law_action()), [3e-4, 5e-2], rtol=1e-6)
    obs, _ = env.reset(seed=0)
    for _ in range(env.horizon):
        obs, reward, _, truncated, _ = env.step(env.adaptive_law_action())
    # Pressing down on the surface reads a positive f_ext_z near the desired 3 N.
    assert abs(binding.obs_part(obs, "f_ext")[2] - 3.0) < 0.5
    assert reward == pytest.approx(float(env.reward_fn(obs[None], None, obs[None].astype(np.float64))[0]))
    assert truncated


def test_episode_mode_holds_the_first_action():
    env = ForceContactToyEnv(param_mode="episode")
    obs, _ = env.reset(seed=0)
    first = np.array([-0.5, 0.2], dtype=np.float32)
    env.step(first)
    obs, *_ = env.step(np.array([1.0, -1.0], dtype=np.float32))
    np.testing.assert_allclose(obs[env.obs_layout["force_gains"]], env.action_to_stiffness(first), rtol=1e-6)
    with pytest.raises(ValueError, match="param_mode"):
        ForceContactToyEnv(param_mode="sometimes")


def test_pilco_learns_force_regulation(trained_seeds):
    """Median over the seeds of the learnt policy's force MSE against the hand-set adaptive law
    and against the random episodes (docs/testing.md has the measured ratios)."""
    env = trained_seeds[0][1]
    adaptive = AdaptiveLawAgent()
    adaptive.train(env, budget=1, seed=0)
    adaptive_mse = evaluate(adaptive, env)
    to_adaptive, to_random = [], []
    for agent, env, stats in trained_seeds:
        assert stats["samples"] == 8 * env.horizon
        assert stats["episode_random"] == [True, True] + [False] * 6
        pilco_mse = evaluate(agent, env)
        to_adaptive.append(pilco_mse / adaptive_mse)
        to_random.append(pilco_mse / float(np.mean(stats["episode_force_mse"][:2])))
    assert np.median(to_adaptive) < 0.9, to_adaptive
    assert np.median(to_random) < 0.9, to_random


def test_save_load_reproduces_actions(trained, tmp_path):
    agent, env, _ = trained
    path = tmp_path / "pilco.npz"
    agent.save(path)
    loaded = Agent.load(path, env=env)
    assert isinstance(loaded, PILCOAgent)
    obs, _ = env.reset(seed=7)
    for _ in range(env.horizon):
        a = agent.act(obs)
        np.testing.assert_array_equal(a, loaded.act(obs))
        obs, *_ = env.step(a)
    x = torch.zeros(1, 5, dtype=torch.float64)
    for gp, gp_loaded in zip(agent.models, loaded.models):
        torch.testing.assert_close(gp.predict(x), gp_loaded.predict(x), rtol=0, atol=0)


def test_mismatched_file_is_refused(trained, tmp_path):
    agent, env, _ = trained
    path = tmp_path / "pilco.npz"
    agent.save(path)
    with pytest.raises(ValueError, match="saved for other dimensions"):
        PILCOAgent.load(path, env=_OtherLayoutToy())
    arrays = dict(np.load(path, allow_pickle=False))
    arrays["policy_weights"] = arrays["policy_weights"][:, :-1]
    bad = tmp_path / "bad.npz"
    with open(bad, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ValueError, match="policy_weights"):
        PILCOAgent.load(bad)


class _OtherLayoutToy(ForceContactToyEnv):
    """The toy with one more observation entry, so its layout differs."""

    def __init__(self) -> None:
        super().__init__()
        import gymnasium as gym

        self.obs_layout = {**self.obs_layout, "extra": slice(16, 17)}
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (17,), np.float32)


def test_two_models_linear_policy_and_held_actions_run():
    env = ForceContactToyEnv(horizon=20, sweep_start=1.0, param_mode="episode")
    agent = PILCOAgent(policy="linear", two_models=True, **{**FAST, "lbfgs_iterations": 3})
    stats = agent.train(env, budget=3 * env.horizon, seed=1)
    assert len(agent.models) == 2 and agent.hold_action
    assert np.isfinite(stats["predicted_cost"]).all()
    assert stats["samples"] == 60 and len(stats["predicted_cost"]) == 1
    action = agent.act(env.reset(seed=0)[0])
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)


def test_config_rejects_bad_options():
    with pytest.raises(ValueError, match="policy must be one of"):
        PILCOAgent(policy="mlp")
    with pytest.raises(ValueError, match="unknown option"):
        PILCOAgent(horizont=10)
