"""SweepForceTracking: force tracking on a compliant surface with VIC-force and HFMC."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401  (registers the envs)
from vilc_tasks.robosuite.tasks import SweepForceTracking

F_D = 3.0


def run_default(controller: str, seed: int = 0, **kwargs):
    """One episode at the controller's hand-set gains; returns (env, per-sim-step log arrays)."""
    env = gym.make("vilc/SweepForceTracking-v0", controller=controller, **kwargs)
    obs, _ = env.reset(seed=seed)
    action = env.unwrapped.adaptive_law_action()
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(action)
        done = term or trunc
    sim = env.unwrapped.sim_env
    log = {k: np.asarray(v) for k, v in sim._log.items()}
    return env, log, info


@pytest.mark.parametrize("controller", ["vic_force", "hfmc"])
def test_default_gains_reach_and_hold_desired_force_during_sweep(controller):
    env, log, info = run_default(controller)
    t, f, phase = log["t"], log["f"], log["phase"]
    end_of_contact = (phase == 1) & (t > t[phase == 1].max() - 0.2)
    assert abs(f[end_of_contact].mean() - F_D) < 0.3, f"phase 1 ends at {f[end_of_contact].mean():.2f} N"
    sweep = phase == 2
    assert abs(f[sweep].mean() - F_D) < 0.3
    rms = np.sqrt(np.mean((f[sweep] - F_D) ** 2))
    assert rms < 0.3, f"force RMS error {rms:.3f} N while sweeping"
    # the sweep really happened: 5 cm along x, tracked within a few mm
    m = info["episode_metrics"]
    assert m["motion_rmse_m"] < 0.005
    x = info["eef_pos"][0] - env.unwrapped.sim_env.start_pos[0]
    assert 0.045 < x < 0.055
    assert m["force_mse_phase2"] == pytest.approx(np.mean((f[sweep] - F_D) ** 2))


@pytest.mark.parametrize("controller", ["vic_force", "hfmc"])
def test_stiffer_surface_still_converges(controller):
    _, log, _ = run_default(controller, surface_stiffness=3000.0)
    sweep = log["phase"] == 2
    f = log["f"][sweep]
    assert abs(f.mean() - F_D) < 0.3
    assert np.sqrt(np.mean((f - F_D) ** 2)) < 0.4


@pytest.mark.parametrize("k_set", [1000.0, 3000.0])
def test_surface_stiffness_set_is_the_stiffness_measured(k_set):
    """Hold the tip pressed with a constant VIC stiffness: sensed force / surface deflection = k."""
    env = SweepForceTracking(controller="vic_force", surface_stiffness=k_set, force_noise_var=0.0,
                             contact_time=100.0)
    env.core.seed(0)
    env.reset()
    arm = env.core.arm
    readings = []
    for depth in (0.01, 0.02):
        env.reference_depth = depth
        arm.adaptive_law.set_gammas(1e9, 1e9)  # freeze the adaptive law: constant K_z
        for _ in range(20):
            env.step(np.concatenate([env.default_action(), env.gripper_action()]))
        readings.append((env.surface_deflection(), env.contact_force()))
    (x1, f1), (x2, f2) = readings
    assert x2 > x1 > 0.0005
    assert f1 / x1 == pytest.approx(k_set, rel=0.03)
    assert (f2 - f1) / (x2 - x1) == pytest.approx(k_set, rel=0.03)


def test_episode_mode_holds_first_gains_and_step_mode_applies_each():
    low, high = np.array([-0.5, -0.5], np.float32), np.array([0.5, 0.5], np.float32)
    gains = {}
    for mode in ("episode", "step"):
        env = gym.make("vilc/SweepForceTracking-v0", controller="hfmc", param_mode=mode)
        obs, _ = env.reset(seed=1)
        env.step(low)
        obs, *_ = env.step(high)
        gains[mode] = obs[env.unwrapped.obs_layout["force_gains"]]
        expected_first = env.unwrapped.action_to_stiffness(low)
    assert np.allclose(gains["episode"], expected_first, rtol=1e-5)
    assert np.allclose(gains["step"], env.unwrapped.action_to_stiffness(high), rtol=1e-5)
    assert np.all(gains["step"] > gains["episode"])


def test_force_reading_noise_has_the_configured_variance():
    env = SweepForceTracking(controller="vic_force", force_noise_var=0.04)
    env.core.seed(3)
    env.reset()
    st = env.core.arm.state
    diffs = []
    for _ in range(300):  # in free air before contact: reading = noise only
        st.sense()
        diffs.append(st.last_wrench[:3] - st.clean_wrench[:3])
    assert np.var(np.asarray(diffs)) == pytest.approx(0.04, rel=0.15)


def test_bad_sweep_parameters_raise_naming_the_choices():
    with pytest.raises(ValueError, match="controller must be one of"):
        SweepForceTracking(controller="pid")
    with pytest.raises(ValueError, match="param_mode"):
        SweepForceTracking(param_mode="sometimes")
    with pytest.raises(ValueError, match="surface_stiffness"):
        SweepForceTracking(surface_stiffness=-1.0)
