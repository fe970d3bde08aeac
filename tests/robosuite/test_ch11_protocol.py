"""Chapter-11 protocol on the real robosuite tasks: the training mode's per-step excitation, the
linear-Q cost option, and the common 3-axis interface for transfer."""
import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import vilc_tasks  # noqa: F401
from vilc_tasks import CommonStiffness
from vilc_tasks.agents.base import EnvBinding
from vilc_tasks.agents.registry import make_agent
from vilc_tasks.specs.base import LINEAR_Q_SLOPE, impedance_cost
from vilc_tasks.specs.cartesian_compliance import CARTESIAN_COMPLIANCE


def _run(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out = [(obs, None, None, {})]
    for a in actions:
        obs, r, _, _, info = env.step(a)
        out.append((obs, a, r, info))
    return out


def test_train_mode_draws_a_new_push_and_goal_every_control_step():
    env = gym.make("vilc/CartesianCompliance-v0", force_profile="train")
    lay = env.unwrapped.obs_layout
    steps = _run(env, [np.zeros(3, np.float32)] * 6)
    home = steps[0][0][lay["goal_pos"]]
    pushes = np.array([s[3]["external_force"] for s in steps[1:]])
    goals = np.array([s[0][lay["goal_pos"]] for s in steps[1:]])
    assert np.all(np.abs(pushes) <= 20.0) and np.all(np.abs(goals - home) <= 0.1 + 1e-6)
    assert np.all(np.abs(np.diff(pushes, axis=0)) > 0) and np.all(np.abs(np.diff(goals, axis=0)) > 0)
    # the draw acts over its whole step: the step's sensed force is its push (K = 20 N/m: slow arm)
    sensed = np.array([s[0][lay["f_ext"]] for s in steps[1:]])
    np.testing.assert_allclose(sensed, pushes, atol=0.5)
    # the pushes and goals spread over their ranges, not a constant offset
    assert np.ptp(pushes) > 10.0 and np.ptp(goals - home) > 0.05
    env.close()


def test_train_mode_hold_option_keeps_each_draw_one_second():
    env = gym.make("vilc/CartesianCompliance-v0", force_profile="train", resample_period=1.0)
    lay = env.unwrapped.obs_layout
    steps = _run(env, [np.zeros(3, np.float32)] * 12)
    pushes = np.array([s[3]["external_force"] for s in steps[1:]])
    goals = np.array([s[0][lay["goal_pos"]] for s in steps[1:]])
    assert np.all(pushes[:10] == pushes[0]) and np.all(goals[:10] == goals[0])
    assert np.all(pushes[10:] == pushes[10]) and np.all(pushes[10] != pushes[0]) and np.all(goals[10] != goals[0])
    env.close()
    with pytest.raises(ValueError, match="resample_period must be None"):
        gym.make("vilc/CartesianCompliance-v0", force_profile="train", resample_period=0.0)


@pytest.mark.parametrize("q_mode", ["constant", "linear"])
def test_env_reward_is_the_pure_reward_under_each_q_mode(q_mode):
    env = gym.make("vilc/CartesianCompliance-v0", force_profile="train", q_mode=q_mode)
    base = env.unwrapped
    assert base.weights.q_mode == q_mode
    assert base.weights.q_growth == (LINEAR_Q_SLOPE if q_mode == "linear" else 0.0)
    rng = np.random.default_rng(1)
    steps = _run(env, [rng.uniform(-1, 1, 3).astype(np.float32) for _ in range(10)], seed=3)
    for (obs, _, _, _), (next_obs, a, r, _) in zip(steps[:-1], steps[1:]):
        assert r == pytest.approx(float(base.reward_fn(obs.astype(float), a.astype(float), next_obs.astype(float))),
                                  rel=1e-9)
    assert base.episode_metrics()["q_growth_per_m"] == base.weights.q_growth
    env.close()


def test_linear_q_grows_with_the_deviation_on_real_transitions():
    """Same seed and actions, so the same physics: the linear mode's tracking part is the constant
    mode's times 1 + LINEAR_Q_SLOPE * ||ds_pos||, i.e. Q doubles at 1 cm of deviation."""
    actions = [np.full(3, -1.0, np.float32)] * 8  # K = 20 N/m: pushed several cm from the goal
    runs = {m: _run(gym.make("vilc/CartesianCompliance-v0", force_profile="train", q_mode=m), actions, seed=5)
            for m in ("constant", "linear")}
    w = gym.make("vilc/CartesianCompliance-v0").unwrapped.weights
    lay = gym.make("vilc/CartesianCompliance-v0").unwrapped.obs_layout
    stiff = w.alpha_R * w.r * 3 * 20.0 ** 2
    devs = []
    for (o_c, _, r_c, _), (o_l, _, r_l, _) in zip(runs["constant"][1:], runs["linear"][1:]):
        np.testing.assert_array_equal(o_c, o_l)
        d = float(np.linalg.norm(o_c[lay["goal_pos"]] - o_c[lay["eef_pos"]]))
        devs.append(d)
        assert (-r_l - stiff) == pytest.approx((-r_c - stiff) * (1.0 + LINEAR_Q_SLOPE * d), rel=1e-6)
    assert max(devs) > 0.02  # the check covers deviations where linear Q is > 3 Q
    # the effective Q (tracking cost / squared deviation) is linear in the deviation
    lin = CARTESIAN_COMPLIANCE.cost_weights(q_mode="linear")
    d = np.array([0.001, 0.01, 0.1])
    err = np.stack([d, 0 * d, 0 * d], -1)
    q_eff = impedance_cost(err, np.zeros_like(err), np.zeros((3, 1)), lin) / d ** 2
    np.testing.assert_allclose(q_eff, lin.q_pos * (1 + 100.0 * d), rtol=1e-12)
    assert q_eff[1] == pytest.approx(2 * lin.q_pos)


def test_q_mode_rejects_unknown_values_and_force_tracking():
    with pytest.raises(ValueError, match=r"q_mode must be one of \('constant', 'linear'\)"):
        gym.make("vilc/Push-v0", q_mode="quadratic")
    with pytest.raises(ValueError, match="supports only 'constant'"):
        gym.make("vilc/SweepForceTracking-v0", q_mode="linear")


WRAPPED = ("CartesianCompliance", "FallingObject", "Push", "DrawerOpening")


def test_wrapped_tasks_share_spaces_and_contract_and_pass_check_env():
    envs = {t: CommonStiffness(gym.make(f"vilc/{t}-v0")) for t in WRAPPED}
    ref = EnvBinding.from_env(envs["CartesianCompliance"])
    raw = EnvBinding.from_env(gym.make("vilc/CartesianCompliance-v0"))
    assert ref.differences(raw) == []  # the common interface is CartesianCompliance's own
    for t, env in envs.items():
        assert env.action_space == envs["CartesianCompliance"].action_space
        assert env.observation_space == envs["CartesianCompliance"].observation_space
        assert EnvBinding.from_env(env).differences(ref) == [], t
    assert envs["Push"].task_adapted_dofs == ("x", "y") and envs["DrawerOpening"].task_adapted_dofs == ("x",)
    check_env(envs["FallingObject"], warn=True, skip_render_check=True)
    with pytest.raises(ValueError, match="stiffness tasks"):
        CommonStiffness(gym.make("vilc/SweepForceTracking-v0"))


def test_held_axes_are_ignored_and_the_reward_is_the_tasks():
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, 3).astype(np.float32) for _ in range(12)]
    other = [a.copy() for a in actions]
    for a in other:
        a[:2] = rng.uniform(-1, 1, 2)  # FallingObject adapts z only: x, y are held at 1000 N/m
    wrapped = CommonStiffness(gym.make("vilc/FallingObject-v0"))
    a_run, b_run = _run(wrapped, actions, seed=2), _run(wrapped, other, seed=2)
    task = gym.make("vilc/FallingObject-v0")
    t_run = _run(task, [a[2:] for a in actions], seed=2)
    lay = task.unwrapped.obs_layout
    for (oa, _, ra, _), (ob, _, rb, _), (ot, _, rt, _) in zip(a_run, b_run, t_run):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb == rt
        np.testing.assert_array_equal(oa[:12], ot[:12])
        np.testing.assert_array_equal(oa[12:], [1000.0, 1000.0, ot[lay["stiffness"]][0]])
    for (obs, _, _, _), (nobs, a, r, _) in zip(a_run[:-1], a_run[1:]):
        assert r == pytest.approx(float(wrapped.reward_fn(obs.astype(float), a.astype(float), nobs.astype(float))),
                                  rel=1e-6)


def test_an_agent_bound_on_compliance_acts_unchanged_on_the_other_wrapped_tasks(tmp_path):
    agent = make_agent("force_scheduled", d_allow=0.01)
    agent.train(CommonStiffness(gym.make("vilc/CartesianCompliance-v0")), 0, 0)
    path = tmp_path / "agent.npz"
    agent.save(path)
    for t in ("Push", "DrawerOpening"):
        env = CommonStiffness(gym.make(f"vilc/{t}-v0", horizon=5))
        loaded = type(agent).load(path, env=env)  # refuses other dimensions: none here
        obs, info = env.reset(seed=0)
        loaded.reset()
        for _ in range(5):
            obs, r, _, _, info = env.step(loaded.act(obs, info))
        assert np.isfinite(r) and obs.shape == (15,)
