"""Push on ManiSkill (``VILC-Push-v1``) behaves like the robosuite task
(``tests/robosuite/test_tasks.py``). The cube follows the scripted reference when the arm is
stiff and stays put when it is compliant. ``cube_error_m`` and ``is_success`` mean what they
mean on robosuite.

The sensed force is not compared with robosuite. PhysX contacts are rigid, and the
inertia-shaped law presses on them through its 100 Hz force feedback, so the reading chatters:
peaks of 30-700 N, where robosuite's soft contacts peak at 14-39 N.
"""
import gymnasium as gym
import numpy as np
import pytest
import torch

import vilc_tasks  # noqa: F401
from vilc_tasks.controllers.vic import stiffness_to_action
from vilc_tasks.maniskill.tasks.push import CUBE_START, Push

OFFSET = np.array([0.1, 0.1])
START_ERROR = float(np.linalg.norm(OFFSET))  # m: the cube starts a full offset from its target


def rollout(K, seed=0, **kwargs):
    """One episode at constant K_x = K_y (N/m) through the vilc interface that VilcEnv uses;
    returns the per-step infos, the episode metrics and the cube's mass (kg)."""
    env = Push(obs_mode="none", **kwargs)
    try:
        env.vilc_reset(seed)
        spec = env.core.spec
        a = stiffness_to_action(np.full(spec.n_adapted, K, dtype=float), spec.k_min, spec.k_max)
        infos, done = [], False
        while not done:
            done, info = env.vilc_step(a)
            infos.append(info)
        return infos, env.episode_metrics(), env.cube_mass
    finally:
        env.close()


@pytest.fixture(scope="module")
def episodes():
    return {K: rollout(K) for K in (2000.0, 500.0, 20.0)}


def errors(infos):
    return np.array([i["cube_error_m"] for i in infos])


def test_push_stiff_reaches_target_compliant_does_not(episodes):
    stiff, soft = episodes[2000.0][0][-1], episodes[20.0][0][-1]
    assert stiff["cube_error_m"] < 0.01 and stiff["is_success"]
    assert soft["cube_error_m"] > 0.01 and not soft["is_success"]
    # and between them: the final error falls as the stiffness rises
    final = [episodes[K][0][-1]["cube_error_m"] for K in (20.0, 500.0, 2000.0)]
    assert final == sorted(final, reverse=True)


def test_cube_follows_the_scripted_reference(episodes):
    infos = episodes[2000.0][0]
    err = errors(infos)
    # nothing moves before the command at t = 0.5 s (steps ending at 0.1-0.5 s)
    assert np.allclose(err[:5], START_ERROR, atol=1e-3)
    # during the 1 s ramp the reference moves 1/10 of the offset per step and the stiff arm
    # carries the cube along: it keeps within 2.5 cm of where the reference would put it
    # (the finger standoff plus the lag behind the reference)
    s = np.clip((np.arange(1, len(infos) + 1) * 0.1 - 0.5) / 1.0, 0.0, 1.0)
    assert np.all(np.abs(err - (1.0 - s) * START_ERROR)[5:16] < 0.025)
    assert np.all(np.diff(err[5:16]) < 0)  # steadily closer
    # the end-effector follows its reference: the goal is reached and the hand stays within
    # 2 cm of it (about 1 cm for this 2.1 kg cube, as on robosuite; up to 3 cm at 3 kg when
    # the cube sticks and then breaks away)
    assert np.allclose(infos[-1]["goal_pos"][:2], infos[0]["goal_pos"][:2] + OFFSET, atol=1e-6)
    assert max(i["deviation"] for i in infos) < 0.02
    # the compliant arm leaves the cube about where it was
    assert errors(episodes[20.0][0]).min() > 0.1


def test_metrics_match_the_step_info(episodes):
    for K, (infos, metrics, mass) in episodes.items():
        assert metrics["cube_error_m"] == pytest.approx(infos[-1]["cube_error_m"])
        assert metrics["success"] == float(infos[-1]["is_success"])
        assert 0.5 <= metrics["cube_mass_kg"] == mass <= 3.0
        assert metrics["mean_stiffness"] == pytest.approx(K, rel=1e-4)
        assert all(i["is_success"] == (i["cube_error_m"] < 0.01) for i in infos)


def test_seeded_determinism():
    seqs = []
    for _ in range(2):
        env = Push(obs_mode="none")
        env.vilc_reset(4)
        seq = [env.vilc_observation()]
        for _ in range(10):  # through the first contact with the cube
            env.vilc_step(np.array([0.3, 0.3]))
            seq.append(env.vilc_observation())
        seqs.append((np.array(seq), env.cube_mass))
        env.close()
    np.testing.assert_array_equal(seqs[0][0], seqs[1][0])
    assert seqs[0][1] == seqs[1][1]


def test_native_maniskill_env():
    env = gym.make("VILC-Push-v1")
    try:
        base = env.unwrapped
        assert base.agent.uid == "panda" and base.control_mode == "vic"
        assert env.action_space.shape == (3,)  # K_x, K_y, gripper
        obs, info = env.reset(seed=0)
        assert obs.shape == (1, 18 + base.core.spec.obs_dim)  # panda qpos, qvel (9 + 9)
        vilc = base.vilc_observation()
        assert np.allclose(vilc[-3:], base.cube_target) and np.allclose(base.cube_target[:2], CUBE_START[:2] + OFFSET)
        assert np.allclose(base.agent.robot.get_qpos()[0, 7:].numpy(), 0.0, atol=2e-3)  # fingers closed
        assert 0.5 <= base.cube._bodies[0].mass <= 3.0
        steps = 0
        while True:
            action = torch.tensor([[1.0, 1.0, -1.0]])  # stiff, gripper closed
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            assert torch.isfinite(reward).all()
            if bool(terminated) or bool(truncated):
                break
        assert steps == 40 and not bool(terminated)
        assert bool(info["is_success"]) == (base.cube_error() < 0.01)
        assert bool(info["is_success"])  # the stiff arm delivers the cube
    finally:
        env.close()


@pytest.mark.parametrize("kwargs", [dict(mass_range=(0.0, 1.0)), dict(mass_range=(2.0, 1.0)),
                                    dict(offset=(0.0, 0.0)), dict(offset=(0.1, 0.1, 0.0)),
                                    dict(table_friction=-0.1), dict(contact_offset=0.0)])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        Push(**kwargs)
