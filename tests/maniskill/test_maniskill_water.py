"""WaterFilling / WaterPouring on ManiSkill: mass conservation, sensed weight, stiffness vs sag,
pouring, determinism, and parity with the robosuite twins (tests/robosuite/test_water.py)."""
import inspect

import numpy as np
import pytest

from vilc_tasks.controllers.vic import stiffness_to_action
from vilc_tasks.maniskill.tasks.water import (
    CONTACT_OFFSET,
    SIM_FREQ_WATER,
    SOLVER_POSITION_ITERATIONS,
    WATER_BIT,
    WaterFilling,
    WaterPouring,
)

G = 9.81
PARTS = ("n_in_cup", "n_in_target", "n_spilled", "n_airborne", "n_unreleased")
#: measured on the robosuite twins with the same rollouts (100 particles, seed 0)
ROBOSUITE = {
    "fill_weight_rise_n": 0.5136,  # -(f_z - f_z0) with all 100 particles settled in the cup, K_z = 2000
    "fill_sag_soft_mm": 26.79,  # settled sag at K_z = 20 N/m (W / K = 25.68 mm)
    "pour_weight_n": 0.5133,  # -f_z0 with the full cup before the tilt
    "pour_fraction_in_target": 1.0,
}


def water_robot_contacts(env) -> int:
    """Contacts between a water sphere and a robot link other than the cup (must never happen)."""
    n = 0
    for c in env.scene.px.get_contacts():
        names = [b.entity.name for b in c.bodies]
        water = [name.split("_", 1)[-1].startswith("water") for name in names]
        if sum(water) == 1:
            other = c.bodies[water.index(False)]
            if type(other).__name__ == "PhysxArticulationLinkComponent" and other.entity.name != "vilc_cup":
                n += 1
    return n


def rollout(env, K: float, seed: int = 0, steps=None):
    """Episode at constant K_z (N/m); returns the weight reading at t = 0 and the infos."""
    env.vilc_reset(seed)
    a = np.atleast_1d(stiffness_to_action(K, env.SPEC.k_min, env.SPEC.k_max))
    f0 = env.core.arm.last_wrench[2]
    infos = []
    for _ in range(steps or env.horizon):
        _, info = env.vilc_step(a)
        info = dict(info)
        info["n_lost"] = env.water.n_lost()
        info["robot_contacts"] = water_robot_contacts(env)
        infos.append(info)
    return f0, infos


def assert_conserved(infos, n):
    for info in infos:
        assert sum(info[k] for k in PARTS) == n
        assert info["n_lost"] == 0
        assert info["robot_contacts"] == 0


@pytest.fixture(scope="module")
def filling():
    env = WaterFilling(obs_mode="none")  # defaults: 100 particles
    stiff = rollout(env, 2000.0)
    soft = rollout(env, env.SPEC.k_min)
    yield env, stiff, soft
    env.close()


@pytest.fixture(scope="module")
def pouring():
    env = WaterPouring(obs_mode="none")  # defaults: 100 particles, 120 deg tilt
    f0, infos = rollout(env, 1000.0)
    yield env, f0, infos
    env.close()


def test_scene_settings_and_particle_mass(filling):
    env = filling[0]
    assert env.sim_freq == SIM_FREQ_WATER == 200
    cfg = env.sim_config.scene_config
    assert (cfg.contact_offset, cfg.solver_position_iterations) == (CONTACT_OFFSET, SOLVER_POSITION_ITERATIONS)
    mass = 1000 * 4 / 3 * np.pi * 0.005**3
    assert np.allclose([b.mass for b in env.water.bodies], mass)
    assert env.water.total_mass == pytest.approx(100 * mass)
    for body in env.water.bodies:  # water touches only surfaces carrying the water bit
        assert [list(s.get_collision_groups())[:2] for s in body.get_collision_shapes()] == [[WATER_BIT, WATER_BIT]]
    cup = env.agent.robot.links_map["vilc_cup"]._objs[0]
    assert all(s.get_collision_groups()[0] & WATER_BIT for s in cup.get_collision_shapes())
    hand = env.agent.robot.links_map["panda_hand"]._objs[0]
    assert not any(s.get_collision_groups()[0] & WATER_BIT for s in hand.get_collision_shapes())


def test_filling_conserves_water_and_cup_catches_it(filling):
    env, (_, stiff), (_, soft) = filling
    n = env.water.n
    for infos in (stiff, soft):
        assert_conserved(infos, n)
        assert infos[0]["n_unreleased"] == n  # 25 particles/s from 0.5 s: 13 released by t = 1 s
        assert infos[9]["n_unreleased"] == n - 13
        last = infos[-1]
        assert last["n_unreleased"] == 0 and last["n_airborne"] == 0
        assert last["n_in_cup"] + last["n_spilled"] == n
        assert last["n_in_cup"] >= 0.95 * n
    masses = [i["water_mass"] for i in stiff]  # the held mass grows while the water runs
    assert masses[4] == 0 and masses[-1] > 0.9 * env.water.total_mass
    assert np.all(np.diff(masses) >= -env.water.mass)


def test_filling_sensed_force_is_held_weight(filling):
    env, (f0, stiff), _ = filling
    ratio = [-(i["f_ext"][2] - f0) / (i["n_in_cup"] * env.water.mass * G) for i in stiff[20:45]]
    # while the water runs, single readings carry particle impacts (PhysX contacts are rigid; the
    # robosuite twin's spread 0.025, here ~0.1-0.2): their mean is the held weight (robosuite 0.98)
    assert stiff[20]["n_in_cup"] > 0.2 * env.water.n
    assert np.mean(ratio) == pytest.approx(1.0, abs=0.1)
    last = stiff[-1]  # settled: the reading rise is the held weight
    assert last["n_in_cup"] >= 0.95 * env.water.n
    assert -(last["f_ext"][2] - f0) == pytest.approx(last["n_in_cup"] * env.water.mass * G, rel=0.05)
    assert -(stiff[-1]["f_ext"][2] - f0) == pytest.approx(ROBOSUITE["fill_weight_rise_n"], rel=0.05)


def test_filling_stiffness_holds_pose_minimum_sags(filling):
    env, (_, stiff), (_, soft) = filling
    sag_stiff = max(i["goal_pos"][2] - i["eef_pos"][2] for i in stiff)
    sag_soft = max(i["goal_pos"][2] - i["eef_pos"][2] for i in soft)
    assert sag_stiff < 0.003
    assert sag_soft > 5 * sag_stiff
    for infos, K in ((stiff, 2000.0), (soft, env.SPEC.k_min)):  # Hooke: settled sag = W / K_z
        last = infos[-1]
        weight = last["n_in_cup"] * env.water.mass * G
        assert last["goal_pos"][2] - last["eef_pos"][2] == pytest.approx(weight / K, rel=0.1)
    last = soft[-1]
    assert 1000 * (last["goal_pos"][2] - last["eef_pos"][2]) == pytest.approx(ROBOSUITE["fill_sag_soft_mm"], rel=0.1)
    metrics = env.episode_metrics()
    assert metrics["max_deviation_mm"] == pytest.approx(1000 * max(i["deviation"] for i in soft))
    assert metrics["water_mass"] == pytest.approx(last["water_mass"])


def test_pouring_transfers_water_into_target_cup(pouring):
    env, f0, infos = pouring
    n = env.water.n
    assert_conserved(infos, n)
    weight = n * env.water.mass * G
    assert infos[0]["n_in_cup"] == n and -f0 == pytest.approx(weight, rel=0.05)
    assert -f0 == pytest.approx(ROBOSUITE["pour_weight_n"], rel=0.05)
    last = infos[-1]
    assert last["fraction_in_target"] >= 0.8 and last["is_success"]
    assert last["fraction_in_target"] >= ROBOSUITE["pour_fraction_in_target"] - 0.1
    assert last["water_mass"] < 0.05 * env.water.total_mass
    assert abs(last["f_ext"][2]) < 0.05 * weight  # the sensed weight left with the water
    assert last["tilt"] == pytest.approx(env.tilt_angle, abs=np.radians(3))
    assert infos[4]["tilt"] < np.radians(1)  # still level before tilt_start
    assert max(i["deviation"] for i in infos) < 0.003
    metrics = env.episode_metrics()
    assert metrics["success"] == 1.0 and metrics["fraction_in_target"] == last["fraction_in_target"]


@pytest.mark.parametrize("cls", [WaterFilling, WaterPouring])
def test_same_seed_same_trajectory(cls):
    env = cls(obs_mode="none", n_particles=30)
    runs = []
    for seed in (3, 3, 4):
        env.vilc_reset(seed)
        obs = [env.vilc_observation()]
        for k in range(15):
            env.vilc_step(np.array([np.sin(k)]))
            obs.append(env.vilc_observation())
        runs.append((np.array(obs), env.water.positions().copy()))
    env.close()
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][1], runs[2][1])  # the seed sets the water's randomisation
    assert runs[0][0].shape[1] == cls.SPEC.obs_dim


ROBOSUITE_ONLY = {"robots", "alpha_Q", "alpha_R", "controller_overrides", "controller_configs", "control_freq",
                  "horizon", "kwargs"}


@pytest.mark.parametrize("name", ["WaterFilling", "WaterPouring"])
def test_parameters_metrics_and_info_match_robosuite_twin(name, filling, pouring):
    from vilc_tasks.robosuite.tasks import water
    twin_cls = getattr(water, name)
    env, infos = (filling[0], filling[1][1]) if name == "WaterFilling" else (pouring[0], pouring[2])
    ours = inspect.signature(type(env).__init__).parameters
    for p in inspect.signature(twin_cls.__init__).parameters.values():
        if p.name in ROBOSUITE_ONLY or p.name == "self":
            continue
        assert p.name in ours and ours[p.name].default == p.default, p.name
    twin = twin_cls(n_particles=4, horizon=2)
    try:
        twin.vilc_reset(0)
        _, twin_info = twin.vilc_step(np.zeros(1))
        assert set(env.episode_metrics()) == set(twin.episode_metrics())
        assert set(twin_info) <= set(infos[-1])
        assert set(infos[-1]) - set(twin_info) <= {"n_lost", "robot_contacts"}  # added by rollout()
        assert env.vilc_observation().shape == twin.vilc_observation().shape
    finally:
        twin.close()


@pytest.mark.parametrize("cls, kwargs", [
    (WaterFilling, dict(n_particles=0)),
    (WaterFilling, dict(n_particles=2.5)),
    (WaterFilling, dict(particle_radius=0.0)),
    (WaterFilling, dict(flow_rate=500.0)),
    (WaterFilling, dict(spout_height=0.05)),
    (WaterPouring, dict(tilt_angle=0.0)),
    (WaterPouring, dict(target_size=(0.1, 0.1))),
    (WaterPouring, dict(n_particles=2000)),
])
def test_bad_parameters_raise(cls, kwargs):
    with pytest.raises(ValueError):
        cls(obs_mode="none", **kwargs)
