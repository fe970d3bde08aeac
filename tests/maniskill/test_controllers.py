"""Our control modes on ManiSkill: Hooke's law, the wrench estimate, ManiSkill's own tasks."""
import gymnasium as gym
import numpy as np
import pytest

import vilc_tasks  # noqa: F401  (registers the control modes and tasks)
from vilc_tasks.maniskill.tasks import TASKS

K_MIN, K_MAX = 20.0, 2000.0


def _action(K):
    return 2.0 * (np.asarray(K, dtype=float) - K_MIN) / (K_MAX - K_MIN) - 1.0


@pytest.fixture(scope="module")
def cc():
    env = TASKS["CartesianCompliance"](obs_mode="none", force_profile="constant")
    yield env
    env.close()


@pytest.mark.parametrize("K", [100.0, 500.0, 1500.0])
def test_hookes_law_three_axes(cc, K):
    """Steady-state deflection f / K within 3% along x, y and z (10 N push, 3 s)."""
    for axis in range(3):
        f = np.zeros(3)
        f[axis] = 10.0
        cc.profile.constant_force = f
        cc.vilc_reset(seed=axis)
        home = cc.core.home_pos.copy()
        for _ in range(30):
            cc.vilc_step(np.full(3, _action(K)))
        d = cc.core.arm.state.pos - home
        assert d[axis] == pytest.approx(10.0 / K, rel=0.03), (axis, d)
        others = np.delete(d, axis)
        assert np.all(np.abs(others) < 0.03 * 10.0 / K + 2e-4)


def test_sensed_wrench_equals_the_push(cc):
    """The incoming-joint-force estimate reads the applied push (env-on-robot) within 0.1 N at rest."""
    cc.profile.constant_force = np.array([4.0, -6.0, 8.0])
    cc.vilc_reset(seed=0)
    for _ in range(25):
        cc.vilc_step(np.full(3, _action(800.0)))
    assert np.allclose(cc.core.arm.last_wrench[:3], [4.0, -6.0, 8.0], atol=0.1)


def test_critical_damping_no_overshoot(cc):
    """A 10 N step along x: the deflection rises to f / K without overshooting by more than 2%."""
    cc.profile.constant_force = np.array([10.0, 0.0, 0.0])
    cc.vilc_reset(seed=0)
    home = cc.core.home_pos.copy()
    xs = []
    for _ in range(20):
        cc.vilc_step(np.full(3, _action(300.0)))
        xs.append(cc.core.arm.state.pos[0] - home[0])
    assert max(xs) <= 1.02 * 10.0 / 300.0
    assert xs[-1] == pytest.approx(10.0 / 300.0, rel=0.03)


def test_vic_mode_on_maniskill_own_task():
    """control_mode="vic" on ManiSkill's PushCube-v1: pose increments move the TCP, the stiffness
    sets the deflection under a push, the original modes are still there."""
    env = gym.make("PushCube-v1", control_mode="vic", obs_mode="state")
    u = env.unwrapped
    assert "pd_ee_delta_pose" in u.agent.supported_control_modes
    env.reset(seed=0)
    arm = u.agent.controller.controllers["arm"]
    start = arm.state.pos.copy()
    a = np.zeros(env.action_space.shape, np.float32)  # [pose increment (6), K (3), gripper (1)]
    a[0] = 0.5  # +1 cm per step along x
    a[6:9] = _action(1500.0)
    for _ in range(5):
        env.step(a)
    a[0] = 0.0
    for _ in range(10):
        env.step(a)
    moved = arm.state.pos - start
    assert moved[0] == pytest.approx(0.05, abs=0.004) and abs(moved[1]) < 0.004
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan, np.float32))
    env.close()


def test_unknown_law_setting_is_refused():
    from vilc_tasks.controllers.config import ConfigError
    from vilc_tasks.maniskill.robots import Panda, task_agent

    with pytest.raises(ConfigError, match="stifness"):
        task_agent(Panda, {"vic": {"stifness": 100}})
    with pytest.raises(ValueError, match="our modes are"):
        task_agent(Panda, {"vicc": {}})


def test_sapien_glue_kernels_match_sapien(cc):
    """The compiled SAPIEN reads: quaternion -> rotation as SAPIEN's own, the world-frame Jacobian
    and the arm's mass matrix as pinocchio's (rows rotated, arm joints picked)."""
    import sapien

    from vilc_tasks.maniskill.controllers import _arm_model, quat_matrix

    rng = np.random.default_rng(0)
    for _ in range(5):
        qw = rng.normal(size=4)
        qw /= np.linalg.norm(qw)
        assert np.allclose(quat_matrix(qw), sapien.Pose(q=qw).to_transformation_matrix()[:3, :3], atol=1e-6)
    cc.vilc_reset(seed=0)
    st = cc.core.arm.state
    qpos = st.px.get_qpos().astype(float)
    J_local = st.pin.compute_single_link_local_jacobian(qpos, st.ee_index)[:, st.idx]
    R = st.ee.entity_pose.to_transformation_matrix()[:3, :3]
    H_full = st.pin.compute_generalized_mass_matrix(qpos)
    J, H, Lam, Jbar = _arm_model(st.pin.compute_single_link_local_jacobian(qpos, st.ee_index), H_full, st.idx,
                                 st.ee.entity_pose.q)
    assert np.allclose(J, np.vstack([R @ J_local[:3], R @ J_local[3:]]), atol=1e-6)
    assert np.array_equal(H, H_full[np.ix_(st.idx, st.idx)])
    assert np.allclose(Lam, np.linalg.inv(J @ np.linalg.solve(H, J.T)), rtol=1e-6)


def test_torque_estimated_once_per_control_step_reads_as_every_update(monkeypatch):
    """The wrench torque, estimated only at each control step's last update, is what an
    observation would read with one estimate per update (the laws never use it)."""
    from vilc_tasks.maniskill.controllers import SapienArmState

    def run():
        env = TASKS["CartesianCompliance"](obs_mode="none")
        env.vilc_reset(seed=1)
        wrenches = []
        for k in range(6):
            env.vilc_step(np.full(3, np.sin(k)))
            wrenches.append(env.core.arm.last_wrench.copy())
        env.close()
        return np.array(wrenches)

    once = run()
    monkeypatch.setattr(SapienArmState, "torque_due", property(lambda self: True, lambda self, value: None),
                        raising=False)
    every = run()
    assert np.array_equal(once, every) and np.abs(once[:, 3:]).max() > 1e-6
