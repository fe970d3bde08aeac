"""robosuite's own conventions on every registered task: ``seed=``, ``GymWrapper``,
``reward_scale`` / ``reward_shaping`` / ``use_object_obs``."""
import gymnasium as gym
import numpy as np
import pytest
import robosuite
from robosuite.wrappers import GymWrapper

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.robosuite.tasks import TASKS

SEED = 11
#: shorter scenes where a task has a size option
FAST = {"WaterFilling": dict(n_particles=30), "WaterPouring": dict(n_particles=30, settle_time=0.3)}


def make(task, **kwargs):
    return robosuite.make(task, robots="Panda", **{**FAST.get(task, {}), **kwargs})


@pytest.fixture(scope="module", params=sorted(TASKS))
def twins(request):
    """Two envs of one task built with the same seed, untouched until the first test uses them."""
    a, b = make(request.param, seed=SEED), make(request.param, seed=SEED)
    yield a, b
    a.close()
    b.close()


def assert_same_obs(x, y):
    assert x.keys() == y.keys()
    for k in x:
        assert np.array_equal(x[k], y[k]), k


def test_native_seed_gives_same_model_resets_and_steps(twins):
    a, b = twins
    assert a.model.get_xml() == b.model.get_xml()
    assert a.sim.model.get_xml() == b.sim.model.get_xml()  # with the parameters drawn at reset
    for _ in range(2):  # the second reset draws on from the seeded generators
        assert_same_obs(a.reset(), b.reset())
        assert a.sim.model.get_xml() == b.sim.model.get_xml()
        # the task's own generator follows robosuite's: equal states after equal draws
        assert a.core.rng.bit_generator.state == b.core.rng.bit_generator.state
        rng = np.random.default_rng(0)
        for _ in range(7):  # past t = 0.5 s, where the falling objects and the water start
            act = rng.uniform(-1, 1, a.action_dim)
            oa, ra, da, ia = a.step(act)
            ob, rb, db, ib = b.step(act)
            assert_same_obs(oa, ob)
            assert ra == rb and da == db


GYM_WRAPPER_BOX = pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")  # robosuite's float64 Box


@GYM_WRAPPER_BOX
def test_gym_wrapper_round_trip(twins):
    """robosuite's GymWrapper wraps the task; both twins get the same calls, so they stay equal."""
    wa, wb = GymWrapper(twins[0]), GymWrapper(twins[1])
    env = wa.env
    assert wa.keys == ["object-state", "robot0_proprio-state"]
    obs, _ = wa.reset()
    assert np.array_equal(obs, wb.reset()[0])
    assert obs.shape == wa.observation_space.shape
    n = env.core.spec.obs_dim
    for _ in range(3):
        act = wa.action_space.sample()
        obs, r, terminated, truncated, info = wa.step(act)
        assert np.array_equal(obs, wb.step(act)[0])
        assert obs.shape == wa.observation_space.shape and np.all(np.isfinite(obs))
        assert np.isfinite(r) and r <= 0 and "stiffness" in info
        # the object part is the task's flat observation
        assert np.array_equal(obs[:n], env.vilc_observation().astype(np.float64))


def test_seed_changes_the_draws():
    """Different seeds draw different cube masses (Push) and drawer friction (DrawerOpening, in the model XML)."""
    masses = [make("Push", seed=s).cube_mass for s in (SEED, SEED, SEED + 1)]
    assert masses[0] == masses[1] != masses[2]
    xmls = [make("DrawerOpening", seed=s).sim.model.get_xml() for s in (SEED, SEED + 1)]
    assert xmls[0] != xmls[1]


def test_gym_adapter_seed_also_seeds_robot_initialization_noise():
    env = gym.make("vilc/CartesianCompliance-v0", initialization_noise={"magnitude": 0.05, "type": "gaussian"})
    first = env.reset(seed=4)[0]
    assert np.array_equal(first, env.reset(seed=4)[0])
    assert not np.allclose(first, env.reset(seed=5)[0], atol=1e-3)
    env.close()


@pytest.mark.parametrize("task", ["CartesianCompliance", "SweepForceTracking"])
def test_reward_scale_multiplies_the_reward(task):
    """In the gymnasium adapter's reward and in robosuite's step reward alike; None is unscaled."""
    base, scaled = gym.make(f"vilc/{task}-v0"), gym.make(f"vilc/{task}-v0", reward_scale=2.5)
    assert base.unwrapped.sim_env.reward_scale is None and scaled.unwrapped.sim_env.reward_scale == 2.5
    base.reset(seed=0)
    scaled.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(4):
        a = rng.uniform(-1, 1, base.action_space.shape).astype(np.float32)
        r0, r1 = base.step(a)[1], scaled.step(a)[1]
        assert r0 < 0 and r1 == pytest.approx(2.5 * r0, rel=1e-9)
        assert scaled.unwrapped.sim_env.reward() == pytest.approx(2.5 * base.unwrapped.sim_env.reward(), rel=1e-9)
    base.close()
    scaled.close()


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "big"])
def test_bad_reward_scale_refused(bad):
    with pytest.raises(ValueError, match="reward_scale"):
        robosuite.make("Push", robots="Panda", reward_scale=bad)


def test_sparse_reward_refused():
    with pytest.raises(ValueError, match="reward_shaping must be True"):
        robosuite.make("Push", robots="Panda", reward_shaping=False)


@GYM_WRAPPER_BOX
def test_use_object_obs_false_leaves_the_task_observation_out():
    env = robosuite.make("FallingObject", robots="Panda", use_object_obs=False, reward_shaping=True)
    obs = env.reset()
    assert env.use_object_obs is False
    assert "task_obs" not in obs and "object-state" not in obs and "robot0_proprio-state" in obs
    wrapped = GymWrapper(env)
    flat, _ = wrapped.reset()
    assert wrapped.keys == ["robot0_proprio-state"]
    assert flat.shape == obs["robot0_proprio-state"].shape == wrapped.observation_space.shape
    env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_robosuite_camera_observations_work_on_every_task(task):
    """robosuite's own camera observations (offscreen EGL): the frame is in the observation dict
    beside the task's state, and it is not blank."""
    env = robosuite.make(task, has_offscreen_renderer=True, use_camera_obs=True, camera_names="frontview",
                         camera_heights=64, camera_widths=64)
    try:
        env.reset()
        obs, *_ = env.step(np.zeros(env.action_dim))
        image = obs["frontview_image"]
        assert image.shape == (64, 64, 3) and image.dtype == np.uint8
        assert image.std() > 10 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50
        assert "task_obs" in obs
    finally:
        env.close()
