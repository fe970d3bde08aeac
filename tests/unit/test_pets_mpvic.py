"""PETS and MPVIC on the impedance toy: stiffness follows the push, learning beats fixed stiffness,
persistence is exact, foreign model files are refused, budgets are respected."""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest
import torch

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.baselines import FixedStiffnessAgent
from vilc_tasks.agents.model_based import collect_episode, fit_schedule, refit_due
from vilc_tasks.agents.mpvic import MPVICAgent
from vilc_tasks.agents.penn import PENN, PENNConfig
from vilc_tasks.agents.pets import PETSAgent
from vilc_tasks.toys.impedance import ImpedanceToy, impedance_step

torch.set_num_threads(1)

SMALL = dict(hidden=(64, 64), population=100, elites=20, iterations=5, particles=5, max_epochs=100, lr=3e-3)


def _episode(env, agent, seed=0):
    obs, _ = env.reset(seed=seed)
    agent.reset()
    total, stiffness, actions = 0.0, [], []
    while True:
        action = agent.act(obs)
        actions.append(action)
        obs, r, terminated, truncated, info = env.step(action)
        total += r
        stiffness.append(info["stiffness"][2])
        if terminated or truncated:
            return total, np.array(stiffness), np.array(actions)


def _pulse_env():
    """10 N push along z from 1 s to 2 s of a 5 s episode, announced one step ahead.

    With the sensed force (``f_ext_timing="ended"``, the simulators') the first pushed step
    always runs at the stiffness chosen before the push: on this pulse (3 s episode) the best
    two-level policy "K_on while a force is sensed, else K_off" is then 10% cheaper than the
    best fixed stiffness, and 39% with the force announced (benchmarks/sensing_delay.py), so
    these tests take the delay out and test what the learners make of the force they are given."""
    return ImpedanceToy(force_profile="step", force=(0.0, 0.0, 10.0), t_on=1.0, t_off=2.0, horizon=50,
                        f_ext_timing="ahead")


def _best_fixed_return(env) -> float:
    best = -np.inf
    for k in np.linspace(20.0, 2000.0, 34):
        agent = FixedStiffnessAgent(stiffness=float(k))
        agent.train(env, 0, 0)
        best = max(best, _episode(env, agent)[0])
    return best


def test_mpc_with_the_true_model_stiffens_under_a_larger_push_and_relaxes_after_it():
    env = ImpedanceToy(force_profile="step", force=(0.0, 0.0, 5.0), t_on=1.0, t_off=3.0, horizon=45)
    weak = MPVICAgent(preset="fast")
    weak.use_analytic_model(env)
    _, k_weak, _ = _episode(env, weak)
    strong_env = ImpedanceToy(force_profile="step", force=(0.0, 0.0, 20.0), t_on=1.0, t_off=3.0, horizon=45)
    strong = MPVICAgent(preset="fast")
    strong.use_analytic_model(strong_env)
    _, k_strong, _ = _episode(strong_env, strong)
    before, during, after = slice(3, 10), slice(13, 30), slice(38, 45)
    assert np.median(k_strong[during]) > 1.5 * np.median(k_weak[during])
    for k in (k_weak, k_strong):
        assert np.median(k[during]) > 4.0 * np.median(k[before])
        assert np.median(k[after]) < 0.25 * np.median(k[during])


#: Learning claims hold over these training seeds (their median), never on one seed's path:
#: float rounding differs between CPUs and torch's kernel paths, and so does each seed's run.
SEEDS = (0, 1, 2, 3, 4)


def test_pets_comes_near_the_best_fixed_stiffness_within_600_samples():
    """Over 5 seeds the median PETS return is within 25% of the best fixed stiffness chosen in
    hindsight (a grid of 34) and far better than the stiff end of the range.

    Measured medians of PETS / best fixed return (seeds 0-4): 1.00 (ATEN_CPU_CAPABILITY=avx2),
    0.84 (avx512), 0.96 (default); at 300 samples 1.75 (avx2) and 0.91 (avx512). At these
    budgets the small planner does not reliably *beat* the best fixed stiffness, and the test
    does not claim it."""
    env = _pulse_env()
    returns = []
    for seed in SEEDS:
        agent = PETSAgent(**SMALL)
        assert agent.train(env, budget=600, seed=seed)["samples"] == 600
        returns.append(_episode(env, agent)[0])
    median, best = float(np.median(returns)), _best_fixed_return(env)
    stiff = FixedStiffnessAgent(stiffness=float(env.action_high[0]))
    stiff.train(env, 0, 0)
    assert median > 1.25 * best, (returns, best)  # returns are negative: within 25% of the best
    assert median > 0.7 * _episode(env, stiff)[0], returns  # at least 30% cheaper than K_max


TRANSFER_SEEDS = (0, 1, 2)


def _learn_mpvic(path, seed):
    """An MPVIC model learnt on the toy's training mode (random pushes and goals), saved to ``path``."""
    train_env = ImpedanceToy(dofs=("z",), force_profile="train", horizon=50, f_ext_timing="ahead")
    agent = MPVICAgent(**SMALL)
    stats = agent.train(train_env, budget=300, seed=seed)
    assert stats["samples"] == 300 and stats["eps"] and all(e == 1.0 for e in stats["eps"])
    agent.save(path)
    return path


@pytest.fixture(scope="module")
def mpvic_files(tmp_path_factory):
    """One learnt model file per seed of :data:`TRANSFER_SEEDS`."""
    folder = tmp_path_factory.mktemp("mpvic")
    return [_learn_mpvic(folder / f"mpvic_{seed}.npz", seed) for seed in TRANSFER_SEEDS]


@pytest.fixture(scope="module")
def mpvic_file(mpvic_files):
    return mpvic_files[0]


def test_mpvic_model_transfers_and_beats_the_best_fixed_stiffness(mpvic_files):
    """Learnt on random pushes and goals, evaluated on the pulse (same episode seed for every
    contender); the median over the seeds' models beats the best fixed stiffness and stiffens
    under the push."""
    env = _pulse_env()
    returns, stiffening = [], []
    for path in mpvic_files:
        agent = MPVICAgent.from_model(str(path), **SMALL)
        stats = agent.train(env, budget=1000, seed=0)
        assert stats["samples"] == 0  # binding only, no learning
        total, stiffness, _ = _episode(env, agent)
        before, during = slice(3, 10), slice(11, 20)  # the push acts from step 10 to step 19
        returns.append(total)
        stiffening.append(np.median(stiffness[during]) / np.median(stiffness[before]))
    assert np.median(returns) > _best_fixed_return(env), returns
    assert np.median(stiffening) > 3.0, stiffening


def test_mirrored_transitions_are_the_impedance_law_mirrored():
    """Under a force and goal redrawn every step, a transition pairs the state before the step
    with the force and goal that acted during it (sensed in ``next_obs``), and its mirror image
    is the impedance law's step from the mirrored state, force and goal."""
    env = ImpedanceToy(dofs=("z",), force_profile="train", period=None, horizon=20)
    agent = MPVICAgent(**{**SMALL, "max_epochs": 1})
    agent.train(env, budget=20, seed=0)
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    action = np.array([-0.7], dtype=np.float32)
    next_obs, _, _, _, info = env.step(action)
    lay = env.obs_layout
    assert not np.allclose(obs[lay["f_ext"]], next_obs[lay["f_ext"]])  # a new draw acted
    x, y = agent._training_set(obs[None], action[None], next_obs[None])
    acted = obs.copy()
    acted[lay["f_ext"]], acted[lay["goal_pos"]] = next_obs[lay["f_ext"]], next_obs[lay["goal_pos"]]
    np.testing.assert_allclose(x[0, 6:9], next_obs[lay["f_ext"]], rtol=1e-6)
    mirror = acted.copy()  # the same step from the mirrored state, force and goal
    for part in ("eef_pos", "eef_vel", "f_ext", "goal_pos"):
        mirror[lay[part]] = -acted[lay[part]]
    pos, vel = impedance_step(
        mirror[lay["eef_pos"]], mirror[lay["eef_vel"]], mirror[lay["f_ext"]], mirror[lay["goal_pos"]],
        info["stiffness"], env.mass, env.control_dt, env.substeps,
    )
    np.testing.assert_allclose(x[1, 9:], x[0, 9:])  # ln K is unchanged
    expected = np.concatenate([pos - mirror[lay["eef_pos"]], vel - mirror[lay["eef_vel"]]])
    np.testing.assert_allclose(y[1], expected, atol=1e-5)


def _random_transitions(env, seed):
    """(obs, actions, next_obs) of one episode of uniformly random stiffness."""
    rng = np.random.default_rng(seed)
    obs, actions, next_obs, _ = collect_episode(
        env, lambda _: rng.uniform(-1, 1, env.action_space.shape).astype(np.float32), 10**6, seed)
    return obs, actions, next_obs


@pytest.mark.parametrize("refit_growth", [0.0, 0.5])
def test_mpvic_learns_the_impedance_law_from_a_force_redrawn_every_step(refit_growth):
    """Thesis Alg. 6's excitation: a new force U(-20, 20) N and goal offset U(-10, 10) cm at every
    step, sensed one step late as on the simulator tasks. Pairing each transition with the force
    that acted (``next_obs``'s), the model predicts held-out transitions' z change within 20% / 30%
    (position / velocity, relative L2, median over 3 seeds).

    Measured (seeds 0-2, 300 samples): 0.04-0.05 / 0.07-0.12; paired with the previous step's
    force (``obs``'s, as before) 0.77-1.01 / 0.48-0.64: that model had learnt nearly nothing.
    Refitting only once the data has grown by half (4 fits instead of 6) keeps within the bounds."""
    errors = []
    for seed in (0, 1, 2):
        agent = MPVICAgent(**SMALL, refit_growth=refit_growth)
        agent.train(ImpedanceToy(dofs=("z",), force_profile="train", period=None, horizon=50), budget=300, seed=seed)
        obs, actions, next_obs = _random_transitions(
            ImpedanceToy(dofs=("z",), force_profile="train", period=None, horizon=50), seed=100 + seed)
        x, y = agent._training_set(obs, actions, next_obs)
        x, y = x[: len(obs)], y[: len(obs)]  # the measured rows, not their mirror images
        with torch.no_grad():
            pred = agent.model.predict_mean(torch.as_tensor(x)).mean(0).numpy()
        errors.append(np.linalg.norm(pred - y, axis=0)[[2, 5]] / np.linalg.norm(y, axis=0)[[2, 5]])
    median = np.median(errors, axis=0)
    assert median[0] < 0.2 and median[1] < 0.3, errors


def test_one_model_file_drives_tasks_with_other_adapted_dofs(mpvic_file):
    env = ImpedanceToy(dofs=("x", "y"), force_profile="constant", force=(8.0, 0.0, 0.0), horizon=10)
    agent = MPVICAgent.from_model(str(mpvic_file), **SMALL)
    assert agent.train(env, budget=100, seed=0)["samples"] == 0
    action = agent.act(env.reset(seed=0)[0])
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("agent_cls", [PETSAgent, MPVICAgent])
def test_save_load_reproduces_actions_exactly(agent_cls, tmp_path):
    env = ImpedanceToy(dofs=("z",), force_profile="sinusoid", force=(0.0, 0.0, 10.0), horizon=20)
    agent = agent_cls(**{**SMALL, "max_epochs": 5})
    agent.train(env, budget=40, seed=3)
    path = tmp_path / "agent.npz"
    agent.save(path)
    again = Agent.load(path, env=env)
    assert type(again) is agent_cls
    _, _, first = _episode(env, agent)
    _, _, second = _episode(env, again)
    np.testing.assert_array_equal(first, second)


def test_files_for_other_dimensions_are_refused(tmp_path):
    env_1d = ImpedanceToy(dofs=("z",), force_profile="constant", horizon=10)
    env_2d = ImpedanceToy(dofs=("x", "z"), force_profile="constant", horizon=10)
    pets = PETSAgent(**{**SMALL, "max_epochs": 2})
    pets.train(env_1d, budget=10, seed=0)
    pets.save(tmp_path / "pets.npz")
    with pytest.raises(ValueError, match="other dimensions"):
        Agent.load(tmp_path / "pets.npz", env=env_2d)
    with pytest.raises(ValueError, match="not a MPVICAgent"):
        MPVICAgent.from_model(str(tmp_path / "pets.npz")).train(env_1d, 10, 0)
    PENN(PENNConfig(7, 4, ensemble_size=5, hidden=(8,))).save(tmp_path / "penn.npz")
    with pytest.raises(ValueError, match="maps 7 inputs to 4 outputs, but 12 inputs and 6 outputs"):
        MPVICAgent.from_model(str(tmp_path / "penn.npz")).train(env_1d, 10, 0)


def test_budget_is_respected_mid_episode():
    env = ImpedanceToy(dofs=("z",), force_profile="step", horizon=30)
    stats = PETSAgent(**{**SMALL, "max_epochs": 2}).train(env, budget=45, seed=0)
    assert stats["samples"] == 45 and stats["episodes"] == 2


def test_generic_gymnasium_env_with_a_torch_reward():
    import gymnasium as gym

    env = gym.make("Pendulum-v1")

    def pendulum_reward(obs, action, next_obs):
        theta = torch.atan2(obs[..., 1], obs[..., 0])
        return -(theta**2 + 0.1 * obs[..., 2] ** 2 + 0.001 * action[..., 0] ** 2)

    agent = PETSAgent(reward_fn=pendulum_reward, **{**SMALL, "max_epochs": 3})
    stats = agent.train(env, budget=30, seed=0)
    assert stats["samples"] == 30
    action = agent.act(env.reset(seed=0)[0])
    assert action.shape == (1,) and -2.0 <= action[0] <= 2.0  # env units
    with pytest.raises(RuntimeError, match="cannot be saved"):
        agent.save("unused.npz")


def test_bad_options_raise():
    with pytest.raises(ValueError, match="valid presets"):
        MPVICAgent(preset="turbo")
    with pytest.raises(ValueError, match="multiple of ensemble_size"):
        PETSAgent(particles=7)
    with pytest.raises(ValueError, match="valid ones"):
        MPVICAgent(exploration="greedy")
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="refit_growth must be a finite fraction >= 0"):
            PETSAgent(refit_growth=bad)


def test_refit_schedule_grows_the_fits_geometrically():
    """Every episode refits at growth 0; at 0.1 a 20 000-step run of 100-step episodes fits about
    10x its final data in all (every episode: about 100x), and a fine-tuning counts its prior."""
    assert refit_due(500, None, 0.1) and refit_due(101, 100, 0.0)
    assert not refit_due(109, 100, 0.1) and refit_due(110, 100, 0.1)
    every = fit_schedule(20_000, 100, 0.0)
    assert every == list(range(100, 20_000, 100)) + [20_000]  # before each planned episode, then the last
    scheduled = fit_schedule(20_000, 100, 0.1)
    # each fit at the first episode end where the data has grown by 10%
    assert all(refit_due(b, a, 0.1) and not refit_due(b - 100, a, 0.1) for a, b in zip(scheduled[:-2], scheduled[1:-1]))
    assert sum(every) / 20_000 > 100 and 10 < sum(scheduled) / 20_000 < 12.5
    tuned = fit_schedule(1_000, 100, 0.1, prior=5_000)
    assert tuned == [5_500, 6_000]  # first fit once the data has grown by 10%, then the last


@pytest.mark.parametrize("agent_cls, growth", [(PETSAgent, 0.0), (PETSAgent, 0.5), (MPVICAgent, 0.5)])
def test_agents_fit_on_the_schedule(agent_cls, growth):
    opts = {**SMALL, "max_epochs": 2, "population": 20, "elites": 4, "iterations": 1, "refit_growth": growth}
    stats = agent_cls(**opts).train(ImpedanceToy(dofs=("z",), force_profile="train", horizon=20), budget=200, seed=0)
    sizes = fit_schedule(200, 20, growth)
    assert stats["fits"] == len(sizes) and stats["fit_seconds"] > 0
    assert len(sizes) == (10 if growth == 0 else 6)  # 9 planned episodes + the last; 20, 40, 60, 100, 160, 200


@contextmanager
def _killed_at_step(env, n):
    """Inside the block ``env.step`` raises KeyboardInterrupt at its n-th call, as a run killed
    mid-training; the block must end with that interrupt. ``env.step`` is restored after."""
    step, calls = env.step, [0]

    def crashing_step(action):
        calls[0] += 1
        if calls[0] == n:
            raise KeyboardInterrupt
        return step(action)

    env.step = crashing_step
    try:
        with pytest.raises(KeyboardInterrupt):
            yield
    finally:
        env.step = step


def test_interrupted_training_resumes_from_its_checkpoint_to_the_same_result(tmp_path):
    """A run killed mid-episode resumes from the last episode's checkpoint: same returns, same plan;
    a checkpoint of another run (other budget) is refused."""
    opts = {**SMALL, "max_epochs": 3, "population": 30, "elites": 6, "iterations": 2}
    full = PETSAgent(**opts).train(ImpedanceToy(dofs=("z",), force_profile="step", horizon=20), budget=70, seed=1)

    env = ImpedanceToy(dofs=("z",), force_profile="step", horizon=20)
    ckpt = tmp_path / "pets-run.npz"
    with _killed_at_step(env, 50):  # mid third episode
        PETSAgent(**opts, checkpoint=str(ckpt)).train(env, budget=70, seed=1)
    assert ckpt.exists()
    resumed_agent = PETSAgent(**opts, checkpoint=str(ckpt))
    resumed = resumed_agent.train(env, budget=70, seed=1)
    assert resumed["samples"] == full["samples"] == 70
    assert resumed["episode_returns"] == pytest.approx(full["episode_returns"], rel=1e-9)
    with pytest.raises(ValueError, match="another run"):
        PETSAgent(**opts, checkpoint=str(ckpt)).train(env, budget=80, seed=1)
    (tmp_path / "bad.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable training checkpoint"):
        PETSAgent(**opts, checkpoint=str(tmp_path / "bad.npz")).train(env, budget=70, seed=1)


@pytest.mark.parametrize("refit_growth", [0.0, 0.5])
def test_mpvic_model_learning_resumes_from_its_checkpoint(tmp_path, refit_growth):
    """MPVIC's Algorithm 6 killed mid-training resumes from its checkpoint to the same model (on a
    refit schedule too: the checkpoint holds when the model was last fitted)."""
    opts = {**SMALL, "max_epochs": 3, "population": 30, "elites": 6, "iterations": 2, "refit_growth": refit_growth}

    def make_env():
        return ImpedanceToy(dofs=("z",), force_profile="train", horizon=20)

    full = MPVICAgent(**opts)
    full_stats = full.train(make_env(), budget=70, seed=2)
    env = make_env()
    ckpt = tmp_path / "mpvic.npz"
    with _killed_at_step(env, 55):
        MPVICAgent(**opts, checkpoint=str(ckpt)).train(env, budget=70, seed=2)
    resumed = MPVICAgent(**opts, checkpoint=str(ckpt))
    stats = resumed.train(env, budget=70, seed=2)
    assert stats["samples"] == full_stats["samples"] and stats["eps"] == full_stats["eps"]
    assert stats["fits"] <= full_stats["fits"]  # the fits before the interruption are not repeated
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values()):
        assert torch.equal(a, b)


def test_mpvic_explore_act_plans_on_the_disagreement_and_leaves_acting_as_it_was():
    env = ImpedanceToy(dofs=("z",), force_profile="train", horizon=20)
    agent = MPVICAgent(**{**SMALL, "max_epochs": 3, "population": 30, "elites": 6, "iterations": 2})
    agent.train(env, budget=40, seed=0)
    obs, _ = env.reset(seed=1)
    agent.reset()
    before = agent.act(obs)
    explored = agent.explore_act(obs)
    assert explored.shape == (1,) and np.all(np.abs(explored) <= 1.0)
    assert agent._disagreement_weight == 0.0  # acting plans on the task cost again
    agent.reset()
    np.testing.assert_array_equal(agent.act(obs), before)


def test_force_smoothing_holds_the_root_mean_square_of_a_white_push_and_beats_the_raw_reading():
    """Under a push redrawn every step (U(-10, 10) N, zero mean) the last reading is a sample that
    is gone by the next step. Held as it is, the planner lowers K after a weak sample, and a
    strong one follows; ``force_smoothing`` holds a force of the expected magnitude instead,
    sqrt(mean^2 + variance) of the readings, and costs less over 3 episodes, stiffness changing
    less from step to step."""
    env = ImpedanceToy(force_profile="train", period=None, train_force=10.0, train_goal=0.0, horizon=40)
    raw, smooth = MPVICAgent(preset="fast"), MPVICAgent(preset="fast", force_smoothing=0.9)
    results = {}
    for name, agent in (("raw", raw), ("smooth", smooth)):
        agent.use_analytic_model(env)
        runs = [_episode(env, agent, seed=s) for s in (0, 1, 2)]
        results[name] = (np.mean([r[0] for r in runs]), np.mean([np.abs(np.diff(r[1])).mean() for r in runs]))
    assert results["smooth"][0] > results["raw"][0] + 0.1 * abs(results["raw"][0])
    assert results["smooth"][1] < 0.85 * results["raw"][1]
    # the held force: after many readings its square is near the push's mean square (100 / 3 N^2)
    obs, _ = env.reset(seed=7)
    smooth.reset()
    rng = np.random.default_rng(0)
    f = slice(*smooth.binding.obs_layout["f_ext"])
    for _ in range(400):
        obs = obs.copy()
        obs[f] = rng.uniform(-10.0, 10.0, 3)
        held = smooth._held_force(obs)
    assert np.allclose(held[f] ** 2, 100.0 / 3.0, rtol=0.35)
    smooth.reset()
    assert np.array_equal(smooth._held_force(obs)[f], obs[f])  # reset forgets the average
    with pytest.raises(ValueError, match="force_smoothing"):
        MPVICAgent(force_smoothing=1.0)


def test_planner_option_chooses_icem_and_rejects_unknown_names():
    from vilc_tasks.agents.optim import ICEM

    with pytest.raises(ValueError, match="valid planners are"):
        MPVICAgent(planner="mppi")
    env = ImpedanceToy(force_profile="constant", force=(0.0, 0.0, 10.0), horizon=10)
    agent = MPVICAgent(preset="fast", planner="icem")
    agent.use_analytic_model(env)
    assert isinstance(agent._cem, ICEM)
    returns = [_episode(env, agent)[0] for _ in range(2)]
    assert returns[0] == returns[1]  # reset restarts the planner's stream: deterministic acting


def test_icem_with_the_true_model_reaches_cems_cost_with_fewer_evaluations():
    """Under a constant push the best stiffness is known: iCEM (a third of the fast CEM's
    evaluations) comes within 5% of the fast CEM's episode return over 3 planner seeds."""
    env = ImpedanceToy(force_profile="constant", force=(0.0, 0.0, 10.0), horizon=20)
    totals = {}
    fast = dict(horizon=5, particles=5, population=100, elites=20, iterations=5)  # the "fast" preset
    for planner, options in (("cem", fast), ("icem", dict(fast, population=60, elites=6, iterations=3))):
        rets, evals = [], 0
        for seed in range(3):
            agent = MPVICAgent(planner=planner, **options)
            agent.use_analytic_model(env, seed=seed)
            rets.append(_episode(env, agent)[0])
            evals += agent._cem.evaluations
        totals[planner] = (float(np.mean(rets)), evals)
    assert totals["icem"][1] * 3 <= totals["cem"][1]
    assert totals["icem"][0] >= totals["cem"][0] * 1.05  # returns are negative: at most 5% more cost
