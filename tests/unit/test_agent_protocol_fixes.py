"""Agent protocol on the toys: PETS fine-tuning from a saved agent, budgets counted in episodes,
PILCO's phase split and its held / state-feedback gains, PETS's reward rebuilt for force gains."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vilc_tasks.agents.base import Agent, EnvBinding
from vilc_tasks.agents.devilc import DevilcAgent
from vilc_tasks.agents.pets import PETSAgent, held_parts, task_reward_fn
from vilc_tasks.agents.pilco import PILCOAgent, phase_groups
from vilc_tasks.agents.rollout import TrainingBudget
from vilc_tasks.toys.contact import ForceContactToyEnv
from vilc_tasks.toys.impedance import ImpedanceToy

TINY_PETS = dict(hidden=(16, 16), ensemble_size=2, particles=2, population=20, elites=4, iterations=2, horizon=3,
                 max_epochs=3)
TINY_PILCO = dict(n_basis=5, max_points=40, gp_iterations=10, lbfgs_iterations=2, restarts=0)


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _episode_return(env, agent, seed):
    obs, _ = env.reset(seed=seed)
    agent.reset()
    total = 0.0
    while True:
        obs, r, terminated, truncated, _ = env.step(agent.act(obs))
        total += r
        if terminated or truncated:
            return total


# -- PETS fine-tuning ----------------------------------------------------------------------
def test_pets_fine_tunes_a_saved_agent_on_a_new_env(tmp_path):
    source_env = ImpedanceToy(dofs=("z",), force_profile="constant", horizon=10)
    source = PETSAgent(save_data=True, **TINY_PETS)
    source.train(source_env, budget=20, seed=0)
    path = tmp_path / "source.npz"
    source.save(path)
    loaded = Agent.load(path)

    # A new env of the same layout (another push): the first episode plans with the file's model
    # as it is (no random episode), exactly as the loaded agent acts.
    target_env = ImpedanceToy(dofs=("z",), force_profile="step", horizon=10)
    expected = _episode_return(target_env, loaded, seed=0)
    tuned = PETSAgent.from_model(str(path), save_data=True, **TINY_PETS)
    stats = tuned.train(target_env, budget=20, seed=0)
    assert stats["samples"] == 20 and stats["episodes"] == 2
    assert stats["fine_tuned_from"] == str(path) and stats["prior_samples"] == 20
    assert stats["episode_returns"][0] == pytest.approx(expected, rel=1e-9)
    # The model was refit, on the file's transitions and the new ones.
    assert tuned.model is not loaded.model
    tuned.save(tmp_path / "tuned.npz")
    again = Agent.load(tmp_path / "tuned.npz", env=target_env)
    assert again._data[0].shape == (40, source_env.observation_space.shape[0])
    action = again.act(target_env.reset(seed=3)[0])
    assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)


def test_pets_fine_tuning_refits_once_its_data_has_grown_past_the_files(tmp_path):
    """On a refit schedule the file's model counts as fitted on the file's transitions: with 40
    saved and growth 0.5 the first refit waits for 20 new ones (fits at 60, 90 and 100 transitions)."""
    env = ImpedanceToy(dofs=("z",), force_profile="constant", horizon=10)
    source = PETSAgent(save_data=True, **TINY_PETS)
    source.train(env, budget=40, seed=0)
    source.save(tmp_path / "source.npz")
    tuned = PETSAgent(init_from=str(tmp_path / "source.npz"), refit_growth=0.5, **TINY_PETS)
    stats = tuned.train(ImpedanceToy(dofs=("z",), force_profile="step", horizon=10), budget=60, seed=0)
    assert stats["prior_samples"] == 40 and stats["fits"] == 3
    every = PETSAgent(init_from=str(tmp_path / "source.npz"), **TINY_PETS)
    assert every.train(ImpedanceToy(dofs=("z",), force_profile="step", horizon=10), budget=60, seed=0)["fits"] == 6


def test_pets_fine_tuning_with_budget_zero_only_binds_and_acts_like_the_file(tmp_path):
    env = ImpedanceToy(dofs=("z",), force_profile="constant", horizon=10)
    source = PETSAgent(**TINY_PETS)  # no saved transitions: fine-tuning starts from the model alone
    source.train(env, budget=10, seed=4)
    source.save(tmp_path / "a.npz")
    tuned = PETSAgent(init_from=str(tmp_path / "a.npz"), **TINY_PETS)
    stats = tuned.train(env, budget=0, seed=4)
    assert stats["samples"] == 0 and stats["prior_samples"] == 0
    assert _episode_return(env, tuned, 7) == pytest.approx(_episode_return(env, source, 7), rel=1e-9)


def test_pets_fine_tuning_refuses_another_layout_and_another_agent(tmp_path):
    env_1d = ImpedanceToy(dofs=("z",), force_profile="constant", horizon=10)
    env_2d = ImpedanceToy(dofs=("x", "z"), force_profile="constant", horizon=10)
    agent = PETSAgent(**TINY_PETS)
    agent.train(env_1d, budget=10, seed=0)
    agent.save(tmp_path / "pets.npz")
    with pytest.raises(ValueError, match=r"cannot fine-tune .*layout differs.*action_dim 1 vs 2"):
        PETSAgent.from_model(str(tmp_path / "pets.npz"), **TINY_PETS).train(env_2d, 10, 0)
    from vilc_tasks.agents.baselines import FixedStiffnessAgent

    fixed = FixedStiffnessAgent(stiffness=100.0)
    fixed.train(env_1d, 0, 0)
    fixed.save(tmp_path / "fixed.npz")
    with pytest.raises(ValueError, match="not a PETSAgent"):
        PETSAgent.from_model(str(tmp_path / "fixed.npz"), **TINY_PETS).train(env_1d, 10, 0)
    with pytest.raises(ValueError, match="init_from must be None or the path"):
        PETSAgent(init_from=3)


# -- PETS's reward rebuilt from a binding --------------------------------------------------------
def _binding_of(spec):
    return EnvBinding(obs_dim=spec.obs_dim, action_dim=spec.n_adapted, adapted_dofs=spec.adapted_dofs,
                      action_low=tuple(spec.action_low), action_high=tuple(spec.action_high),
                      obs_layout={k: (v.start, v.stop) for k, v in spec.obs_layout.items()}, control_dt=0.1,
                      action_kind=spec.action_kind, action_map=spec.action_map, task_id=spec.name)


@pytest.mark.parametrize("name", ["vic_force", "hfmc", "FallingObject", "Push"])
def test_pets_rebuilds_every_task_reward_from_the_saved_binding(name):
    from vilc_tasks.specs.base import reward
    from vilc_tasks.specs.tasks import SPEC_VARIANTS, SPECS

    spec = SPEC_VARIANTS["SweepForceTracking"].get(name) or SPECS[name]
    binding = _binding_of(spec)
    weights = spec.cost_weights(alpha_R=0.05)
    gen = torch.Generator().manual_seed(0)
    obs, nxt = (torch.randn(7, spec.obs_dim, generator=gen, dtype=torch.float64) for _ in range(2))
    action = torch.rand(7, spec.n_adapted, generator=gen, dtype=torch.float64) * 2 - 1
    got = task_reward_fn(binding, weights)(obs, action, nxt)
    torch.testing.assert_close(got, reward(obs, action, nxt, spec, weights))
    force_task = spec.action_kind == "force_gains"
    assert ("f_ext" in held_parts(binding)) is not force_task  # the contact force is what the gains shape


def test_pets_refuses_a_binding_that_is_not_a_task_layout():
    from vilc_tasks.specs.tasks import SWEEP_VIC_FORCE

    binding = _binding_of(SWEEP_VIC_FORCE)
    swapped = EnvBinding(**{**binding.__dict__, "obs_layout": {**binding.obs_layout, "eef_pos": (3, 6),
                                                                "eef_vel": (0, 3)}})
    with pytest.raises(ValueError, match="not that of a vilc task spec"):
        task_reward_fn(swapped, SWEEP_VIC_FORCE.cost)
    layout = {("f_target" if k == "f_desired" else k): v for k, v in binding.obs_layout.items()}
    with pytest.raises(ValueError, match="no 'f_desired'"):
        task_reward_fn(EnvBinding(**{**binding.__dict__, "obs_layout": layout}), SWEEP_VIC_FORCE.cost)


# -- budgets in episodes ----------------------------------------------------------------------
def test_training_budget_counts_steps_or_episodes_and_names_the_valid_units():
    steps = TrainingBudget(25, "steps")
    steps.spend(10)
    assert steps.left and steps.episode_steps() == 15
    steps.spend(15)
    assert not steps.left
    episodes = TrainingBudget(2, "episodes")
    episodes.spend(100)
    assert episodes.left and episodes.episode_steps() >= 10_000
    episodes.spend(3)
    assert not episodes.left and episodes.steps == 103
    with pytest.raises(ValueError, match=r"budget_unit must be one of \['steps', 'episodes'\]"):
        TrainingBudget(3, "seconds")
    with pytest.raises(ValueError, match="positive whole number of episodes"):
        TrainingBudget(0, "episodes")
    with pytest.raises(ValueError, match="budget_unit must be one of"):
        DevilcAgent(budget_unit="epochs")
    with pytest.raises(ValueError, match="budget_unit must be one of"):
        PILCOAgent(budget_unit="epochs")


def test_pilco_budget_in_episodes_runs_whole_episodes():
    env = ForceContactToyEnv(horizon=8, sweep_start=0.4)
    stats = PILCOAgent(budget_unit="episodes", random_episodes=1, **TINY_PILCO).train(env, 3, seed=0)
    assert stats["episodes"] == 3 and stats["samples"] == 3 * 8
    assert stats["episode_random"] == [True, False, False]


# -- PILCO: phases and when the gains change ----------------------------------------------------
def test_phase_groups_take_the_contact_phase_from_the_episode_start():
    contact, sweep = phase_groups(np.array([1.0, 1.0, 2.0, 2.0, 1.0, 2.0]), [1.0, 1.0])
    assert contact.tolist() == [True, True, False, False, True, False] and (sweep == ~contact).all()
    contact, _ = phase_groups(np.array([0.0, 1.0]), [0.0])
    assert contact.tolist() == [True, False]
    with pytest.raises(ValueError, match="start in one phase"):
        phase_groups(np.array([1.0, 2.0]), [1.0, 2.0])
    with pytest.raises(ValueError, match="two phase values"):
        phase_groups(np.array([1.0, 2.0, 3.0]), [1.0])


def test_pilco_holds_its_gains_itself_in_a_step_env_with_param_mode_episode(tmp_path):
    env = ForceContactToyEnv(horizon=10, sweep_start=0.5, param_mode="step")
    agent = PILCOAgent(param_mode="episode", two_models=True, random_episodes=1, **TINY_PILCO)
    stats = agent.train(env, budget=20, seed=0)
    assert stats["hold_action"] and agent.hold_action
    assert len(agent.models) == 2 and all(min(p) >= 2 for p in stats["model_points"])
    obs, _ = env.reset(seed=1)
    agent.reset()
    actions = []
    for _ in range(5):
        actions.append(agent.act(obs))
        obs, *_ = env.step(actions[-1])
    assert all(np.array_equal(a, actions[0]) for a in actions)
    agent.save(tmp_path / "p.npz")
    again = Agent.load(tmp_path / "p.npz")  # holds its gains without an env too
    obs, _ = env.reset(seed=1)
    again.reset()
    first = again.act(obs)
    np.testing.assert_array_equal(first, actions[0])
    np.testing.assert_array_equal(again.act(env.step(first)[0]), first)


def test_pilco_state_feedback_is_refused_on_an_env_that_holds_the_gains():
    env = ForceContactToyEnv(horizon=10, param_mode="episode")
    with pytest.raises(ValueError, match="param_mode='step'.*holds the first action.*param_mode='step'"):
        PILCOAgent(param_mode="step", **TINY_PILCO).train(env, 10, 0)
    with pytest.raises(ValueError, match=r"param_mode must be None \(follow the env\) or one of"):
        PILCOAgent(param_mode="always")
