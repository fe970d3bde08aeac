"""DrawerOpening on ManiSkill: the drawer articulation, the scripted pull and the robosuite twin's metrics."""
from __future__ import annotations

import numpy as np
import pytest

from vilc_tasks.maniskill.tasks.drawer_opening import DRAWER_MASS, SLIDE_ARMATURE, DrawerOpening

#: robosuite's final opening (m) of the scripted pull (constant K_x action), seeds 0 and 1
#: (``gym.make("vilc/DrawerOpening-v0")``, ``episode_metrics()["opening_m"]``)
ROBOSUITE_OPENING = {1.0: (0.1484, 0.1448), 0.0: (0.1458, 0.1433)}


def rollout(env: DrawerOpening, action: float, seed: int = 0, steps: int = 50):
    env.vilc_reset(seed)
    infos = [env.vilc_step(np.array([action]))[1] for _ in range(steps)]
    return infos, env.episode_metrics()


@pytest.fixture(scope="module")
def env():
    return DrawerOpening(obs_mode="none")


@pytest.fixture(scope="module")
def pulls(env):
    """Full episodes, seed 0: K_x = 2000 (a = 1), 1010 (a = 0) and 20 N/m (a = -1)."""
    return {a: rollout(env, a) for a in (1.0, 0.0, -1.0)}


def test_seeded_determinism(env):
    seqs = []
    for e in (env, DrawerOpening(obs_mode="none")):
        e.vilc_reset(4)
        seq = [e.vilc_observation()]
        for _ in range(8):
            e.vilc_step(np.array([0.3]))
            seq.append(e.vilc_observation())
        seqs.append((np.array(seq), e.slide_friction))
    assert seqs[0][0].shape == (9, env.SPEC.obs_dim)
    np.testing.assert_array_equal(seqs[0][0], seqs[1][0])
    assert seqs[0][1] == seqs[1][1]
    frictions = {(env.vilc_reset(s), env.slide_friction)[1] for s in range(4)}
    assert len(frictions) == 4 and all(6.0 <= f <= 10.0 for f in frictions)


def test_start_in_handle(env):
    env.vilc_reset(0)
    assert env.opening() == 0.0
    tcp = env.core.arm.state.pos
    handle = env.handle_pos()
    # fingertips between the bar and the drawer front, at the bar's height
    np.testing.assert_allclose(tcp - handle, [0.024, 0.0, 0.0], atol=2e-3)
    assert np.all(env.agent.robot.get_qpos()[0, 7:].numpy() < 0.005)  # fingers closed


def test_scripted_pull_matches_robosuite(pulls):
    for a, rs in ROBOSUITE_OPENING.items():
        infos, m = pulls[a]
        assert abs(m["opening_m"] - rs[0]) < 0.2 * rs[0], (a, m["opening_m"], rs)
        openings = np.array([i["opening_m"] for i in infos])
        assert np.all(np.diff(openings) > -2e-3)  # the drawer is pulled, never pushed back
        assert openings[4] < 0.002 < openings[12]  # it follows the reference from t_command = 0.5 s on
    infos, m = pulls[1.0]
    assert m["success"] == 1.0 and infos[-1]["is_success"] and not infos[5]["is_success"]
    assert m["mean_stiffness"] == pytest.approx(2000.0)


def test_soft_pull_does_not_open(pulls):
    # K_x = 20 N/m pulls at most 3 N, below the slide's 6 - 10 N dry friction
    # (robosuite: 0.03 m, its fingers wedge in the handle; both fail)
    infos, m = pulls[-1.0]
    assert m["opening_m"] < 0.005 and m["success"] == 0.0
    assert m["max_deviation_m"] > 0.1  # the end-effector stays behind its reference


def test_slide_friction_and_inertia(env):
    env.vilc_reset(2)
    f = env.slide_friction
    px = env._drawer_px
    for force, moves in ((f - 1.0, False), (f + 2.0, True)):
        env._reset_drawer()
        for _ in range(50):  # 0.1 s (the front stays clear of the fingers), no viscous damping (no task hook)
            px.set_qf(np.array([force], dtype=np.float32))
            env.core.substep()
        x = env.opening()
        if not moves:
            assert x < 1e-4, (force, x)
        else:
            accel = 2.0 * x / 0.1**2
            assert accel == pytest.approx(2.0 / (DRAWER_MASS + SLIDE_ARMATURE), rel=0.15), accel


def test_interface_matches_robosuite(env):
    from vilc_tasks.robosuite.tasks import drawer_opening as rs
    twin = rs.DrawerOpening()
    twin.vilc_reset(0)
    _, rs_info = twin.vilc_step(np.array([0.0]))
    env.vilc_reset(0)
    _, info = env.vilc_step(np.array([0.0]))
    assert set(env.episode_metrics()) == set(twin.episode_metrics())
    assert set(twin.task_info()) <= set(info) and set(env.task_info()) == set(twin.task_info())
    assert env.vilc_observation().shape == twin.vilc_observation().shape
    assert env.slide_friction == pytest.approx(twin.sim.model.dof_frictionloss[twin.slide_qvel])
