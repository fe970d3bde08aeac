"""SAC agent on tiny envs: learning, seeding, persistence, plain control problems, options.

The toy env is a contextual stiffness choice: each step shows a random target
level c in [-1, 1] and rewards -(a - c)^2 for the normalised action a, so the
optimal policy is a = c (return 0) and a policy that ignores c loses about
E[c^2] = 1/3 per step. It follows the vilc env contract (stiffness 100-1000 N/m).
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any, Dict, Optional

import gymnasium as gym
import numpy as np
import pytest

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.registry import make_agent
from vilc_tasks.agents.sac import SACAgent, SACConfig

TOY_ID = "vilc_test/ToyTarget-v0"
HORIZON = 10
SMALL = {"net_arch": (32, 32), "batch_size": 64, "learning_starts": 100, "eval_freq": 0, "torch_threads": 1}


class ToyTargetEnv(gym.Env):
    """Choose the normalised stiffness equal to the shown target level; reward -(a - c)^2."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, extra_obs: int = 0) -> None:
        self.adapted_dofs = ("z",)
        self.action_low, self.action_high = np.array([100.0]), np.array([1000.0])
        self.control_dt = 0.1
        self.obs_layout = {"target": slice(0, 1), "stiffness": slice(1, 2)}
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2 + extra_obs,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def stiffness_to_action(self, stiffness: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(stiffness, dtype=float) - self.action_low) / 900.0 - 1.0

    def action_to_stiffness(self, action: np.ndarray) -> np.ndarray:
        return self.action_low + 0.5 * (np.clip(action, -1.0, 1.0) + 1.0) * 900.0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(self.observation_space.shape, np.float32)
        obs[0], obs[1] = self._c, self._a
        return obs

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self._t, self._a = 0, 0.0
        self._c = float(self.np_random.uniform(-1.0, 1.0))
        return self._obs(), {}

    def step(self, action: np.ndarray):
        self._a = float(np.clip(np.asarray(action, dtype=float)[0], -1.0, 1.0))
        reward = -((self._a - self._c) ** 2)
        self._t += 1
        self._c = float(self.np_random.uniform(-1.0, 1.0))
        return self._obs(), reward, False, self._t >= HORIZON, {}


if TOY_ID not in gym.registry:
    gym.register(TOY_ID, entry_point=ToyTargetEnv)


def mean_return(agent: Agent, env: gym.Env, seeds=range(100, 110)) -> float:
    """Mean return of the agent's deterministic actions over seeded episodes."""
    total = 0.0
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        agent.reset()
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
            total += reward
            done = terminated or truncated
    return total / len(seeds)


def actor_weights(agent: SACAgent) -> Dict[str, np.ndarray]:
    return agent._arrays()


#: Learning claims hold for the median over these training seeds, never on one seed's path
#: (float rounding differs between CPUs and torch's kernel paths, and so does each run).
SEEDS = (0, 1, 2)


def test_sac_learns_the_toy_task_beyond_its_untrained_policy() -> None:
    env = gym.make(TOY_ID)
    before, after, first_eval, last_eval = [], [], [], []
    for seed in SEEDS:
        untrained = SACAgent(**SMALL)
        stats0 = untrained.train(env, budget=SMALL["learning_starts"], seed=seed)
        assert stats0["gradient_steps"] == 0
        trained = SACAgent(**{**SMALL, "eval_freq": 400, "n_eval_episodes": 3})
        stats = trained.train(env, budget=800, seed=seed)
        assert stats["samples"] == 800 and stats["episodes"] == 800 // HORIZON
        assert stats["gradient_steps"] == 800 - SMALL["learning_starts"]
        assert [r["samples"] for r in stats["eval"]] == [400, 800]
        before.append(mean_return(untrained, env))
        after.append(mean_return(trained, env))
        first_eval.append(stats["eval"][0]["mean_return"])
        last_eval.append(stats["eval"][-1]["mean_return"])
    # Ignoring the target costs about HORIZON / 3 = 3.3 per episode; the learnt policy tracks it.
    b, a = np.median(before), np.median(after)
    assert b < -1.5, before
    assert a > -1.0 and a > b + 1.5, (before, after)
    assert np.median(last_eval) > np.median(first_eval), (first_eval, last_eval)


def test_same_seed_same_policy_other_seed_other_policy() -> None:
    options = {**SMALL, "eval_freq": 100, "n_eval_episodes": 1}
    runs = [SACAgent(**options) for _ in range(3)]
    stats = [agent.train(gym.make(TOY_ID), budget=250, seed=seed) for agent, seed in zip(runs, (3, 3, 4))]
    a, b, c = (actor_weights(agent) for agent in runs)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert stats[0] == stats[1]
    assert not all(np.array_equal(a[k], c[k]) for k in a)


def test_save_load_reproduces_actions_and_refuses_other_files(tmp_path: Path) -> None:
    env = gym.make(TOY_ID)
    agent = SACAgent(**SMALL)
    agent.train(env, budget=200, seed=1)
    path = tmp_path / "sac.npz"
    agent.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert "actor.mu.weight" in data.files
    loaded = Agent.load(path, env=env)
    assert isinstance(loaded, SACAgent)
    observations = np.random.default_rng(0).normal(size=(50, 2)).astype(np.float32)
    for obs in observations:
        action = agent.act(obs)
        assert action.shape == (1,) and action.dtype == np.float32 and abs(action[0]) <= 1.0
        np.testing.assert_array_equal(loaded.act(obs), action)

    with pytest.raises(ValueError, match="obs_dim 2 vs 3"):
        SACAgent.load(path, env=gym.make(TOY_ID, extra_obs=1))
    with pytest.raises(ValueError, match=r"expects an observation of shape \(2,\)"):
        loaded.act(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        loaded.act(np.array([np.nan, 0.0]))

    # A file whose actor has other layer widths than its config says is refused by shape.
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    arrays["actor.mu.weight"] = np.zeros((1, 16), np.float32)
    bad = tmp_path / "bad.npz"
    with open(bad, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ValueError, match=r"'actor.mu.weight' has shape \(1, 16\), expected \(1, 32\)"):
        Agent.load(bad)
    meta = json.loads(str(arrays["__meta__"]))
    assert meta["config"]["net_arch"] == [32, 32]


def test_plain_control_problem_without_vilc_attributes(tmp_path: Path) -> None:
    env = gym.make("Pendulum-v1")
    assert SACAgent.why_not_applicable(env) is None
    agent = SACAgent(**{**SMALL, "eval_freq": 100, "n_eval_episodes": 1})
    stats = agent.train(env, budget=200, seed=0)
    assert stats["samples"] == 200 and len(stats["eval"]) == 2
    path = tmp_path / "pendulum.npz"
    agent.save(path)
    with np.load(path, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["action_high"], [2.0])
    loaded = SACAgent.load(path, env=env)
    actions = []
    obs, _ = env.reset(seed=5)
    for _ in range(30):
        action = agent.act(obs)
        np.testing.assert_array_equal(loaded.act(obs), action)
        actions.append(action)
        obs, *_ = env.step(action)
    # Actions are in the env's own units (torque in [-2, 2] N m), not squeezed to [-1, 1].
    actions = np.array(actions)
    assert np.all(np.abs(actions) <= 2.0)
    with pytest.raises(ValueError, match="obs_dim 3 vs 2"):
        SACAgent.load(path, env=gym.make(TOY_ID))


def test_env_without_a_box_action_space_is_refused() -> None:
    env = gym.make("CartPole-v1")
    reason = SACAgent.why_not_applicable(env)
    assert reason is not None and "1-D Box action space" in reason
    with pytest.raises(ValueError, match="cannot run on CartPole-v1"):
        SACAgent().train(env, budget=10, seed=0)


def test_registry_options_and_errors() -> None:
    assert isinstance(make_agent("sac", batch_size=32), SACAgent)
    assert SACAgent(net_arch=[8, 4]).config.net_arch == (8, 4)
    for bad in ({"gamma": 1.5}, {"tau": 0.0}, {"learning_rate": float("nan")}, {"batch_size": 0},
                {"net_arch": ()}, {"net_arch": (16, -1)}, {"eval_freq": -1}, {"device": "gpu7"}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SACConfig(**bad)
    with pytest.raises(ValueError, match="unknown option.*'lr'.*learning_rate"):
        make_agent("sac", lr=1e-3)
    agent = SACAgent()
    with pytest.raises(RuntimeError, match="not bound"):
        agent.act(np.zeros(2))
    with pytest.raises(ValueError, match="budget"):
        agent.train(gym.make(TOY_ID), budget=0, seed=0)


def test_tensorboard_option(tmp_path: Path) -> None:
    agent = SACAgent(**{**SMALL, "tensorboard_log": str(tmp_path / "tb")})
    if importlib.util.find_spec("tensorboard") is None:
        with pytest.raises(ImportError, match="'tensorboard' package"):
            agent.train(gym.make(TOY_ID), budget=20, seed=0)
    else:
        agent.train(gym.make(TOY_ID), budget=120, seed=0)
        assert any((tmp_path / "tb").rglob("events.out.tfevents*"))


def test_progress_bar_counts_the_budget(capsys: pytest.CaptureFixture) -> None:
    SACAgent(**{**SMALL, "progress_bar": True}).train(gym.make(TOY_ID), budget=30, seed=0)
    assert "30/30" in capsys.readouterr().err


def test_interrupted_training_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    """Killed after its first checkpoint, a run resumes there: the evaluations made before the
    crash are kept, the budget is met exactly, and another run's checkpoint is refused."""
    opts = dict(learning_starts=20, eval_freq=40, n_eval_episodes=1, batch_size=32, net_arch=(16,),
                checkpoint=str(tmp_path / "ckpt"), checkpoint_freq=40)
    env = gym.make(TOY_ID)
    step = env.unwrapped.step
    calls = [0]

    def crashing_step(action):
        calls[0] += 1
        if calls[0] == 70:
            raise KeyboardInterrupt
        return step(action)

    env.unwrapped.step = crashing_step
    with pytest.raises(KeyboardInterrupt):
        SACAgent(**opts).train(env, budget=120, seed=0)
    meta = json.loads((tmp_path / "ckpt" / "meta.json").read_text())
    assert meta["samples"] == 40 and len(meta["eval"]) == 1
    env.unwrapped.step = step
    stats = SACAgent(**opts).train(env, budget=120, seed=0)
    assert stats["samples"] == 120
    assert [r["samples"] for r in stats["eval"]] == [40, 80, 120]
    assert stats["eval"][0] == meta["eval"][0]
    with pytest.raises(ValueError, match="another run"):
        SACAgent(**opts).train(env, budget=200, seed=0)


def test_several_env_processes_learn_reproducibly_with_the_budget_kept() -> None:
    """n_envs=2: two env processes, two gradient steps per phase (one per transition, as with
    one env); the same seed gives the same policy, and over the seeds the policy learns the toy."""
    options = {**SMALL, "n_envs": 2, "eval_freq": 400, "n_eval_episodes": 3}
    runs = {seed: SACAgent(**options) for seed in SEEDS}
    stats = {seed: agent.train(gym.make(TOY_ID), budget=800, seed=seed) for seed, agent in runs.items()}
    again = SACAgent(**options)
    assert again.train(gym.make(TOY_ID), budget=800, seed=SEEDS[0]) == stats[SEEDS[0]]
    a, b = actor_weights(runs[SEEDS[0]]), actor_weights(again)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    for s in stats.values():
        assert s["samples"] == 800 and s["episodes"] == 800 // HORIZON
        assert s["gradient_steps"] == 800 - SMALL["learning_starts"]
        assert [r["samples"] for r in s["eval"]] == [400, 800]
    after = [mean_return(agent, gym.make(TOY_ID)) for agent in runs.values()]
    assert np.median(after) > -1.0, after  # ignoring the target costs about 3.3 per episode


def test_several_env_processes_refuse_budgets_they_cannot_keep() -> None:
    with pytest.raises(ValueError, match="multiple of n_envs"):
        SACAgent(**{**SMALL, "n_envs": 3, "eval_freq": 400})
    agent = SACAgent(**{**SMALL, "n_envs": 2})
    with pytest.raises(ValueError, match="budget \\(301\\) must be a multiple of n_envs"):
        agent.train(gym.make(TOY_ID), budget=301, seed=0)
    with pytest.raises(ValueError, match="has none"):
        agent.train(ToyTargetEnv(), budget=200, seed=0)
