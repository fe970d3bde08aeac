"""Stiff vs compliant behaves physically on each task."""
import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401


def rollout(task, K, seed=0, **kwargs):
    env = gym.make(f"vilc/{task}-v0", **kwargs)
    env.reset(seed=seed)
    a = env.unwrapped.stiffness_to_action(np.full(env.action_space.shape, K))
    infos, done = [], False
    while not done:
        _, _, te, tu, info = env.step(a)
        infos.append(info)
        done = te or tu
    env.close()
    return infos


def test_falling_object_impact_spike_and_stiffness_reduces_deviation():
    stiff = rollout("FallingObject", 2000.0)
    soft = rollout("FallingObject", 100.0)
    ball_weight = 0.5 * 9.81
    peak = max(-i["f_ext_peak"][2] for i in stiff)
    assert peak > 5 * ball_weight  # impact: m v / contact time, far above the weight
    # while the ball rests in the cup, the sensed downward force is its weight (static phase)
    resting = stiff[12:15]  # t = 1.3-1.5 s: the ball has landed (<= 0.95 s) and is not yet removed (>= 1.8 s)
    assert np.mean([-i["f_ext"][2] for i in resting]) == pytest.approx(ball_weight, rel=0.1)
    dev_stiff = max(abs(i["eef_pos"][2] - i["goal_pos"][2]) for i in stiff)
    dev_soft = max(abs(i["eef_pos"][2] - i["goal_pos"][2]) for i in soft)
    assert dev_stiff < 0.01 and dev_soft > 3 * dev_stiff
    # the ball rested in the stiff cup until its hold ended: caught, and the episode a success
    metrics = stiff[-1]["episode_metrics"]
    assert metrics["balls_caught"] == 1 and metrics["success"] == 1.0 and metrics["balls_in_cup"] == 0


def test_falling_object_sequence_keeps_balls():
    infos = rollout("FallingObject", 2000.0, variant="sequence")
    assert infos[-1]["balls_in_cup"] == 4
    assert infos[-1]["episode_metrics"]["balls_in_cup"] == 4
    assert infos[-1]["episode_metrics"]["balls_caught"] == 4 and infos[-1]["episode_metrics"]["success"] == 1.0


def test_push_stiff_reaches_target_compliant_does_not():
    stiff = rollout("Push", 2000.0)[-1]
    soft = rollout("Push", 20.0)[-1]
    assert stiff["cube_error_m"] < 0.01 and stiff["is_success"]
    assert soft["cube_error_m"] > 0.01 and not soft["is_success"]


def test_drawer_stiff_opens_15cm_compliant_does_not():
    stiff = rollout("DrawerOpening", 2000.0)[-1]
    soft = rollout("DrawerOpening", 20.0)[-1]
    assert stiff["opening_m"] >= 0.14
    assert soft["opening_m"] < 0.05


def test_cartesian_compliance_constant_push_hooke():
    infos = rollout("CartesianCompliance", 500.0, force_profile="constant", force=(0.0, 0.0, -10.0))
    dev = infos[-1]["eef_pos"] - infos[-1]["goal_pos"]
    assert dev[2] == pytest.approx(-10.0 / 500.0, rel=0.03)
    assert np.allclose(infos[-1]["f_ext"], [0, 0, -10.0], atol=0.2)
