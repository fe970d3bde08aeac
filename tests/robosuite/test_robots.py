"""Every registered task on every supported robot; Hooke's law on each robot; unsupported robots refused."""
import gymnasium as gym
import numpy as np
import pytest
import robosuite

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.controllers import SINGLE_ARM_ROBOTS, load_config
from vilc_tasks.controllers.vic import stiffness_to_action
from vilc_tasks.robosuite.tasks import TASKS

ROBOTS = list(SINGLE_ARM_ROBOTS)
#: shorter scenes where a task has a size option (the matrix checks that the task runs, not its physics)
FAST = {"WaterFilling": dict(n_particles=20), "WaterPouring": dict(n_particles=20, settle_time=0.3)}

K = np.array([300.0, 500.0, 800.0])  # N/m, per axis
F = np.array([6.0, -8.0, -10.0])  # N, constant push


def test_supported_robots_are_robosuites_single_arm_robots():
    assert set(ROBOTS) == {"Panda", "Sawyer", "UR5e", "IIWA", "Kinova3", "Jaco"}
    assert set(ROBOTS) <= set(robosuite.ALL_ROBOTS)


def finite_obs(obs):
    return all(np.all(np.isfinite(v)) for v in obs.values())


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_task_runs_on_every_robot(task, robot):
    kwargs = dict(FAST.get(task, {}))
    if task == "CartesianCompliance":
        kwargs.update(force_profile="constant", force=F)  # the push below is Hooke's test
    env = robosuite.make(task, robots=robot, horizon=25, **kwargs)
    try:
        obs = env.reset()
        assert finite_obs(obs)
        spec = env.core.spec
        if task == "CartesianCompliance":
            n = 25
            a = np.concatenate([stiffness_to_action(K, spec.k_min, spec.k_max), env.gripper_action()])
        else:
            n = 3
            a = np.concatenate([np.zeros(spec.n_adapted), env.gripper_action()])
        assert a.shape == (env.action_dim,)
        for _ in range(n):
            obs, r, done, info = env.step(a)
            assert finite_obs(obs) and np.isfinite(r)
        assert np.all(np.isfinite(env.vilc_observation()))
        if task == "CartesianCompliance":
            # Hooke's law: the steady-state deflection under the constant push is f / K on each axis
            dev = info["eef_pos"] - info["goal_pos"]
            assert dev == pytest.approx(F / K, rel=0.03), (robot, dev / (F / K))
            assert np.allclose(info["f_ext"], F, atol=0.2), (robot, info["f_ext"])
    finally:
        env.close()


UNSUPPORTED = ["Baxter", "PandaOmron", "GR1FixedLowerBody", "Tiago"]


@pytest.mark.parametrize("robot", UNSUPPORTED)
def test_unsupported_robot_refused_by_load_config(robot):
    with pytest.raises(ValueError, match=rf"{robot}.*not supported.*Panda.*Jaco"):
        load_config("vic", robot=robot)


@pytest.mark.parametrize("robot", UNSUPPORTED)
@pytest.mark.parametrize("task", ["CartesianCompliance", "Push"])
def test_unsupported_robot_refused_by_tasks(task, robot):
    with pytest.raises(ValueError, match=rf"{robot}.*not supported.*Panda.*Jaco"):
        robosuite.make(task, robots=robot)
    with pytest.raises(ValueError, match=rf"{robot}.*not supported.*Panda.*Jaco"):
        gym.make(f"vilc/{task}-v0", robot=robot)


def test_several_robots_refused():
    with pytest.raises(ValueError, match="one robot.*Panda"):
        robosuite.make("Push", robots=["Panda", "Panda"])
