"""Our control modes on every Panda arm agent ManiSkill registers, in a ManiSkill task that
defaults to it: the arm runs our controller, the stiffness action sets how closely the TCP
follows its reference, and the controller's state goes through ManiSkill's state dict."""
import copy
import inspect

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.agents.registration import REGISTERED_AGENTS
from mani_skill.utils.registration import REGISTERED_ENVS

import vilc_tasks  # noqa: F401  (registers the control modes)
from vilc_tasks.maniskill.controllers import VILCController
from vilc_tasks.maniskill.robots import VILC_AGENTS, VILC_MODES, panda_agent_classes

#: a ManiSkill 3.0.1 task whose default robot is each Panda arm agent
TASK_OF = {"panda": "PushCube-v1", "panda_wristcam": "StackCube-v1", "panda_stick": "PushT-v1"}
K_MIN, K_MAX = 20.0, 2000.0


def test_every_panda_arm_agent_has_our_modes():
    assert set(VILC_AGENTS) == set(TASK_OF)  # floating_panda_gripper (no arm) is not among them
    bases = panda_agent_classes()
    for uid, cls in VILC_AGENTS.items():
        assert REGISTERED_AGENTS[uid].agent_cls is cls and issubclass(cls, bases[uid]) and cls is not bases[uid]


@pytest.mark.parametrize("uid", sorted(TASK_OF))
def test_our_modes_in_the_task_of_each_panda(uid):
    env_id = TASK_OF[uid]
    assert inspect.signature(REGISTERED_ENVS[env_id].cls.__init__).parameters["robot_uids"].default == uid
    env = gym.make(env_id, control_mode="vic", obs_mode="state")
    u = env.unwrapped
    agent = u.agent
    assert agent.uid == uid
    assert {"pd_joint_pos", "pd_ee_delta_pose", *VILC_MODES} <= set(agent.supported_control_modes)
    parts = agent.controller.controllers
    arm = parts["arm"]
    assert isinstance(arm, VILCController)
    assert ("gripper" in parts) == (uid != "panda_stick")  # the stick has no fingers
    assert env.action_space.shape == (9 + ("gripper" in parts),)  # pose increment (6), K (3), gripper

    def lift(K):
        """TCP rise (m) after 5 steps of a +1 cm/step reference along z at stiffness K (N/m)."""
        env.reset(seed=0)
        start = arm.state.pos.copy()
        a = np.zeros(env.action_space.shape, np.float32)
        a[2] = 0.5
        a[6:9] = 2.0 * (K - K_MIN) / (K_MAX - K_MIN) - 1.0
        for _ in range(5):
            obs, *_ = env.step(a)
        assert torch.isfinite(obs).all()
        assert np.allclose(arm.applied_stiffness, K)
        return arm.state.pos[2] - start[2]

    soft, stiff = lift(K_MIN), lift(K_MAX)
    assert stiff == pytest.approx(0.05, abs=0.008)
    assert soft < 0.3 * stiff

    # the controller's state goes through ManiSkill's state dict; ManiSkill's own set_state_dict
    # does not restore it, the agent's set_controller_state does
    state = copy.deepcopy(u.get_state_dict())
    obs = u.get_obs().clone()
    goal = arm.goal_pos.copy()
    for _ in range(3):
        env.step(env.action_space.sample())
    u.set_state_dict(state)
    agent.set_controller_state(state["controller"])
    assert np.array_equal(arm.goal_pos, goal) and np.allclose(arm.applied_stiffness, K_MAX)
    assert torch.allclose(u.get_obs(), obs, rtol=0, atol=1e-6)
    env.close()
