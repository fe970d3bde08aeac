"""Particle water: mass conservation, sensed weight, stiffness vs sag, pouring, determinism."""
import mujoco
import numpy as np
import pytest

from vilc_tasks.controllers.vic import stiffness_to_action
from vilc_tasks.robosuite.tasks.water import WaterFilling, WaterPouring
from vilc_tasks.specs.water import WATER_BIT

G = 9.81


def water_robot_contacts(env) -> int:
    """Contacts between a water sphere and a robot link (must never happen)."""
    m, d = env.sim.model._model, env.sim.data._data
    water = set(env.water.geom.tolist())
    n = 0
    for c in d.contact[: d.ncon]:
        pair = {int(c.geom1), int(c.geom2)}
        other = (pair - water).pop() if len(pair & water) == 1 else None
        if other is not None and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, other).startswith("robot0_"):
            n += 1
    return n


def rollout(env, K: float, seed: int = 0, steps=None):
    """Run an episode at constant K_z (N/m); returns the pre-episode weight reading and the infos."""
    env.core.seed(seed)
    env.reset()
    a = np.atleast_1d(stiffness_to_action(K, env.SPEC.k_min, env.SPEC.k_max))
    f0 = env.core.arm.last_wrench[2]
    infos = []
    for _ in range(steps or env.horizon):
        _, _, _, info = env.step(np.concatenate([a, env.gripper_action()]))
        info["n_lost"] = env.water.n_lost()
        info["robot_contacts"] = water_robot_contacts(env)
        infos.append(info)
    return f0, infos


def assert_conserved(infos, n):
    for info in infos:
        parts = ("n_in_cup", "n_in_target", "n_spilled", "n_airborne", "n_unreleased")
        assert sum(info[k] for k in parts) == n
        assert info["n_lost"] == 0
        assert info["robot_contacts"] == 0


@pytest.fixture(scope="module")
def filling():
    env = WaterFilling()  # defaults: 100 particles
    stiff = rollout(env, 2000.0)
    soft = rollout(env, env.SPEC.k_min)
    yield env, stiff, soft
    env.close()


def test_solver_options_and_particle_mass_apply(filling):
    env = filling[0]
    opt = env.sim.model._model.opt
    assert opt.solver == mujoco.mjtSolver.mjSOL_CG and opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert (opt.iterations, opt.ls_iterations, opt.impratio, opt.tolerance, opt.timestep) == (30, 10, 1.0, 1e-6, 0.002)
    m = env.sim.model._model
    assert np.allclose(m.body_mass[env.water.body], 1000 * 4 / 3 * np.pi * 0.005**3)
    assert m.body_mass[env.water.body].sum() == pytest.approx(env.water.total_mass)
    assert np.all(m.geom_contype[env.water.geom] == WATER_BIT)  # released by the end of the episode


def test_filling_conserves_water_and_cup_catches_it(filling):
    env, (_, stiff), (_, soft) = filling
    for infos in (stiff, soft):
        assert_conserved(infos, env.water.n)
        last = infos[-1]
        assert last["n_unreleased"] == 0 and last["n_airborne"] == 0
        assert last["n_in_cup"] + last["n_spilled"] == env.water.n
        assert last["n_in_cup"] >= 0.95 * env.water.n
    metrics = env.episode_metrics()  # the env stands at the end of the soft rollout
    assert metrics["success"] == 1.0 and metrics["fraction_kept"] >= 0.95  # the water kept
    # the held mass grows while the water runs
    masses = [i["water_mass"] for i in stiff]
    assert masses[4] == 0 and masses[-1] > 0.9 * env.water.total_mass
    assert np.all(np.diff(masses) >= -env.water.mass)


def test_filling_sensed_force_is_held_weight(filling):
    env, (f0, stiff), _ = filling
    for info in (stiff[30], stiff[-1]):  # mid-pour and settled; -f_z rises by the held weight
        weight = info["n_in_cup"] * env.water.mass * G
        assert info["n_in_cup"] > 0.2 * env.water.n
        assert -(info["f_ext"][2] - f0) == pytest.approx(weight, rel=0.1)


def test_filling_stiffness_holds_pose_minimum_sags(filling):
    env, (_, stiff), (_, soft) = filling
    sag_stiff = max(i["goal_pos"][2] - i["eef_pos"][2] for i in stiff)
    sag_soft = max(i["goal_pos"][2] - i["eef_pos"][2] for i in soft)
    assert sag_stiff < 0.003
    assert sag_soft > 5 * sag_stiff
    # Hooke's law of the VIC: the settled sag is the held weight over K_z
    last = soft[-1]
    weight = last["n_in_cup"] * env.water.mass * G
    assert last["goal_pos"][2] - last["eef_pos"][2] == pytest.approx(weight / env.SPEC.k_min, rel=0.1)
    metrics = env.episode_metrics()
    assert metrics["max_deviation_mm"] == pytest.approx(1000 * max(i["deviation"] for i in soft))


def test_pouring_transfers_water_into_target_cup():
    env = WaterPouring()  # defaults: 100 particles, 120 deg tilt
    f0, infos = rollout(env, 1000.0)
    n = env.water.n
    assert_conserved(infos, n)
    assert infos[0]["n_in_cup"] == n and -f0 == pytest.approx(n * env.water.mass * G, rel=0.05)
    last = infos[-1]
    assert last["fraction_in_target"] >= 0.8 and last["is_success"]
    assert last["water_mass"] < 0.05 * env.water.total_mass
    assert abs(last["f_ext"][2]) < 0.05 * n * env.water.mass * G  # the sensed weight left with the water
    assert last["tilt"] == pytest.approx(env.tilt_angle, abs=np.radians(3))
    assert max(i["deviation"] for i in infos) < 0.003
    assert env.episode_metrics()["success"] == 1.0
    env.close()


@pytest.mark.parametrize("cls", [WaterFilling, WaterPouring])
def test_same_seed_same_trajectory(cls):
    env = cls(n_particles=30)
    runs = []
    for seed in (3, 3, 4):
        env.core.seed(seed)
        env.reset()
        obs = [env.vilc_observation()]
        for k in range(20):
            env.step(np.concatenate([[np.sin(k)], env.gripper_action()]))
            obs.append(env.vilc_observation())
        runs.append((np.array(obs), env.water.positions().copy()))
    env.close()
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][1], runs[2][1])  # the seed sets the water's randomisation
    assert runs[0][0].shape[1] == cls.SPEC.obs_dim


@pytest.mark.parametrize("cls, kwargs", [
    (WaterFilling, dict(n_particles=0)),
    (WaterFilling, dict(n_particles=2.5)),
    (WaterFilling, dict(particle_radius=0.0)),
    (WaterFilling, dict(flow_rate=-1.0)),
    (WaterFilling, dict(flow_rate=500.0)),
    (WaterFilling, dict(spout_speed=0.0)),
    (WaterFilling, dict(spout_jitter=0.1)),
    (WaterFilling, dict(spout_height=0.05)),
    (WaterPouring, dict(tilt_angle=0.0)),
    (WaterPouring, dict(tilt_duration=0.0)),
    (WaterPouring, dict(target_size=(0.1, 0.1))),
    (WaterPouring, dict(pour_height=0.05)),
    (WaterPouring, dict(n_particles=2000)),
])
def test_bad_parameters_raise(cls, kwargs):
    with pytest.raises(ValueError):
        cls(**kwargs)
