"""SweepForceTracking on ManiSkill: the spring plate, force convergence and the robosuite twin's metrics."""
from __future__ import annotations

import numpy as np
import pytest

from vilc_tasks.maniskill.tasks.sweep_force_tracking import SweepForceTracking

F_D = 3.0
#: robosuite's sweep-phase force MSE (N^2) with the hand-set gains, mean of seeds 0 and 1
#: (docs/measurements.md); shown beside a failing assertion
ROBOSUITE_MSE2 = {"vic_force": 0.0040, "hfmc": 0.0019}


def rollout(controller: str, seed: int = 0, steps: int = 50, **kwargs):
    env = SweepForceTracking(obs_mode="none", controller=controller, **kwargs)
    env.vilc_reset(seed)
    a = env.default_action()
    infos, defl = [], []
    for _ in range(steps):
        _, info = env.vilc_step(a)
        infos.append(info)
        defl.append(env.surface_deflection())
    return env, infos, np.array(defl)


@pytest.fixture(scope="module", params=["vic_force", "hfmc"])
def episode(request):
    env, infos, defl = rollout(request.param)
    return request.param, env, infos, defl


def test_seeded_determinism():
    obs = []
    for _ in range(2):
        env = SweepForceTracking(obs_mode="none")
        env.vilc_reset(7)
        a = env.default_action()
        seq = [env.vilc_observation()]
        for _ in range(6):
            env.vilc_step(a)
            seq.append(env.vilc_observation())
        obs.append(np.array(seq))
    assert obs[0].shape == (7, env.SPEC.obs_dim)
    np.testing.assert_array_equal(obs[0], obs[1])
    # the sensed force is noisy: another seed gives another observation once in contact
    env.vilc_reset(8)
    for _ in range(6):
        env.vilc_step(a)
    assert not np.array_equal(env.vilc_observation(), obs[0][-1])


def test_phase1_force_converges(episode):
    name, env, _, _ = episode
    t, f = np.asarray(env._log["t"]), np.asarray(env._log["f"])
    late = (t >= env.contact_time - 0.5) & (t < env.contact_time)
    assert abs(f[late].mean() - F_D) < 0.3, (name, f[late].mean())
    m = env.episode_metrics()
    assert m["time_to_steady_state_s"] < 2.0, (name, m)
    assert m["overshoot_n"] < 1.5, (name, m)  # robosuite: 0.5 - 0.7 N (VIC-force), < 0.1 N (HFMC)


def test_plate_stiffness(episode):
    name, env, infos, defl = episode
    f = np.array([i["f_contact"] for i in infos])
    late = slice(15, 20)  # t = 1.6 - 2.0 s, end of phase 1
    k = f[late].mean() / defl[late].mean()
    assert abs(k - env.surface_stiffness) < 0.03 * env.surface_stiffness, (name, k)


def test_plate_stiffness_follows_setting():
    env, infos, defl = rollout("vic_force", steps=20, surface_stiffness=2000.0, force_noise_var=0.0)
    f = np.array([i["f_contact"] for i in infos])
    k = f[15:20].mean() / defl[15:20].mean()
    assert abs(k - 2000.0) < 60.0, k
    assert abs(f[15:20].mean() - F_D) < 0.3


def test_sweep_tracks_force_and_motion(episode):
    name, env, infos, _ = episode
    m = env.episode_metrics()
    assert 0.0 < m["force_mse_phase2"] < 0.05, (name, m["force_mse_phase2"], ROBOSUITE_MSE2[name])
    assert m["motion_rmse_m"] < 0.005
    moved = infos[-1]["eef_pos"] - env.start_pos
    assert abs(moved[0] - env.sweep_length) < 0.003 and abs(moved[1]) < 0.002, moved
    assert infos[-1]["phase"] == 2 and infos[10]["phase"] == 1


def test_param_mode():
    env = SweepForceTracking(obs_mode="none")
    env.vilc_reset(0)
    low, high = -0.5 * np.ones(2), 0.5 * np.ones(2)
    env.vilc_step(low)
    first = env.gains().copy()
    _, info = env.vilc_step(high)
    np.testing.assert_allclose(info["gains"], first)  # "episode": the first action holds
    env.param_mode = "step"
    env.vilc_reset(0)
    env.vilc_step(low)
    _, info = env.vilc_step(high)
    assert np.all(info["gains"] > first)
    with pytest.raises(ValueError):
        SweepForceTracking(obs_mode="none", controller="vic")


def test_hfmc_registered():
    import gymnasium as gym

    env = gym.make("VILC-SweepForceTracking-HFMC-v1", obs_mode="none")
    u = env.unwrapped
    assert u.controller_name == "hfmc" and u.SPEC.adapted_dofs == ("k_lambda", "d_lambda")
    assert u.core.arm.ctrl.config.env_stiffness == u.surface_stiffness
    env.close()


def test_interface_matches_robosuite():
    from vilc_tasks.robosuite.tasks import sweep_force_tracking as rs
    for controller in ("vic_force", "hfmc"):
        twin = rs.SweepForceTracking(controller=controller)
        twin.vilc_reset(0)
        _, rs_info = twin.vilc_step(twin.default_action())
        env = SweepForceTracking(obs_mode="none", controller=controller)
        env.vilc_reset(0)
        _, info = env.vilc_step(env.default_action())
        assert set(env.episode_metrics()) == set(twin.episode_metrics())
        assert set(env.task_info()) == set(twin.task_info())
        assert env.vilc_observation().shape == twin.vilc_observation().shape
        np.testing.assert_allclose(env.default_action(), twin.default_action())
        np.testing.assert_allclose(info["gains"], rs_info["gains"])
        # same start: tip within 1 mm of robosuite's, surface placed the same way
        np.testing.assert_allclose(env.start_pos, twin.start_pos, atol=1e-3)
        assert abs((env.start_pos[2] - env.surface_top) - (twin.start_pos[2] - twin.surface_top)) < 1e-4
