"""The two ends of every score: ``tuned`` (a constant tuned on training episodes) and the
privileged ``oracle`` (a schedule optimised per evaluation episode in hindsight), on the toy."""
from __future__ import annotations

import math
from typing import Any, Dict, List

import numpy as np
import pytest

from vilc_tasks.agents import make_agent
from vilc_tasks.agents.base import Agent, EnvBinding
from vilc_tasks.agents.tuned import SEARCH_SEED_BASE, replay, search_seeds
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.bench.profiles import PROFILES
from vilc_tasks.bench.summary import summarise, task_headroom
from vilc_tasks.bench.tables import leaderboard_markdown
from vilc_tasks.toys.impedance import ImpedanceToy

# The toy's cost: Q = alpha_Q q_pos, R = alpha_R r (CostWeights defaults, alpha_R = 0.1)
Q, R = 1.0e3, 0.1 * 2.5e-7


def constant_push(force: float = 10.0, horizon: int = 100) -> ImpedanceToy:
    return ImpedanceToy(dofs=("z",), force_profile="constant", force=(0.0, 0.0, force), horizon=horizon)


def constant_cost(env: ImpedanceToy, k: float, reset_seed: int = SEARCH_SEED_BASE) -> float:
    binding = EnvBinding.from_env(env)
    action = binding.stiffness_to_action(np.array([k])).astype(np.float32)
    return -replay(env, reset_seed, lambda _t, _obs: action)[0]


@pytest.mark.parametrize("force", [6.0, 10.0, 15.0])
def test_tuned_lands_on_the_quasi_static_and_the_exact_optimum_under_a_constant_push(force: float) -> None:
    env = constant_push(force)
    agent = make_agent("tuned")
    stats = agent.train(env, 0, seed=0)
    k = float(agent.stiffness[0])
    k_star = (Q * force**2 / R) ** 0.25  # argmin of Q (f/K)^2 + R K^2
    grid = np.geomspace(env.task_spec.k_min, env.task_spec.k_max, 300)
    k_exact = grid[int(np.argmin([constant_cost(env, g) for g in grid]))]
    assert abs(k / k_star - 1) < 0.05
    assert abs(k / k_exact - 1) < 0.05
    # the record holds the search: every candidate with its cost, the chosen one the cheapest
    costs = [c["cost"] for c in stats["search"]]
    assert stats["cost"] == min(costs) and len(costs) == 7 + 6
    assert stats["stiffness"] == pytest.approx([k])
    assert stats["samples"] == len(costs) * 2 * env.task_spec.horizon


def test_tuned_searches_on_seeds_apart_from_every_evaluation_seed() -> None:
    tuned = set(search_seeds(0, 50)) | set(search_seeds(999, 50))
    for profile in PROFILES.values():
        evaluated = {r for s in (0, 999) for r in profile.eval_seeds(s)}
        assert not tuned & evaluated, profile.name


def test_tuned_refines_each_axis_on_its_own() -> None:
    # 6 N along x, 15 N along z: one constant cannot fit both; per axis K ~ sqrt(f)
    env = ImpedanceToy(dofs=("x", "z"), force_profile="constant", force=(6.0, 0.0, 15.0), horizon=100)
    agent = make_agent("tuned", refine_axis=8)
    agent.train(env, 0, seed=0)
    k = agent.stiffness
    expected = (Q * np.array([6.0, 15.0]) ** 2 / R) ** 0.25
    assert np.all(np.abs(k / expected - 1) < 0.08), (k, expected)


@pytest.mark.parametrize("k_range", [(500.0, 500.0), (800.0, 400.0), (0.0, 100.0), (100.0, math.inf), (1.0,)])
def test_tuned_rejects_an_empty_or_inverted_range(k_range: Any) -> None:
    with pytest.raises(ValueError, match="k_range"):
        make_agent("tuned", k_range=k_range)


def test_tuned_rejects_a_range_outside_the_task_and_a_budget_too_small() -> None:
    env = constant_push()
    with pytest.raises(ValueError, match="outside the task's range"):
        make_agent("tuned", k_range=(10.0, 5000.0)).train(env, 0, seed=0)
    with pytest.raises(ValueError, match="more than the budget"):
        make_agent("tuned").train(env, 100, seed=0)
    with pytest.raises(ValueError, match="grid"):
        make_agent("tuned", grid=2)
    with pytest.raises(ValueError, match="valid"):
        make_agent("tuned", gird=5)


def step_push(horizon: int = 60) -> ImpedanceToy:
    # a 10 N push from 1 s to 3 s of a 6 s episode: it acts a third of the time
    return ImpedanceToy(dofs=("x", "z"), force_profile="step", force=(10.0, 0.0, 10.0), t_on=1.0, t_off=3.0,
                        horizon=horizon)


def test_oracle_beats_the_tuned_constant_where_the_push_comes_and_goes_and_replays_exactly() -> None:
    env = step_push()
    tuned, oracle = make_agent("tuned"), make_agent("oracle", max_evals=80)
    tuned.train(env, 0, seed=0)
    oracle.train(env, 0, seed=0)
    for reset_seed in (1_000_000, 1_000_001):
        c_tuned = -run_episode(tuned, env, reset_seed, max_steps=1000)[0]["return"]
        episode, _ = run_episode(oracle, env, reset_seed, max_steps=1000)
        plan = episode["plan"]
        # the recorded episode is the planned one, replayed: the env reproduces it exactly
        assert episode["return"] == pytest.approx(plan["planned_return"], abs=1e-9)
        assert plan["tuned_return"] == pytest.approx(-c_tuned, abs=1e-9)
        # quasi-static bound of a push acting a third of the time: 1 - E|f| / sqrt(E f^2) = 42%
        headroom = 1 - (-episode["return"]) / c_tuned
        assert 0.2 < headroom < 0.5, headroom
        assert plan["evaluations"] <= 80 + 2


def test_oracle_never_costs_more_than_its_start_under_a_constant_push() -> None:
    env = constant_push()
    oracle = make_agent("oracle", max_evals=20)
    oracle.train(env, 0, seed=0)
    episode, _ = run_episode(oracle, env, 1_000_000, max_steps=1000)
    assert -episode["return"] <= -episode["plan"]["tuned_return"] + 1e-12


class ForgetfulToy(ImpedanceToy):
    """A toy whose push does not follow the reset seed: its episodes cannot be replayed."""

    draws = 0

    def reset(self, *, seed=None, options=None):
        ForgetfulToy.draws += 1
        return super().reset(seed=ForgetfulToy.draws, options=options)


def test_oracle_refuses_an_env_that_does_not_reproduce_its_episodes() -> None:
    env = ForgetfulToy(dofs=("z",), force_profile="train", horizon=20)
    oracle = make_agent("oracle", max_evals=4, tuned={"grid": 3, "refine": 0, "search_episodes": 1})
    oracle.train(env, 0, seed=0)
    with pytest.raises(ValueError, match="ForgetfulToy.*reproduce|reproduce.*ForgetfulToy"):
        oracle.plan_episode(env, 1_000_000)


def test_only_privileged_agents_plan_an_episode_and_an_unplanned_oracle_holds_its_constant(tmp_path) -> None:
    env = step_push(horizon=20)
    stiff = make_agent("stiff")
    stiff.train(env, 0, seed=0)
    with pytest.raises(TypeError, match="not privileged"):
        stiff.plan_episode(env, 0)
    oracle = make_agent("oracle", max_evals=6, tuned={"grid": 3, "refine": 2})
    oracle.train(env, 0, seed=0)
    assert oracle.privileged and not stiff.privileged
    oracle.save(tmp_path / "oracle.npz")
    loaded = Agent.load(tmp_path / "oracle.npz", env=env)
    obs, _ = env.reset(seed=3)
    oracle.reset()
    loaded.reset()
    assert np.array_equal(oracle.act(obs), loaded.act(obs))
    oracle.plan_episode(env, 5)
    oracle.reset()  # the planned episode
    planned = [oracle.act(obs) for _ in range(20)]
    oracle.reset()  # an unplanned one: the constant again
    assert np.array_equal(oracle.act(obs), loaded.act(obs))
    assert not all(np.array_equal(p, planned[0]) for p in planned)


def record(agent: str, seed: int, costs: List[float], **stats: Any) -> Dict[str, Any]:
    episodes = [{"reset_seed": 1_000_000 + 1000 * seed + i, "return": -c} for i, c in enumerate(costs)]
    return {"status": "ok", "agent": agent, "task": "vilc/Push-v0", "seed": seed,
            "return_mean": -float(np.mean(costs)), "mean_cost_mean": float(np.mean(costs)) / 40, "metrics": {},
            "samples": 0, "wall_time_s": 1.0, "episodes": episodes, "train_stats": stats}


def test_headroom_score_pairs_each_seed_on_the_oracle_episodes() -> None:
    # the oracle ran the first 2 of 4 episodes per seed; the others see all 4
    records = []
    for seed in (0, 1):
        records.append(record("tuned", seed, [10.0, 12.0, 30.0, 30.0], stiffness=[800.0 + seed * 100]))
        records.append(record("oracle", seed, [6.0, 8.0]))
        records.append(record("stiff", seed, [13.0, 15.0, 31.0, 31.0]))
        records.append(record("mpvic", seed, [8.0, 10.0 + seed * 2, 5.0, 5.0]))
    rows = summarise(records)["vilc/Push-v0"]
    by = {s.agent: s for s in rows}
    assert {s.reference for s in rows} == {"tuned"}  # the tuned constant, not the best fixed baseline
    room = task_headroom(rows)
    assert room.tuned_cost == pytest.approx(11.0) and room.oracle_cost == pytest.approx(7.0)
    assert room.headroom.mean == pytest.approx(4.0 / 11.0) and not room.flat
    # seed 0: (11 - 9) / (11 - 7) = 0.5; seed 1: (11 - 10) / 4 = 0.25 - its last two episodes are not scored
    assert by["mpvic"].headroom_scores == pytest.approx((0.5, 0.25))
    assert by["stiff"].headroom_scores == pytest.approx((-0.75, -0.75))
    assert by["oracle"].headroom_scores == pytest.approx((1.0, 1.0))
    md = leaderboard_markdown(records)
    head = md.split("## Headroom")[1].split("\n## ")[0]
    assert "| Push | 850 | 11.00 | 7.00 | 0.36 [0.36, 0.36] | 4 (2 seeds) |" in head
    assert "| mpvic | 0.38 [0.25, 0.50] |" in head and "| stiff | -0.75" in head
    task = md.split("## vilc/Push-v0")[1]
    # the oracle's cost ratio is read on its own episodes: 7 against the tuned constant's 11 there
    assert "| oracle (privileged) | -7.00 [-7.00, -7.00] | 0.64 [0.64, 0.64] | 1.00 [1.00, 1.00] |" in task


def test_a_task_with_under_5_percent_headroom_is_flagged() -> None:
    records = [record("tuned", 0, [10.0, 10.0]), record("oracle", 0, [9.7, 9.8])]
    room = task_headroom(summarise(records)["vilc/Push-v0"])
    assert room.flat
    headroom = leaderboard_markdown(records).split("## Headroom")[1].split("Headroom score")[0]
    assert "cannot tell learners apart" in headroom


class _Core:
    """What ExternalForceProfile draws from: the task core's generator."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)


def pulse_forces(seed: int, seconds: float = 12.0, dt: float = 0.002, **options: Any) -> np.ndarray:
    from vilc_tasks.specs.cartesian_compliance import ExternalForceProfile

    profile, core = ExternalForceProfile("pulses", **options), _Core(seed)
    return np.array([profile.substep(t, core) for t in np.arange(0.0, seconds, dt)])


def test_pulses_push_once_per_cycle_from_rest_for_a_third_of_the_time() -> None:
    f = pulse_forces(0)  # defaults: 10 N peak, 0.25 Hz cycles, duty 1/3
    magnitude = np.linalg.norm(f, axis=1)
    on = magnitude > 1e-9
    assert magnitude.max() == pytest.approx(10.0, rel=1e-3)
    assert on.mean() == pytest.approx(1 / 3, abs=0.01)
    starts = np.flatnonzero(on[1:] & ~on[:-1]) + 1
    assert len(starts) == 3 and np.all(np.diff(starts * 0.002) > 4.0 / 3)  # one push per 4 s cycle
    assert np.all(magnitude[starts] < 0.1)  # each push rises from rest
    # the quasi-static headroom of such a push: 1 - E|f| / sqrt(E f^2), about 48%
    assert 1 - magnitude.mean() / np.sqrt((magnitude**2).mean()) == pytest.approx(1 - 2 / (3 * np.pi) * np.sqrt(6),
                                                                                  abs=0.01)
    assert np.array_equal(f, pulse_forces(0)) and not np.array_equal(f, pulse_forces(1))


@pytest.mark.parametrize("options", [{"duty": 0.0}, {"duty": 1.5}, {"frequency": 0.0}])
def test_pulses_reject_a_bad_duty_or_frequency(options: Dict[str, Any]) -> None:
    from vilc_tasks.specs.cartesian_compliance import CartesianComplianceParams

    with pytest.raises(ValueError, match="duty|frequency"):
        CartesianComplianceParams(force_profile="pulses", **options)
