"""ManiSkill's state round trip on every VILC-*-v1 task: ``get_state_dict`` / ``set_state_dict``
(and the flat ``get_state`` / ``set_state``) bring back the observation, and the same actions
then give the same trajectory, in the same env and in a freshly reset one.

PhysX keeps solver caches (contact and friction anchors) outside any state ManiSkill can read:
setting a body's pose, even to its current value, resets them. In contact-rich tasks (Push,
DrawerOpening) an unperturbed run and a restored one therefore drift apart once contacts act,
whatever the state holds. So the reference run passes through ``set_state_dict`` at step k as
well (ManiSkill's replay tools restore states the same way); then a restored run repeats it
bit for bit, whatever happened before the restore. The water tasks keep a small residual: PhysX
orders their many particle-particle contact pairs by the scene's history. On an AMD EPYC, Push's
restored replays also depend on what ran before the restore: the first step after it repeats
bit for bit, the second differs and by the sixth the end-effector is 2 mm, the cube 4 mm and the
wrist reading 16 N apart (neither PhysX's enhanced determinism nor a zero sleep threshold
changes that; the gripper's PD target, outside ManiSkill's controller state, is a suspect).
There only the first replayed step is compared.
"""
import copy

import gymnasium as gym
import pytest
import torch
from mani_skill.utils.registration import REGISTERED_ENVS

import vilc_tasks  # noqa: F401

NATIVE_IDS = sorted(i for i in REGISTERED_ENVS if i.startswith("VILC-"))
K, N = 4, 6  # state taken after K steps, N steps replayed
#: largest observation difference of a replay (0: bit for bit), see the module docstring
REPLAY_ATOL = {"VILC-WaterFilling-v1": 1e-2, "VILC-WaterPouring-v1": 1e-2}
#: replayed steps compared where later ones depend on the history before the restore (all: None)
REPLAY_STEPS = {"VILC-Push-v1": 1}


def _leaves(d):
    for v in d.values():
        yield from (_leaves(v) if isinstance(v, dict) else [v])


def _run(env, actions):
    """Observation and reward of each step, (len(actions), obs + 1)."""
    out = []
    for a in actions:
        obs, reward, *_ = env.step(a)
        out.append(torch.cat([obs, reward.reshape(1, 1).to(obs.dtype)], dim=1))
    return torch.cat(out)


@pytest.mark.parametrize("env_id", NATIVE_IDS)
def test_state_dict_round_trip(env_id):
    _round_trip(env_id)


def test_round_trip_with_energy_tank():
    """The tank's energy and previous stiffness are part of the state (its energy moves here)."""
    tank = {"tank": {"initial": 0.2, "floor": 0.05, "ceiling": 0.5}}
    energies = _round_trip("VILC-CartesianCompliance-v1", controller_overrides=tank,
                           probe=lambda u: u.core.arm.tank.energy)
    assert len(set(energies)) > 1


def _round_trip(env_id, probe=None, **kwargs):
    """The checks of the module docstring on ``env_id`` made with ``kwargs``; returns
    ``probe(env)`` at step K, after the reference run and after the restore."""
    probed = []
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(K + N)]
    env.reset(seed=1)
    _run(env, actions[:K])
    obs_k = u.get_obs().clone()
    state = copy.deepcopy(u.get_state_dict())
    probed.append(probe(u) if probe else None)
    for key in ("articulations", "controller", "task"):
        assert key in state
    assert all(isinstance(v, torch.Tensor) and v.ndim == 2 and v.shape[0] == 1 for v in _leaves(state))
    u.set_state_dict(state)
    assert torch.equal(u.get_obs(), obs_k)
    reference = _run(env, actions[K:])
    assert not torch.equal(reference[-1:, :-1], obs_k)  # the run went somewhere else
    atol = REPLAY_ATOL.get(env_id, 0.0)

    probed.append(probe(u) if probe else None)
    u.set_state_dict(state)  # back from step K + N
    assert torch.equal(u.get_obs(), obs_k)
    probed.append(probe(u) if probe else None)
    assert probed[-1] == probed[0]
    steps = REPLAY_STEPS.get(env_id)
    assert (_run(env, actions[K:]) - reference)[:steps].abs().max().item() <= atol

    flat = u.get_state()  # the flat form: ManiSkill's get_state / set_state
    after = u.get_obs().clone()
    u.set_state_dict(state)
    u.set_state(flat)
    assert torch.allclose(u.get_obs(), after, rtol=0, atol=1e-6)

    fresh = gym.make(env_id, **kwargs)  # another env, reset with another seed, a step taken
    fresh.reset(seed=7)
    fresh.step(actions[0])
    fresh.unwrapped.set_state_dict(state)
    assert torch.equal(fresh.unwrapped.get_obs(), obs_k)
    assert (_run(fresh, actions[K:]) - reference)[:steps].abs().max().item() <= atol
    fresh.close()
    env.close()
    return probed


def test_restore_continues_the_unperturbed_run():
    """Without contacts the restore's own perturbation (PhysX recomputes the link poses from the
    joints) stays far below what a missing piece of state makes: the replay follows the run that
    was never restored within 2e-3 (the wrench read from PhysX's stale joint forces after the
    restore gave 4e-2)."""
    env = gym.make("VILC-CartesianCompliance-v1")
    u = env.unwrapped
    env.action_space.seed(2)
    actions = [env.action_space.sample() for _ in range(K + N)]
    env.reset(seed=3)
    _run(env, actions[:K])
    state = copy.deepcopy(u.get_state_dict())
    reference = _run(env, actions[K:])
    u.set_state_dict(state)
    assert (_run(env, actions[K:]) - reference).abs().max().item() < 2e-3
    env.close()


def test_recorded_states_restore_in_a_fresh_env(tmp_path):
    """ManiSkill's RecordEpisode stores our state dicts in its h5 file; each stored state, set in
    another env (directly or through ``reset(options={"reset_to_env_states": ...})``), gives the
    recorded observation."""
    import h5py
    from mani_skill.trajectory import utils as trajectory_utils
    from mani_skill.utils.wrappers.record import RecordEpisode

    env = RecordEpisode(gym.make("VILC-FallingObject-v1"), output_dir=str(tmp_path), save_video=False,
                        save_trajectory=True, trajectory_name="traj")
    env.action_space.seed(0)
    obs, _ = env.reset(seed=2)
    recorded = [obs.clone()] + [o[:, :-1] for o in _run(env, [env.action_space.sample() for _ in range(5)]).split(1)]
    env.close()
    with h5py.File(tmp_path / "traj.h5") as f:
        states = trajectory_utils.dict_to_list_of_dicts(f["traj_0"]["env_states"])
        states = [trajectory_utils.index_dict(f["traj_0"]["env_states"], i) for i in range(len(states))]
    assert len(states) == len(recorded) and {"controller", "task"} <= set(states[0])
    fresh = gym.make("VILC-FallingObject-v1")
    fresh.reset(seed=11)
    for i in (5, 1, 3):
        fresh.unwrapped.set_state_dict(states[i])
        assert torch.equal(fresh.unwrapped.get_obs(), recorded[i]), i
    obs, _ = fresh.reset(options={"reset_to_env_states": {"env_states": states[4]}})
    assert torch.equal(obs, recorded[4])
    fresh.close()
