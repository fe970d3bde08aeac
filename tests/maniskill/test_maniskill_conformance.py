"""Registry-wide conformance on ManiSkill: every VILC-*-v1 id natively, and every vilc/ task that
has a ManiSkill version through the gymnasium wrapper with ``backend="maniskill"``."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from mani_skill.utils.registration import REGISTERED_ENVS

import vilc_tasks  # noqa: F401
from vilc_tasks.maniskill.tasks import TASKS

NATIVE_IDS = sorted(i for i in REGISTERED_ENVS if i.startswith("VILC-"))
WRAPPED_IDS = [i for i in vilc_tasks.TASK_IDS if i.split("/")[1].split("-")[0] in TASKS]


def test_every_maniskill_task_is_registered():
    assert len(NATIVE_IDS) >= len(TASKS) and "VILC-CartesianCompliance-v1" in NATIVE_IDS
    assert not any(i in REGISTERED_ENVS for i in ("VILC-CartesianCompliance-v0",))


@pytest.mark.parametrize("env_id", NATIVE_IDS)
def test_native_make_reset_step_determinism_nan(env_id):
    env = gym.make(env_id)
    env.action_space.seed(0)
    # long enough to reach contact (Push, DrawerOpening): PhysX's contact data must not carry
    # over from one episode to the next
    actions = [env.action_space.sample() for _ in range(20)]

    def run():
        obs, _ = env.reset(seed=5)
        out = [obs.clone()]
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            out.append(obs.clone())
            assert np.isfinite(float(r[0]))
        return out

    first, second = run(), run()
    for x, y in zip(first, second):
        assert x.shape == first[0].shape and bool((x == y).all())
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan, np.float32))
    env.close()


@pytest.mark.parametrize("env_id", WRAPPED_IDS)
def test_wrapped_interface_matches_robosuite(env_id):
    env = gym.make(env_id, backend="maniskill")
    check_env(env.unwrapped, skip_render_check=True)
    rs = gym.make(env_id)  # the robosuite twin: same spaces, layout and info keys
    assert env.observation_space == rs.observation_space and env.action_space == rs.action_space
    assert env.unwrapped.obs_layout == rs.unwrapped.obs_layout

    def run(e):
        obs, _ = e.reset(seed=3)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(3):
            obs, r, term, trunc, info = e.step(rng.uniform(-1, 1, e.action_space.shape).astype(np.float32))
            out.append(np.append(obs, r))
        return out, info

    (a, info), (b, _) = run(env), run(env)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    _, rs_info = run(rs)
    assert set(rs_info) <= set(info)
    assert set(env.unwrapped.episode_metrics()) == set(rs.unwrapped.episode_metrics())
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan, np.float32))
    env.close()
    rs.close()


@pytest.mark.parametrize("env_id", NATIVE_IDS)
def test_visual_observation_modes_see_the_workspace(env_id):
    """Every task has a sensor camera (``base_camera``, 128 x 128), so ManiSkill's visual
    observation modes work: "rgbd" returns a frame that is not blank, "pointcloud" points."""
    env = gym.make(env_id, obs_mode="rgbd")
    try:
        obs, _ = env.reset(seed=0)
        cam = obs["sensor_data"]["base_camera"]
        rgb = cam["rgb"].numpy()
        assert rgb.shape == (1, 128, 128, 3) and cam["depth"].shape == (1, 128, 128, 1)
        assert rgb.std() > 10 and len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50
    finally:
        env.close()
    if env_id == "VILC-Push-v1":
        env = gym.make(env_id, obs_mode="pointcloud")
        try:
            obs, _ = env.reset(seed=0)
            assert obs["pointcloud"]["xyzw"].shape == (1, 128 * 128, 4)
            assert obs["pointcloud"]["rgb"].shape == (1, 128 * 128, 3)
        finally:
            env.close()
