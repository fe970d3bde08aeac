"""FallingObject on ManiSkill (``VILC-FallingObject-v1``) behaves like the robosuite task
(``tests/robosuite/test_tasks.py``): the ball lands in the cup with an impact spike, resting
it adds its weight to the sensed force, and a stiff K_z sags less than a compliant one.

Where ManiSkill's physics differ the assertion is adapted, and the comment says why. The
difference is the arm itself: robosuite gives every Panda joint an armature of 5 / (i + 1) kg m^2,
ManiSkill's Panda has none (and 12 N m on joint 5 against robosuite's 80). The cup, 0.2 m
out on its bracket, therefore weighs about 1 kg at the TCP against tens of kg on robosuite.
On impact the wrist saturates, the cup drops 4-8 cm and tilts, even at K_z = 2000 N/m.
"""
import gymnasium as gym
import numpy as np
import pytest
import torch

import vilc_tasks  # noqa: F401
from vilc_tasks.controllers.vic import stiffness_to_action
from vilc_tasks.maniskill.tasks.falling_object import FallingObject

G = 9.81
DT = 1.0 / 500  # physics step (s)
#: steps whose end lies in t = 1.5-1.8 s: the ball has landed (<= 0.95 s) and stopped
#: bouncing, and it is not removed yet (>= 1.82 s)
RESTING = slice(14, 18)


def rollout(K, seed=0, **kwargs):
    """One episode at constant K_z (N/m) through the vilc interface that VilcEnv uses; returns
    the per-step infos, the episode metrics and the env's drop heights (m)."""
    env = FallingObject(obs_mode="none", **kwargs)
    try:
        env.vilc_reset(seed)
        spec = env.core.spec
        a = stiffness_to_action(np.array([K], dtype=float), spec.k_min, spec.k_max)
        infos, done = [], False
        while not done:
            done, info = env.vilc_step(a)
            infos.append(info)
        return infos, env.episode_metrics(), env.drop_heights.copy()
    finally:
        env.close()


def sag(infos):
    return np.array([abs(i["eef_pos"][2] - i["goal_pos"][2]) for i in infos])


@pytest.fixture(scope="module")
def single():
    return {K: rollout(K) for K in (2000.0, 100.0)}


def test_ball_lands_and_adds_its_weight(single):
    infos, _, heights = single[2000.0]
    weight = 0.5 * G
    # the impact spike: m v / contact time, far above the weight (robosuite's assertion), and
    # not above the whole momentum stopped within one physics step (no depenetration blow-up)
    peak = max(-i["f_ext_peak"][2] for i in infos)
    assert 5 * weight < peak < 1.2 * 0.5 * np.sqrt(2 * G * heights[0]) / DT
    assert all(i["balls_in_cup"] == 1 for i in infos[RESTING])
    # resting in the cup it adds exactly its weight. The median, not robosuite's mean: the cup
    # tilts on impact here and the ball may still roll into a wall during the window
    f_rest = np.median([-i["f_ext"][2] for i in infos[RESTING]])
    assert f_rest == pytest.approx(weight, rel=0.1)
    assert all(abs(i["f_ext"][2]) < 0.05 for i in infos[:5])  # empty cup before the drop
    assert infos[-1]["balls_in_cup"] == 0  # the single variant removes the ball after 1 s
    _, metrics, _ = single[2000.0]  # ... and it was in the cup when its hold ended: caught
    assert metrics["balls_caught"] == 1 and metrics["success"] == 1.0


def test_stiff_sags_less_than_compliant(single):
    stiff, soft = single[2000.0][0], single[100.0][0]
    weight = 0.5 * G
    s_stiff, s_soft = sag(stiff)[RESTING].mean(), sag(soft)[RESTING].mean()
    # the static sag is Hooke's law, m g / K: about 10 % more here, because the off-centre
    # ball's moment on the cup couples into z through the arm's inertia
    assert s_stiff == pytest.approx(weight / 2000.0, rel=0.25)
    assert s_soft == pytest.approx(weight / 100.0, rel=0.25)
    # robosuite's bounds, on the resting sag. Over the whole episode (robosuite's measure) the
    # stiff arm's impact transient is 4-8 cm on ManiSkill; it is still below the soft arm's
    assert s_stiff < 0.01 and s_soft > 3 * s_stiff
    assert sag(stiff).max() < sag(soft).max()


def test_sequence_compliant_keeps_all_balls():
    # robosuite keeps the four balls at K_z = 2000 N/m. On ManiSkill the stiff arm's light,
    # saturating wrist tilts the cup and throws balls out; the compliant arm catches all four
    infos, metrics, _ = rollout(100.0, variant="sequence")
    assert len(infos) == 90
    counts = [i["balls_in_cup"] for i in infos]
    assert counts[-1] == 4 and metrics["balls_in_cup"] == 4
    assert metrics["balls_caught"] == 4 and metrics["success"] == 1.0
    assert counts == sorted(counts)  # once in, a ball stays in


def test_seeded_determinism():
    seqs = []
    for _ in range(2):
        env = FallingObject(obs_mode="none")
        env.vilc_reset(4)
        seq = [env.vilc_observation()]
        for _ in range(12):  # through the drop and the impact
            env.vilc_step(np.array([0.3]))
            seq.append(env.vilc_observation())
        seqs.append((np.array(seq), env.drop_heights.copy(), env.drop_offsets.copy()))
        env.close()
    np.testing.assert_array_equal(seqs[0][0], seqs[1][0])
    np.testing.assert_array_equal(seqs[0][1], seqs[1][1])
    assert 0.5 <= seqs[0][1][0] <= 1.0 and np.all(np.abs(seqs[0][2]) <= 0.01)
    assert np.any(seqs[0][0][-1, -3:] != 0)  # object_pos: the ball is in play


def test_native_maniskill_env():
    env = gym.make("VILC-FallingObject-v1")
    try:
        base = env.unwrapped
        assert base.agent.uid == "vilc_panda_cup" and base.control_mode == "vic"
        assert env.action_space.shape == (1,)
        assert np.allclose(base.ball_masses(), [0.5])
        obs, _ = env.reset(seed=0)
        assert obs.shape == (1, 14 + base.core.spec.obs_dim)
        steps = 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(torch.ones(1, 1))
            steps += 1
            assert torch.isfinite(reward).all()
            if bool(terminated) or bool(truncated):
                break
        assert steps == 30 and not bool(terminated)
        assert base.core.arm.applied_stiffness[2] == pytest.approx(2000.0)
    finally:
        env.close()


@pytest.mark.parametrize("kwargs", [dict(variant="many"), dict(masses=()), dict(masses=(0.5, -1.0)),
                                    dict(height_range=(1.0, 0.5)), dict(contact_offset=0.0)])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        FallingObject(**kwargs)
