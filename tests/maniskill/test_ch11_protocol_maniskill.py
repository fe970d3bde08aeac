"""Chapter-11 protocol on the ManiSkill backend: the training mode's per-step draws and the
q_mode cost option, through the gymnasium interface."""
import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401
from vilc_tasks import CommonStiffness


def test_train_mode_per_step_and_hold_on_maniskill():
    for period, changes in ((None, 5), (1.0, 0)):
        env = gym.make("vilc/CartesianCompliance-v0", backend="maniskill", force_profile="train",
                       resample_period=period)
        lay = env.unwrapped.obs_layout
        obs, _ = env.reset(seed=0)
        home = obs[lay["goal_pos"]]
        pushes, goals = [], []
        for _ in range(6):
            obs, *_, info = env.step(np.zeros(3, np.float32))
            pushes.append(info["external_force"]), goals.append(obs[lay["goal_pos"]])
        pushes, goals = np.array(pushes), np.array(goals)
        assert np.all(np.abs(pushes) <= 20.0) and np.all(np.abs(goals - home) <= 0.1 + 1e-6)
        assert int(np.sum(np.any(np.diff(pushes, axis=0) != 0, axis=1))) == changes
        assert int(np.sum(np.any(np.diff(goals, axis=0) != 0, axis=1))) == changes
        env.close()


@pytest.mark.parametrize("q_mode", ["constant", "linear"])
def test_reward_is_the_pure_reward_under_each_q_mode_on_maniskill(q_mode):
    env = CommonStiffness(gym.make("vilc/Push-v0", backend="maniskill", q_mode=q_mode, horizon=8))
    assert env.weights.q_mode == q_mode
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    for _ in range(8):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        nobs, r, te, tu, info = env.step(a)
        assert r == pytest.approx(float(env.reward_fn(obs.astype(float), a.astype(float), nobs.astype(float))),
                                  rel=1e-6)
        obs = nobs
    assert info["episode_metrics"]["q_growth_per_m"] == (100.0 if q_mode == "linear" else 0.0)
    env.close()
