"""VIC inside robosuite: Hooke's law, critical damping, the f_ext convention, plugin use."""
import numpy as np
import pytest
import robosuite
from robosuite.controllers import load_composite_controller_config

import vilc_tasks  # noqa: F401  (registers the controller, gripper and tasks)
from vilc_tasks.controllers import config_path, load_config
from vilc_tasks.controllers.vic import stiffness_to_action


def make_lift(robot="Panda", control_freq=10, **overrides):
    cfg = load_config("vic", robot=robot, reference="task", **overrides)
    env = robosuite.make("Lift", robots=robot, controller_configs=cfg, has_renderer=False,
                         has_offscreen_renderer=False, use_camera_obs=False, control_freq=control_freq,
                         horizon=10000, initialization_noise=None)
    env.reset()
    return env, env.robots[0].part_controllers["right"]


def push_at_eef(ctrl, force):
    """A pure force (N, world) at the end-effector point."""
    d, body = ctrl.state.d, ctrl.state.ft_body
    d.xfrc_applied[body, :3] = force
    d.xfrc_applied[body, 3:] = np.cross(ctrl.state.pos - d.xipos[body], force)


@pytest.mark.parametrize("robot", ["Panda", "IIWA", "UR5e"])
def test_hookes_law(robot):
    """A constant 10 N push along x, y, z at three stiffnesses deflects by f/K within 3 %."""
    env, ctrl = make_lift(robot)
    a = np.zeros(env.action_dim)
    for K in (200.0, 600.0, 1500.0):
        a[:3] = stiffness_to_action(np.full(3, K), ctrl.k_min, ctrl.k_max)
        for axis in range(3):
            F = np.zeros(3)
            F[axis] = 10.0
            for _ in range(30):  # 3 s: many time constants at these stiffnesses
                push_at_eef(ctrl, F)
                env.step(a)
            dev = ctrl.state.pos - ctrl.goal_pos
            assert dev[axis] == pytest.approx(10.0 / K, rel=0.03), (robot, K, axis, dev)
            assert np.all(np.abs(np.delete(dev, axis)) < 0.03 * 10.0 / K + 5e-4)
            push_at_eef(ctrl, np.zeros(3))
            for _ in range(15):
                env.step(a)


def test_hooke_fails_without_force_feedback():
    """Without inertia shaping the deflection is not f/K: the test above can fail."""
    env, ctrl = make_lift(fext_feedback=False)
    a = np.zeros(env.action_dim)
    a[:3] = stiffness_to_action(np.full(3, 300.0), ctrl.k_min, ctrl.k_max)
    for _ in range(30):
        push_at_eef(ctrl, np.array([10.0, 0, 0]))
        env.step(a)
    dev = (ctrl.state.pos - ctrl.goal_pos)[0]
    assert abs(dev / (10.0 / 300.0) - 1.0) > 0.1


@pytest.mark.parametrize("K", [100.0, 800.0])
def test_reference_step_overshoot_below_2_percent(K):
    env, ctrl = make_lift(control_freq=100)
    a = np.zeros(env.action_dim)
    a[:3] = stiffness_to_action(np.full(3, K), ctrl.k_min, ctrl.k_max)
    for _ in range(20):
        env.step(a)
    for axis in range(3):
        p0, g0 = ctrl.state.pos.copy(), ctrl.goal_pos.copy()
        step = np.zeros(3)
        step[axis] = 0.05
        ctrl.set_reference(g0 + step)
        peak = 0.0
        for _ in range(300):  # 3 s sampled at 100 Hz
            env.step(a)
            peak = max(peak, ctrl.state.pos[axis] - p0[axis])
        final = ctrl.state.pos[axis] - p0[axis]
        assert final == pytest.approx(0.05, abs=1e-3)
        assert (peak - 0.05) / 0.05 < 0.02, (K, axis, peak)


def test_fext_convention_and_gripper_weight_compensated():
    """At rest f_ext ~ 0 (the 0.52 kg gripper's weight removed); a push along +x reads +x."""
    env, ctrl = make_lift()
    a = np.zeros(env.action_dim)
    for _ in range(10):
        env.step(a)
    assert ctrl.state.sub_mass > 0.4
    assert np.linalg.norm(ctrl.last_wrench[:3]) < 0.2
    for _ in range(10):
        push_at_eef(ctrl, np.array([8.0, -3.0, 5.0]))
        env.step(a)
    assert np.allclose(ctrl.last_wrench[:3], [8.0, -3.0, 5.0], atol=0.2)


def test_json_loads_through_robosuite_loader_and_builtin_task_runs():
    cfg = load_composite_controller_config(controller=str(config_path("vic")))
    assert cfg["type"] == "VILC" and cfg["body_parts"]["right"]["type"] == "VIC"
    env = robosuite.make("Lift", robots="Panda", controller_configs=cfg, has_renderer=False,
                         has_offscreen_renderer=False, use_camera_obs=False, control_freq=10)
    env.reset()
    assert env.action_dim == 6 + 3 + 1  # pose increment, stiffness, gripper
    a = np.zeros(env.action_dim)
    a[0] = 1.0  # +x increment
    x0 = env.robots[0].part_controllers["right"].state.pos.copy()
    for _ in range(10):
        env.step(a)
    x1 = env.robots[0].part_controllers["right"].state.pos
    assert x1[0] - x0[0] > 0.1  # ten 2 cm increments, tracked at the default stiffness


def test_nan_action_rejected_by_controller():
    env, ctrl = make_lift()
    a = np.zeros(env.action_dim)
    a[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(a)


def test_tasks_registered_by_class_name():
    for name in ("CartesianCompliance", "FallingObject", "Push", "DrawerOpening"):
        assert name in robosuite.ALL_ENVIRONMENTS
    env = robosuite.make("FallingObject", robots="Panda", reward_shaping=True, use_object_obs=False)
    env.reset()
    assert np.isfinite(env.step(np.zeros(env.action_dim))[1])


@pytest.mark.parametrize("name", ["vic_force", "hfmc"])
def test_force_controllers_build_in_builtin_task(name):
    """VIC_FORCE and HFMC run as robosuite arm parts; HFMC seeks contact downwards in free space."""
    cfg = load_config(name, reference="task")
    env = robosuite.make("Lift", robots="Panda", controller_configs=cfg, has_renderer=False,
                         has_offscreen_renderer=False, use_camera_obs=False, control_freq=10, horizon=100,
                         initialization_noise=None)
    env.reset()
    ctrl = env.robots[0].part_controllers["right"]
    assert env.action_dim == 2 + 1  # two force-control gains, gripper
    z0 = ctrl.state.pos[2]
    for _ in range(20):
        env.step(np.zeros(env.action_dim))
    assert np.all(np.isfinite(ctrl.torques))
    if name == "hfmc":
        assert ctrl.state.pos[2] < z0 - 1e-3  # the force loop drives the tool towards a surface below
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_dim, np.nan))


@pytest.mark.parametrize("robot", ["Sawyer", "Kinova3", "Jaco"])
def test_other_single_arm_robots_hooke_along_y(robot):
    env, ctrl = make_lift(robot)
    a = np.zeros(env.action_dim)
    a[:3] = stiffness_to_action(np.full(3, 600.0), ctrl.k_min, ctrl.k_max)
    readings = []
    for i in range(30):
        push_at_eef(ctrl, np.array([0.0, 10.0, 0.0]))
        env.step(a)
        if i >= 20:  # steady state; the median ignores the rattle spikes of some grippers' fingers (Kinova3)
            readings.append(ctrl.last_wrench[:3].copy())
    dev = ctrl.state.pos - ctrl.goal_pos
    assert dev[1] == pytest.approx(10.0 / 600.0, rel=0.03)
    assert np.allclose(np.median(readings, axis=0), [0.0, 10.0, 0.0], atol=0.2)


def _rollout(task, held, steps=12, **kwargs):
    """(qpos, qvel, ctrl, reward, observation) per step of ``task`` under seeded random actions,
    with the held substep path (``held``) or robosuite's own per-substep path."""
    from vilc_tasks.robosuite.controllers import HeldSubstep

    env = robosuite.make(task, seed=5, **kwargs)
    try:
        env.reset()
        assert env._held_substep is not None  # every task's robot qualifies
        if not held:
            env._held_substep = None
        rng = np.random.default_rng(2)
        rows = []
        for _ in range(steps):
            obs, reward, _, _ = env.step(rng.uniform(-1.0, 1.0, env.action_dim))
            d = env.sim.data
            rows.append(np.concatenate([d.qpos, d.qvel, d.ctrl, [reward]] + [np.ravel(v) for v in obs.values()]))
        assert isinstance(HeldSubstep.build(env.robots[0]), HeldSubstep)
        return np.array(rows)
    finally:
        env.close()


@pytest.mark.parametrize("task,kwargs", [("CartesianCompliance", {}), ("Push", {}),
                                         ("SweepForceTracking", {"controller": "hfmc"})],
                         ids=["cc", "push-gripper", "sweep-hfmc-own-goal"])
def test_held_substep_is_robosuites_path_bit_for_bit(task, kwargs):
    """Between policy steps the env skips robosuite's per-substep bookkeeping; the states,
    controls, rewards and observations are those of robosuite's own path, exactly."""
    fast, slow = _rollout(task, True, **kwargs), _rollout(task, False, **kwargs)
    assert fast.shape == slow.shape
    assert np.array_equal(fast, slow), float(np.abs(fast - slow).max())


def test_held_substep_only_for_our_arm_and_simple_grippers():
    """robosuite's own controllers (OSC on Lift) keep robosuite's path."""
    from vilc_tasks.robosuite.controllers import HeldSubstep

    env = robosuite.make("Lift", robots="Panda", has_renderer=False, has_offscreen_renderer=False,
                         use_camera_obs=False)
    try:
        assert HeldSubstep.build(env.robots[0]) is None
    finally:
        env.close()
