"""vilc_tasks.check_env passes on every vilc/ task that has a ManiSkill version (``backend="maniskill"``)."""
import warnings

import gymnasium as gym
import pytest

import vilc_tasks
from vilc_tasks.env_checker import ContractWarning
from vilc_tasks.maniskill.tasks import TASKS

IDS = [i for i in vilc_tasks.TASK_IDS if i.split("/")[1].split("-")[0] in TASKS]


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_on_maniskill(env_id):
    env = gym.make(env_id, backend="maniskill")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", ContractWarning)
            warnings.filterwarnings("ignore", "no step of the rollout sensed", ContractWarning)
            vilc_tasks.check_env(env)
    finally:
        env.close()
