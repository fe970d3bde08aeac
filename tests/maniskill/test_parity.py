"""Cross-backend parity: the same stiffness schedule and external force on robosuite (MuJoCo) and
ManiSkill (SAPIEN) give the same steady-state deflections (within 5%)."""
import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401

FORCE = (6.0, -4.0, 8.0)  # N, constant push at the end-effector
SCHEDULE = ((300.0, 20), (1200.0, 15))  # (K in N/m on every axis, agent steps)


def _deflections(backend):
    env = gym.make("vilc/CartesianCompliance-v0", backend=backend, force_profile="constant", force=FORCE)
    obs, info = env.reset(seed=0)
    home = info["goal_pos"]
    u = env.unwrapped
    out = []
    for K, steps in SCHEDULE:
        a = np.full(3, 2 * (K - u.action_low[0]) / (u.action_high[0] - u.action_low[0]) - 1, np.float32)
        for _ in range(steps):
            obs, r, *_ , info = env.step(a)
        out.append((info["eef_pos"] - home, info["f_ext"].copy(), r))
    env.close()
    return out


@pytest.fixture(scope="module")
def both():
    return _deflections("robosuite"), _deflections("maniskill")


def test_steady_state_deflections_agree_within_5_percent(both):
    rs, ms = both
    for (K, _), (d_rs, f_rs, _), (d_ms, f_ms, _) in zip(SCHEDULE, rs, ms):
        expected = np.array(FORCE) / K
        assert np.allclose(d_rs, expected, rtol=0.03)
        assert np.allclose(d_ms, d_rs, rtol=0.05), (K, d_rs, d_ms)
        assert np.allclose(f_ms, f_rs, atol=0.2)  # both sense the push


def test_same_qualitative_behaviour_and_reward(both):
    rs, ms = both
    for run in (rs, ms):  # stiffening shrinks the deflection by the stiffness ratio
        ratio = np.linalg.norm(run[0][0]) / np.linalg.norm(run[1][0])
        assert ratio == pytest.approx(SCHEDULE[1][0] / SCHEDULE[0][0], rel=0.05)
    for (_, _, r_rs), (_, _, r_ms) in zip(rs, ms):
        assert r_ms == pytest.approx(r_rs, rel=0.05)
