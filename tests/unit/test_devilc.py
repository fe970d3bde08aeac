"""DEVILC on the 1-D impedance toy: it learns a stiffness schedule that beats every fixed
stiffness on the same push, and save / load reproduces its actions exactly."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.devilc import DevilcAgent, policy_forward, policy_size
from vilc_tasks.toys.impedance import ImpedanceToy

#: announced one step ahead: with the sensed force (the simulators') the best two-level stiffness
#: policy is only 10% cheaper than the best fixed one on this pulse (benchmarks/sensing_delay.py)
PUSH = dict(force_profile="step", force=(0.0, 0.0, 10.0), t_on=1.0, t_off=2.0, horizon=30, f_ext_timing="ahead")


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _episode(env, policy, seed=0):
    """Summed cost and commanded stiffness (N/m) per step of one episode."""
    obs, info = env.reset(seed=seed)
    cost, stiffness, forces = 0.0, [], []
    while True:
        action = policy(obs)
        forces.append(float(obs[env.obs_layout["f_ext"]][2]))
        obs, r, terminated, truncated, info = env.step(action)
        cost -= r
        stiffness.append(float(env.action_to_stiffness(action)[0]))
        if terminated or truncated:
            return cost, np.array(stiffness), np.array(forces)


#: Learning claims hold for the median over these training seeds, never on one seed's path
#: (float rounding differs between CPUs and torch's kernel paths, and so does each run).
SEEDS = (0, 1, 2)


def _train(seed):
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    env = ImpedanceToy(dofs=("z",), **PUSH)
    agent = DevilcAgent(search_evals=1000, gp_iterations=100)
    stats = agent.train(env, budget=5 * PUSH["horizon"], seed=seed)
    torch.set_num_threads(before)
    return env, agent, stats


@pytest.fixture(scope="module")
def trained_seeds():
    return [_train(seed) for seed in SEEDS]


@pytest.fixture(scope="module")
def trained(trained_seeds):
    return trained_seeds[0]


def test_learns_to_beat_the_best_fixed_stiffness(trained_seeds):
    """Median over the seeds; measured (seeds 0-4, ATEN_CPU_CAPABILITY avx2 / avx512 / default):
    see docs/testing.md, "Learning tests hold on any x86-64 CPU"."""
    env = trained_seeds[0][0]
    grid = np.geomspace(env.action_low[0], env.action_high[0], 25)
    best_fixed = min(_episode(env, lambda o, k=k: env.stiffness_to_action(np.array([k])))[0] for k in grid)
    cost_ratio, curve_ratio, stiffening = [], [], []
    for env, agent, stats in trained_seeds:
        assert stats["samples"] == 5 * PUSH["horizon"]
        assert stats["episode_kinds"] == ["random", "random", "policy", "policy", "policy"]
        assert len(stats["episode_costs"]) == 5 and stats["gp_points"][-1] == 5 * PUSH["horizon"]
        agent.reset()
        cost, K, f = _episode(env, agent.act)
        cost_ratio.append(cost / best_fixed)
        # learning curve: the policy episodes against the random-stiffness ones
        curve_ratio.append(max(stats["episode_costs"][2:]) / min(stats["episode_costs"][:2]))
        # the schedule the cost asks for: stiff while pushed, compliant otherwise
        stiffening.append(K[f > 0].mean() / K[f == 0].mean())
    assert np.median(cost_ratio) < 0.9, cost_ratio
    assert np.median(curve_ratio) < 0.5, curve_ratio
    assert np.median(stiffening) > 3.0, stiffening


def test_save_load_reproduces_actions_exactly(trained, tmp_path):
    env, agent, _ = trained
    path = tmp_path / "devilc.npz"
    agent.save(path)
    loaded = Agent.load(path, env=env)
    assert isinstance(loaded, DevilcAgent)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    for _ in range(20):
        probe = obs + rng.normal(0.0, 0.05, obs.shape).astype(np.float32)
        np.testing.assert_array_equal(agent.act(probe), loaded.act(probe))
        obs, *_ = env.step(agent.act(obs))
    x = torch.zeros(3, 4, dtype=torch.float64)
    for a, b in zip(agent.gp.predict(x), loaded.gp.predict(x)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_file_for_other_dimensions_is_refused(trained, tmp_path):
    _, agent, _ = trained
    path = tmp_path / "devilc.npz"
    agent.save(path)
    other = ImpedanceToy(dofs=("x", "y"), **PUSH)
    with pytest.raises(ValueError, match="other dimensions.*action_dim 1 vs 2"):
        DevilcAgent.load(path, env=other)
    # A file whose arrays do not fit its own saved dimensions is refused too.
    with np.load(path) as data:
        arrays = dict(data)
    arrays["theta"] = arrays["theta"][:-1]
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(ValueError, match="'theta' has shape"):
        Agent.load(tmp_path / "broken.npz")


def test_training_is_deterministic_given_the_seed():
    env = ImpedanceToy(dofs=("z",), **PUSH)
    small = dict(n_random_episodes=1, search_evals=150, gp_iterations=30, final_search=False)
    a = DevilcAgent(**small)
    b = DevilcAgent(**small)
    stats_a = a.train(env, budget=2 * PUSH["horizon"], seed=7)
    stats_b = b.train(env, budget=2 * PUSH["horizon"], seed=7)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert stats_a["episode_costs"] == stats_b["episode_costs"]
    c = DevilcAgent(**small)
    c.train(env, budget=2 * PUSH["horizon"], seed=8)
    assert not np.array_equal(a.theta, c.theta)


def test_policy_forward_batches_candidates():
    gen = torch.Generator().manual_seed(0)
    theta = torch.randn(4, policy_size(6, 32, 2), generator=gen, dtype=torch.float64)
    x = torch.randn(4, 5, 6, generator=gen, dtype=torch.float64)
    batched = policy_forward(theta, x, 32, 2)
    assert batched.shape == (4, 5, 2) and bool((batched.abs() <= 1).all())
    for p in range(4):
        w1 = theta[p, : 32 * 6].reshape(32, 6)
        b1 = theta[p, 32 * 6: 32 * 7]
        w2 = theta[p, 32 * 7: 32 * 7 + 64].reshape(2, 32)
        b2 = theta[p, 32 * 7 + 64:]
        ref = torch.tanh(torch.tanh(x[p] @ w1.T + b1) @ w2.T + b2)
        torch.testing.assert_close(batched[p], ref)


def test_bad_use_is_rejected():
    with pytest.raises(ValueError, match="unknown option.*valid options"):
        DevilcAgent(hiden=32)
    with pytest.raises(ValueError, match="mc_samples must be an int >= 1"):
        DevilcAgent(mc_samples=0)
    agent = DevilcAgent()
    with pytest.raises(RuntimeError, match="not bound"):
        agent.act(np.zeros(13))
    with pytest.raises(ValueError, match="budget must be a positive"):
        agent.train(ImpedanceToy(), budget=0, seed=0)


def test_rollouts_without_the_observation_noise_spread_less(trained):
    """``include_noise=False`` draws each rollout step from the latent function's variance only:
    the same normal draws then move the sampled states less, so the costs of a stiffness policy
    over many rollouts spread less than with the GP's observation noise added."""
    from vilc_tasks.agents.devilc import rollout_costs

    env, agent, _ = trained
    gp, n, T, S = agent.gp, 1, PUSH["horizon"], 64
    assert bool((gp.noise_var > 0).all())
    gen = torch.Generator().manual_seed(0)
    dtype = gp.dtype
    noise = torch.randn(T, S, 2 * n, generator=gen, dtype=dtype)
    forces = torch.zeros(S, T, n, dtype=dtype)
    forces[:, T // 3: 2 * T // 3] = 10.0
    args = (torch.as_tensor(agent.theta, dtype=dtype)[None], gp, torch.zeros(S, 2 * n, dtype=dtype), forces,
            torch.zeros(S, T, n, dtype=dtype))
    k_range = tuple(torch.as_tensor(np.asarray(k), dtype=dtype) for k in (env.action_low, env.action_high))
    spread = {}
    for include_noise in (True, False):
        per_sample = torch.stack([rollout_costs(*args[:2], args[2][i:i + 1], args[3][i:i + 1], args[4][i:i + 1],
                                                noise[:, i:i + 1], torch.as_tensor(agent.in_offset, dtype=dtype),
                                                torch.as_tensor(agent.in_scale, dtype=dtype), k_range,
                                                agent._step_cost(env), agent.config.hidden, include_noise)[0]
                                  for i in range(S)])
        spread[include_noise] = float(per_sample.std())
    assert spread[False] < spread[True]


def test_goal_input_adds_the_reference_move_to_the_model_and_survives_save_load(tmp_path):
    """``goal_input=True`` gives the GP the goal's change over each step as a fifth input per
    axis; the agent saves and loads with it, and a file of the four-input model is refused."""
    env = ImpedanceToy(dofs=("z",), **PUSH)
    small = dict(n_random_episodes=1, search_evals=150, gp_iterations=30, final_search=True)
    agent = DevilcAgent(goal_input=True, **small)
    agent.train(env, budget=2 * PUSH["horizon"], seed=7)
    assert agent.gp.input_dim == 5
    path = tmp_path / "goal.npz"
    agent.save(path)
    loaded = Agent.load(path, env=env)
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))
    plain = DevilcAgent(**small)
    plain.train(env, budget=2 * PUSH["horizon"], seed=7)
    assert plain.gp.input_dim == 4
    plain.save(tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as data:
        arrays = dict(data)
    goal_agent = DevilcAgent(goal_input=True, **small)
    goal_agent._bind(env)
    with pytest.raises(ValueError, match="expected 5 -> 2"):
        goal_agent._restore_arrays({k: v for k, v in arrays.items() if not k.startswith("__")})
