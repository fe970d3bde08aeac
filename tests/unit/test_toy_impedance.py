"""The impedance toy: physics of the critically damped VIC loop and the vilc env contract."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from vilc_tasks.agents.base import EnvBinding
from vilc_tasks.specs.base import TaskSpec
from vilc_tasks.toys.impedance import ExternalForce, ImpedanceToy, impedance_step


def _settle(K: float, f: float, steps: int = 200, mass: float = 1.0):
    pos, vel = np.zeros(1), np.zeros(1)
    trace = []
    for _ in range(steps):
        pos, vel = impedance_step(pos, vel, np.array([f]), np.zeros(1), np.array([K]), mass)
        trace.append(pos[0])
    return np.array(trace), vel


@pytest.mark.parametrize("K", [20.0, 300.0, 2000.0])
@pytest.mark.parametrize("f", [-15.0, 5.0])
def test_steady_state_obeys_hookes_law(K, f):
    trace, vel = _settle(K, f)
    assert trace[-1] == pytest.approx(f / K, rel=1e-6)
    assert abs(vel[0]) < 1e-8


@pytest.mark.parametrize("K", [20.0, 300.0, 2000.0])
@pytest.mark.parametrize("mass", [0.5, 2.0])
def test_critical_damping_does_not_overshoot(K, mass):
    trace, _ = _settle(K, 10.0, mass=mass)
    target = 10.0 / K
    assert trace.max() <= target * (1 + 1e-9)
    assert np.all(np.diff(trace) >= -1e-15)  # monotone approach to the rest position


def test_impedance_step_is_batched_and_backend_neutral():
    rng = np.random.default_rng(0)
    pos, vel, f, goal = (rng.normal(size=(4, 5, 3)) for _ in range(4))
    K = rng.uniform(20, 2000, (4, 5, 3))
    p_np, v_np = impedance_step(pos, vel, f, goal, K)
    p_t, v_t = impedance_step(*(torch.as_tensor(a) for a in (pos, vel, f, goal, K)))
    np.testing.assert_allclose(p_t.numpy(), p_np, rtol=1e-12)
    np.testing.assert_allclose(v_t.numpy(), v_np, rtol=1e-12)
    p_one, _ = impedance_step(pos[2, 3], vel[2, 3], f[2, 3], goal[2, 3], K[2, 3])
    np.testing.assert_allclose(p_one, p_np[2, 3])


@pytest.mark.parametrize("kind", ["none", "constant", "step", "sinusoid", "train"])
def test_passes_gymnasium_env_checker(kind):
    check_env(ImpedanceToy(dofs=("x", "z"), force_profile=kind), skip_render_check=True)


def test_contract_and_layout_match_a_task_spec():
    env = ImpedanceToy(dofs=("x", "y"), force_profile="constant", force=(5.0, 0.0, 0.0))
    spec = TaskSpec(name="ImpedanceToy", adapted_dofs=("x", "y"))
    assert env.obs_layout == spec.obs_layout
    binding = EnvBinding.from_env(env)  # checks the linear stiffness map
    assert binding.action_dim == 2 and binding.obs_dim == spec.obs_dim
    assert env.fixed_stiffness.shape == (3,) and not env.supports_adaptive_law
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32
    action = np.array([0.5, -1.0], dtype=np.float32)
    next_obs, r, terminated, truncated, _ = env.step(action)
    assert r == pytest.approx(float(env.reward_fn(obs.astype(float), action, next_obs.astype(float))), rel=1e-5)
    np.testing.assert_allclose(next_obs[env.obs_layout["stiffness"]], env.action_to_stiffness(action), rtol=1e-6)
    assert not terminated and not truncated


def test_constant_push_deflects_by_f_over_K_and_truncates_at_horizon():
    env = ImpedanceToy(dofs=("z",), force_profile="constant", force=(0.0, 0.0, 12.0), horizon=40)
    env.reset(seed=1)
    action = env.stiffness_to_action(np.array([600.0]))
    for t in range(40):
        obs, _, terminated, truncated, info = env.step(action)
        assert truncated == (t == 39) and not terminated
    assert obs[env.obs_layout["eef_pos"]][2] == pytest.approx(12.0 / 600.0, rel=1e-4)
    assert obs[env.obs_layout["eef_pos"]][0] == 0.0  # no push on x
    metrics = info["episode_metrics"]
    assert metrics["max_deviation_m"] == pytest.approx(0.02, rel=1e-3)
    assert metrics["mean_stiffness"] == pytest.approx(600.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(action)


@pytest.mark.parametrize("timing, first", [("ended", 11), ("ahead", 10)])
def test_step_push_switches_on_and_off(timing, first):
    """The push acts over steps 10-19 (t in [1, 2) s): sensed after each of them ("ended",
    observations 11-20), or announced before ("ahead", observations 10-19)."""
    env = ImpedanceToy(force_profile=ExternalForce(kind="step", force=(0.0, 0.0, 8.0), t_on=1.0, t_off=2.0), horizon=30,
                       f_ext_timing=timing)
    obs, _ = env.reset(seed=0)
    forces = [obs[env.obs_layout["f_ext"]][2]]
    z = [obs[env.obs_layout["eef_pos"]][2]]
    for _ in range(29):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        forces.append(obs[env.obs_layout["f_ext"]][2])
        z.append(obs[env.obs_layout["eef_pos"]][2])
    forces = np.array(forces)
    np.testing.assert_array_equal(forces[first:first + 10], 8.0)
    assert np.all(forces[:first] == 0.0) and np.all(forces[first + 10:] == 0.0)
    assert np.all(np.array(z[:11]) == 0.0) and z[11] > 0.0  # the arm moves in step 10 either way
    with pytest.raises(ValueError, match="valid ones"):
        ImpedanceToy(f_ext_timing="later")


def test_train_profile_is_seeded_and_resampled_every_second():
    env = ImpedanceToy(dofs=("x", "y", "z"), force_profile="train", period=1.0, horizon=35)

    def run(seed):
        obs, _ = env.reset(seed=seed)
        traj = [obs]
        rng = np.random.default_rng(seed)
        for _ in range(35):
            obs, *_ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            traj.append(obs)
        return np.array(traj)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    f = a[:, env.obs_layout["f_ext"]]
    goal = a[:, env.obs_layout["goal_pos"]]
    assert np.all(np.abs(f) <= 20.0) and np.all(np.abs(goal) <= 0.1)
    # Piecewise constant over 1 s = 10 steps, and different between seconds; observation k
    # reads the draw of step k - 1 (the force of the step that just ended)
    for start in (1, 11, 21, 31):
        assert np.all(f[start:start + 10] == f[start]) and np.all(goal[start:start + 10] == goal[start])
    assert not np.array_equal(f[1], f[11]) and not np.array_equal(goal[11], goal[21])


@pytest.mark.parametrize("bad", [np.array([np.nan]), np.array([np.inf]), np.zeros(2)])
def test_bad_actions_raise(bad):
    env = ImpedanceToy()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN|shape"):
        env.step(bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(dofs=("z", "x")), "ordered subset"),
        (dict(dofs=("roll",)), "ordered subset"),
        (dict(force_profile="gust"), "valid kinds"),
        (dict(force_profile="constant", force=(1.0, 2.0)), "3 finite"),
        (dict(force_profile="step", t_on=3.0, t_off=1.0), "before t_on"),
        (dict(horizon=0), "horizon"),
        (dict(fixed_stiffness=(1.0, 2.0)), "fixed_stiffness"),
    ],
)
def test_bad_configuration_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ImpedanceToy(**kwargs)
