"""SAC fine-tuning from a saved agent, the common-interface wrapper and the toy's per-step
training push, on the impedance toy and a contextual toy."""
from __future__ import annotations

from typing import Any, Dict, Optional

import gymnasium as gym
import numpy as np
import pytest
import torch

from vilc_tasks.agents.pets import PETSAgent
from vilc_tasks.agents.sac import SACAgent
from vilc_tasks.toys.impedance import ImpedanceToy
from vilc_tasks.wrappers import CommonStiffness

SMALL = {"net_arch": (32, 32), "batch_size": 64, "learning_starts": 100, "eval_freq": 0, "torch_threads": 1}


class Target(gym.Env):
    """Choose the normalised stiffness equal to the shown level c (reward -(a - c)^2)."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, horizon: int = 10) -> None:
        self.adapted_dofs = ("z",)
        self.action_low, self.action_high = np.array([100.0]), np.array([1000.0])
        self.obs_layout = {"target": slice(0, 1)}
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.horizon = horizon

    def stiffness_to_action(self, K):
        return 2.0 * (np.asarray(K, dtype=float) - 100.0) / 900.0 - 1.0

    def action_to_stiffness(self, a):
        return 100.0 + 0.5 * (np.clip(a, -1.0, 1.0) + 1.0) * 900.0

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self._t, self._c = 0, float(self.np_random.uniform(-1, 1))
        return np.array([self._c], np.float32), {}

    def step(self, action):
        r = -(float(np.clip(action[0], -1, 1)) - self._c) ** 2
        self._t += 1
        self._c = float(self.np_random.uniform(-1, 1))
        return np.array([self._c], np.float32), r, False, self._t >= self.horizon, {}


def _mean_return(agent, env, seeds=range(50, 56)) -> float:
    total = 0.0
    for s in seeds:
        obs, _ = env.reset(seed=s)
        done = False
        while not done:
            obs, r, te, tu, _ = env.step(agent.act(obs))
            total += r
            done = te or tu
    return total / len(seeds)


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    agent = SACAgent(**SMALL)
    agent.train(Target(), budget=800, seed=0)
    path = tmp_path_factory.mktemp("sac") / "sac.npz"
    agent.save(path)
    return path


def test_loaded_agent_continues_training_on_a_new_env(pretrained):
    new_env = Target(horizon=20)  # another env with the same spaces
    loaded = SACAgent.load(pretrained, env=new_env)
    before = _mean_return(loaded, new_env)
    assert before > -2.0  # the pretrained policy already tracks c (ignoring c loses ~6.7 per episode)
    # warm-up only (no gradient step): the policy is exactly the loaded one
    stats = loaded.train(new_env, budget=SMALL["learning_starts"], seed=1)
    assert stats["fine_tuned"] and stats["gradient_steps"] == 0 and stats["samples"] == 100
    reference = SACAgent.load(pretrained)
    for c in np.linspace(-1, 1, 7):
        np.testing.assert_array_equal(loaded.act(np.array([c], np.float32)), reference.act(np.array([c], np.float32)))
    # fine-tuning for a short budget stays near the pretrained return; from scratch it is far worse
    tuned = SACAgent.load(pretrained)
    tuned.train(new_env, budget=200, seed=1)
    scratch = SACAgent(**SMALL)
    assert not scratch.train(new_env, budget=200, seed=1)["fine_tuned"]
    assert _mean_return(tuned, new_env) > -2.0 > _mean_return(scratch, new_env)


def test_init_from_and_saved_critics(pretrained, tmp_path):
    with np.load(pretrained) as data:
        assert any(k.startswith("critic.") for k in data.files) and "log_ent_coef" in data.files
        arrays = {k: np.array(data[k]) for k in data.files}
    agent = SACAgent(**SMALL, init_from=str(pretrained))
    stats = agent.train(Target(), budget=SMALL["learning_starts"], seed=2)
    assert stats["fine_tuned"]
    ref = SACAgent.load(pretrained)
    np.testing.assert_array_equal(agent.act(np.array([0.3], np.float32)), ref.act(np.array([0.3], np.float32)))
    # a file without critics (earlier format) still loads and fine-tunes with fresh critics
    old = tmp_path / "old.npz"
    with open(old, "wb") as fh:
        np.savez(fh, **{k: v for k, v in arrays.items() if not k.startswith("critic.") and k != "log_ent_coef"})
    assert SACAgent.load(old).train(Target(), budget=120, seed=0)["fine_tuned"]
    with pytest.raises(ValueError, match="cannot fine-tune"):
        SACAgent.load(pretrained).train(ImpedanceToy(dofs=("z",)), budget=120, seed=0)
    with pytest.raises(ValueError, match="init_from"):
        SACAgent(**SMALL, init_from=str(tmp_path / "missing.npz")).train(Target(), budget=120, seed=0)


def test_sac_fine_tunes_through_the_wrapper_across_toys(tmp_path):
    source = CommonStiffness(ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", horizon=10))
    target = CommonStiffness(ImpedanceToy(dofs=("z",), force_profile="constant", force=(0.0, 0.0, 10.0), horizon=10))
    agent = SACAgent(**SMALL)
    agent.train(source, budget=120, seed=0)
    path = tmp_path / "sac.npz"
    agent.save(path)
    stats = SACAgent.load(path, env=target).train(target, budget=120, seed=0)
    assert stats["fine_tuned"] and stats["samples"] == 120


def test_sac_with_save_data_carries_its_replay_buffer_through_the_file(tmp_path):
    """Chunked fine-tuning: the file holds the transitions, and training from it starts with
    them in the replay buffer (oldest first), then adds the new ones."""
    agent = SACAgent(**SMALL, save_data=True)
    agent.train(Target(), budget=130, seed=0)
    first = agent._data
    assert first is not None and len(first["rewards"]) == 130
    path = tmp_path / "chunk1.npz"
    agent.save(path)
    again = SACAgent.from_model(str(path), **SMALL, save_data=True)
    again.train(Target(), 0, 0)
    np.testing.assert_array_equal(again._data["observations"], first["observations"])
    again.train(Target(), budget=110, seed=1)
    both = again._data
    assert len(both["rewards"]) == 240
    for key in ("observations", "actions", "rewards", "next_observations"):
        np.testing.assert_array_equal(both[key][:130], first[key])
    # without save_data neither the agent nor its file keeps them
    plain = SACAgent(**SMALL)
    plain.train(Target(), budget=110, seed=0)
    plain.save(tmp_path / "plain.npz")
    assert plain._data is None and not any(k.startswith("data.") for k in np.load(tmp_path / "plain.npz").files)


def test_wrapper_reward_fn_is_batched_for_numpy_and_torch_and_matches_the_task():
    env = CommonStiffness(ImpedanceToy(dofs=("x", "z"), force_profile="sinusoid", force=(5.0, 0.0, 5.0), horizon=8),
                          k_min=10.0, k_max=3000.0)  # other bounds than the task's: actions are re-mapped
    task = env.task_env
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    obs_seen, actions, next_seen = [], [], []
    for _ in range(8):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        nobs, r, *_ = env.step(a)
        K = env.action_to_stiffness(a)
        np.testing.assert_allclose(nobs[12:], [np.clip(K[0], 20, 2000), 1000.0, np.clip(K[2], 20, 2000)], rtol=1e-5)
        assert r == pytest.approx(float(env.reward_fn(obs.astype(float), a.astype(float), nobs.astype(float))),
                                  rel=1e-5)
        obs_seen.append(obs), actions.append(a), next_seen.append(nobs)
        obs = nobs
    o, a, n = (np.array(x, dtype=float) for x in (obs_seen, actions, next_seen))
    r_np = env.reward_fn(o, a, n)
    r_t = env.reward_fn(torch.as_tensor(o), torch.as_tensor(a), torch.as_tensor(n))
    np.testing.assert_allclose(r_t.numpy(), r_np, rtol=1e-12)
    assert env.unwrapped is env and task.task_spec.name == "ImpedanceToy"


def test_toy_train_push_draws_every_control_step_without_a_period():
    env = ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", period=None, horizon=12)
    obs, _ = env.reset(seed=0)
    f, g = [obs[env.obs_layout["f_ext"]]], [obs[env.obs_layout["goal_pos"]]]
    for _ in range(12):
        obs, *_ = env.step(np.zeros(3, np.float32))
        f.append(obs[env.obs_layout["f_ext"]]), g.append(obs[env.obs_layout["goal_pos"]])
    f, g = np.array(f)[1:], np.array(g)[1:]  # observation k reads the draw of step k - 1
    assert np.all(np.abs(np.diff(f, axis=0)) > 0) and np.all(np.abs(np.diff(g, axis=0)) > 0)
    assert np.all(np.abs(f) <= 20.0) and np.all(np.abs(g) <= 0.1)


def test_pets_plans_on_the_wrapped_tasks_own_reward():
    """Through CommonStiffness the held axes keep the task's fixed stiffness; PETS's planning
    reward is the task's reward (the wrapper's), not one that charges all three axes."""
    env = CommonStiffness(ImpedanceToy(dofs=("z",), force_profile="constant", force=(0.0, 0.0, 10.0), horizon=6))
    agent = PETSAgent(hidden=(8,), population=10, elites=2, iterations=1, particles=5, max_epochs=1)
    agent.train(env, budget=6, seed=0)
    obs, _ = env.reset(seed=1)
    a = np.array([0.3, -0.9, 0.5], dtype=np.float32)
    nobs, r, *_ = env.step(a)
    planned = agent.reward_fn(torch.as_tensor(obs[None], dtype=torch.float64),
                              torch.as_tensor(a[None], dtype=torch.float64),
                              torch.as_tensor(nobs[None], dtype=torch.float64))
    assert float(planned[0]) == pytest.approx(r, rel=1e-5)
