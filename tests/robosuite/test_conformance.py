"""Registry-wide conformance: every vilc/ id is tested automatically."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vilc_tasks

IDS = [i for i in gym.registry if i.startswith("vilc/")]


def test_every_task_is_registered():
    assert set(vilc_tasks.TASK_IDS) <= set(IDS) and len(IDS) >= 4


@pytest.fixture(scope="module", params=IDS)
def env(request):
    e = gym.make(request.param)
    yield e
    e.close()


def test_gymnasium_and_sb3_checkers(env):
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)


def test_seeded_determinism(env):
    def run():
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(3)
        traj = [obs]
        for _ in range(8):
            obs, r, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            traj.append(np.append(obs, r))
        return traj

    a, b = run(), run()
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def test_info_contract_and_types(env):
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())
    for key in ("stiffness", "f_ext", "eef_pos", "goal_pos", "deviation"):
        assert key in info
    # translational stiffness; an axis under pure force control (HFMC's z) reports 0
    assert info["stiffness"].shape == (3,) and np.all(info["stiffness"] >= 0) and np.any(info["stiffness"] > 0)
    assert isinstance(r, float) and r <= 0 and not terminated and not truncated
    lay = env.unwrapped.obs_layout
    assert np.allclose(obs[lay["eef_pos"]], info["eef_pos"], atol=1e-5)


def test_nan_action_raises(env):
    env.reset(seed=0)
    bad = np.full(env.action_space.shape, np.nan, dtype=np.float32)
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    env.step(env.action_space.sample())  # the env is still usable: nothing was lost


def test_pure_reward_equals_env_reward(env):
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        nxt, r, *_ = env.step(a)
        assert env.unwrapped.reward_fn(obs.astype(np.float64), a.astype(np.float64), nxt.astype(np.float64)) == r
        obs = nxt


def test_truncates_at_horizon(env):
    env.reset(seed=0)
    n, done = 0, False
    while not done:
        _, _, te, tu, info = env.step(np.zeros(env.action_space.shape, np.float32))
        n += 1
        done = te or tu
    assert tu and not te and "episode_metrics" in info
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.action_space.shape, np.float32))


def test_unknown_keyword_is_named():
    with pytest.raises(TypeError, match="stifness"):
        gym.make("vilc/FallingObject-v0", stifness=3)
    with pytest.raises(ValueError, match="valid backends"):
        gym.make("vilc/Push-v0", backend="pybullet")
