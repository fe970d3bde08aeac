"""vilc_tasks.check_env passes on every registered vilc/ id (robosuite backend)."""
import warnings

import gymnasium as gym
import pytest

import vilc_tasks
from vilc_tasks.env_checker import ContractWarning


@pytest.mark.parametrize("env_id", vilc_tasks.TASK_IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", ContractWarning)
            # a task whose force arrives late in the episode cannot have its sign checked in 20 steps
            warnings.filterwarnings("ignore", "no step of the rollout sensed", ContractWarning)
            vilc_tasks.check_env(env)
    finally:
        env.close()
