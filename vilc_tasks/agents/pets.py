"""PETS (Chua et al. 2018): PENN dynamics + CEM-MPC with TS-inf, learnt on the task itself.

Training alternates model fitting and MPC episodes within a budget of env steps:
``random_episodes`` episodes of uniformly random actions first, then, every
episode, refit the PENN on all data and act by CEM-MPC on the task's own
reward. ``act`` plans with the same MPC.

What the model predicts. On a vilc impedance task the observation's dynamic
part is everything except ``f_ext`` and ``goal_pos``: the model predicts its
change from (obs, action), and f_ext and the goal are held at their current
values over the planning horizon (the planner cannot foresee a push; it reacts
at the next decision). On a force-tracking task (``action_kind ==
"force_gains"``: the action sets force-controller gains) the contact force is
what the gains shape and what the reward scores, so the model predicts every
entry but the set-point ``f_desired``. The reward is the task's own pure reward,
rebuilt from the binding saved with the agent (:func:`task_reward_fn`), so a
loaded agent plans on the same objective. On any other env with a continuous Box action space the whole
observation is dynamic; pass the batched torch reward ``reward_fn(obs, action,
next_obs)`` (action in env units) to the constructor. Such an agent acts in env
units and cannot be saved (the file format needs the vilc binding).

Act is deterministic: the planner's random stream restarts from the training
seed at every :meth:`reset`.

Long runs: with ``checkpoint="run.npz"`` the training state (every transition so far, the
model, the episode returns and the random state) is written after each episode, atomically,
and a later ``train`` with the same budget, seed and task resumes from it with the same
result as an uninterrupted run.

Fine-tuning: ``PETSAgent.from_model("agent.npz")`` (or ``init_from="agent.npz"``) trains on a
new env of the same observation / action layout starting from the saved agent's model, with
no random episodes, refitting on the saved transitions (written when the saved agent had
``save_data=True``) and the new ones.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np
import torch

from vilc_tasks.agents.base import Agent, EnvBinding, PathLike
from vilc_tasks.agents.checkpoint import read_checkpoint, run_identity, write_checkpoint

# the model-based parts lived here first; their names stay importable from this module
from vilc_tasks.agents.model_based import (  # noqa: F401
    ModelBasedAgent,
    MPCConfig,
    collect_episode,
    task_reward_fn,
    task_spec_of,
)
from vilc_tasks.agents.rollout import RewardFn
from vilc_tasks.agents.training_log import logs_training
from vilc_tasks.wrappers import CommonStiffness

HELD_PARTS: Tuple[str, ...] = ("f_ext", "goal_pos")
#: held over the horizon on force-tracking tasks: the contact force is what the gains shape
#: (and what the reward scores), so the model predicts it; only the set-point is held
FORCE_HELD_PARTS: Tuple[str, ...] = ("f_desired",)


def held_parts(binding: EnvBinding) -> Tuple[str, ...]:
    """Observation parts that PETS holds at their current value over the planning horizon."""
    return FORCE_HELD_PARTS if binding.action_kind == "force_gains" else HELD_PARTS



@dataclass
class PETSConfig(MPCConfig):
    """Options of :class:`PETSAgent` (planner and PENN options: see :class:`MPCConfig`).

    Attributes:
        checkpoint: path of a training checkpoint (``.npz``), written after every episode and
            resumed from by a ``train`` with the same budget, seed and task; None: no checkpoint.
        init_from: path of a saved PETS agent to fine-tune: ``train`` starts from its model (and
            its transitions, if the file holds them) instead of random episodes. The env must
            have the file's observation / action layout and bounds. None: learn from scratch.
        save_data: also write the training transitions into the agent file (for a later
            fine-tuning to refit on them); off by default to keep files small.
    """

    checkpoint: Optional[str] = None
    init_from: Optional[str] = None
    save_data: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.save_data, bool):
            raise ValueError(f"save_data must be True or False, got {self.save_data!r}")
        if self.init_from is not None and not isinstance(self.init_from, str):
            raise ValueError(f"init_from must be None or the path (str) of a saved PETS agent, got {self.init_from!r}")


_DATA_KEYS = ("data.obs", "data.actions", "data.next_obs")


class PETSAgent(ModelBasedAgent):
    """PETS on the task's own reward; see the module docstring."""

    name: ClassVar[str] = "pets"
    Config: ClassVar[type] = PETSConfig
    planner: ClassVar[bool] = True
    checkpoints: ClassVar[bool] = True
    transfers: ClassVar[bool] = True
    fine_tunes: ClassVar[bool] = True

    def __init__(self, config: Any = None, reward_fn: Optional[RewardFn] = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._given_reward = reward_fn
        self._generic: Optional[Tuple[int, np.ndarray, np.ndarray]] = None  # obs_dim, action low, high
        # transitions of the last training (and of the file it fine-tuned), saved with save_data
        self._data: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None

    @classmethod
    def from_model(cls, path: str, **options: Any) -> "PETSAgent":
        """An agent that fine-tunes the PETS agent saved at ``path``: ``train(env, budget, seed)``
        continues from its model (and saved transitions); :meth:`bind` binds ``env`` to it."""
        return cls(init_from=str(path), **options)

    @classmethod
    def continue_from(cls, path: str, **options: Any) -> "PETSAgent":
        """An agent whose ``train`` continues the PETS file ``path`` (its model, refitted on the
        transitions it kept and the new ones) and whose file keeps its transitions (``save_data``)."""
        return cls.from_model(path, **{**options, "save_data": True})

    def use_checkpoint(self, path: PathLike) -> None:
        """``train`` checkpoints into ``path`` (the ``checkpoint`` option)."""
        self.config = dataclasses.replace(self.config, checkpoint=os.fspath(path))

    def bind(self, env: gym.Env, seed: int) -> Dict[str, Any]:
        """Bind ``env`` to the model of the ``init_from`` file (or none), training nothing: what a
        ``train`` of budget 0 does, with its statistics."""
        reason = self.why_not_applicable(env)
        if reason is not None:
            raise ValueError(f"agent {self.name!r} cannot run on {env}: {reason}")
        self._bind_env(env)
        prior = self._start_model(env)
        self._start_planner(seed)
        prior_samples = int(sum(len(d[0]) for d in prior))
        self._start_fits(prior_samples or None)
        self._data = tuple(np.concatenate(c) for c in zip(*prior)) if prior else None
        self.reset()
        return {"samples": 0, "episodes": 0, "episode_returns": [], "episode_end_samples": [], "final_fit": None,
                "fine_tuned_from": self.config.init_from, "prior_samples": prior_samples, **self._fit_stats()}

    @classmethod
    def why_not_applicable(cls, env: gym.Env) -> Optional[str]:
        if not isinstance(env.action_space, gym.spaces.Box) or len(env.action_space.shape) != 1:
            return f"it needs a 1-D continuous Box action space, got {env.action_space}"
        if not isinstance(env.observation_space, gym.spaces.Box) or len(env.observation_space.shape) != 1:
            return f"it needs a 1-D Box observation space, got {env.observation_space}"
        return None

    def _model_dims(self) -> Tuple[int, int]:
        obs_dim = self._generic[0] if self._generic else self._require_binding().obs_dim
        _, index = self._layout()
        return obs_dim + self._action_dim(), len(index)

    def _action_dim(self) -> int:
        return len(self._generic[1]) if self._generic else super()._action_dim()

    def _held_parts(self) -> Tuple[str, ...]:
        return () if self._generic else held_parts(self._require_binding())

    def _layout(self):
        if self._generic:
            index = torch.arange(self._generic[0])
        else:
            binding = self._require_binding()
            held = {i for part in held_parts(binding) if part in binding.obs_layout
                    for i in range(*binding.obs_layout[part])}
            index = torch.tensor([i for i in range(binding.obs_dim) if i not in held])

        def featurize(obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
            return torch.cat([obs, action], dim=-1)

        return featurize, index

    def _to_env_action(self, action: np.ndarray) -> np.ndarray:
        if not self._generic:
            return action
        low, high = self._generic[1], self._generic[2]
        return (low + 0.5 * (np.clip(action, -1, 1) + 1.0) * (high - low)).astype(np.float32)

    def _bind_env(self, env: gym.Env) -> None:
        """Bind a vilc env (binding, cost weights, reward) or set up a generic Box env."""
        if Agent.why_not_applicable(env) is None:
            binding = self._bind(env)
            self._generic = None
            self.weights = getattr(env.unwrapped, "weights", None)
            # A task seen through CommonStiffness holds the axes it does not adapt at its fixed
            # stiffness: the wrapper's own reward charges those as the task does, which the reward
            # rebuilt from the 3-axis binding would not.
            exact = env.unwrapped.reward_fn if isinstance(env.unwrapped, CommonStiffness) else None
            self.reward_fn = self._given_reward or exact or (
                task_reward_fn(binding, self.weights) if self.weights is not None else env.unwrapped.reward_fn
            )
            return
        if self._given_reward is None:
            raise ValueError(f"{env} is not a vilc env: pass reward_fn=... (batched torch reward) to PETSAgent")
        space = env.action_space
        self._generic = (int(env.observation_space.shape[0]), space.low.astype(float), space.high.astype(float))
        low, high = torch.as_tensor(space.low), torch.as_tensor(space.high)
        given = self._given_reward

        def in_env_units(obs, action, next_obs):
            return given(obs, low + 0.5 * (action.clamp(-1, 1) + 1.0) * (high - low), next_obs)

        self.reward_fn = in_env_units

    def _start_model(self, env: gym.Env) -> List[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Fine-tuning: take the model of the ``init_from`` file and return its saved transitions
        (none if it holds none); from scratch: no model, no transitions."""
        self.model = None
        path = self.config.init_from
        if path is None:
            return []
        if self._generic:
            raise ValueError("init_from needs a vilc env: PETS agents trained on other envs cannot be saved")
        source = PETSAgent.load(path)
        diffs = source.binding.differences(self.binding)
        if diffs:
            raise ValueError(f"cannot fine-tune {path} on {getattr(env.spec, 'id', env)}: its observation / action "
                             "layout differs (file vs env): " + "; ".join(diffs))
        self.set_model(source.model)
        return [source._data] if source._data is not None else []

    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Random episodes, then alternate model fit and CEM-MPC episodes; at most ``budget`` steps.

        With ``init_from`` (fine-tuning) there are no random episodes: the first episode plans
        with the file's model, then every episode refits it on the file's transitions (if saved)
        and the new ones; a budget of 0 trains nothing (:meth:`bind`).

        With ``refit_growth`` > 0 an episode refits only once the transitions have grown by that
        fraction since the last fit (a fine-tuning's file model counts as fitted on the file's
        transitions); the fit after the last episode always runs. The result counts the fits
        and their seconds (``fits``, ``fit_seconds``).

        With ``tensorboard_log`` it logs what :class:`ModelBasedAgent` names, at the transitions
        so far (a fine-tuning's count from the file's transitions, so that chunks of a
        fine-tuning continue one curve).
        """
        reason = self.why_not_applicable(env)
        if reason is not None:
            raise ValueError(f"agent {self.name!r} cannot run on {env}: {reason}")
        if not (isinstance(budget, (int, np.integer)) and budget >= 0):
            raise ValueError(f"budget must be a non-negative number of env steps, got {budget!r}")
        self._bind_env(env)
        prior = self._start_model(env)
        fine_tune = self.model is not None
        self._start_planner(seed)
        rng = np.random.default_rng(seed)
        data, returns, ends, samples, episode = [], [], [], 0, 0
        ckpt = Path(self.config.checkpoint) if self.config.checkpoint else None
        run = run_identity(env, budget, seed, self._action_dim(), self.config.init_from)
        prior_samples = int(sum(len(d[0]) for d in prior))
        self._start_fits(prior_samples or None)
        if ckpt is not None and ckpt.exists():
            meta, data, model = read_checkpoint(ckpt, run)
            returns, ends = list(meta["returns"]), list(meta["ends"])
            samples, episode = meta["samples"], meta["episode"]
            rng.bit_generator.state = meta["rng"]
            self._start_fits(meta.get("fitted_at", prior_samples or None))
            self._fit_log.update(meta.get("fit_log", {}))  # the fits before the checkpoint count too
            if model is not None:
                self.set_model(model)
        n = self._action_dim()
        while samples < budget:
            planned = None
            if not fine_tune and episode < self.config.random_episodes:
                policy = lambda obs: self._to_env_action(rng.uniform(-1, 1, n).astype(np.float32))  # noqa: E731
            else:
                if data:  # a fine-tuning's first episode plans with the file's model as it is
                    self._fit_if_due(prior + data, seed + episode)
                self.reset()
                policy = lambda obs: self._to_env_action(self._plan(np.asarray(obs, float)))  # noqa: E731
                planned = self._planner_counters()
            o, a, nx, ret = collect_episode(env, policy, budget - samples, seed + episode)
            if self._generic:  # the model sees normalised actions
                a = 2.0 * (a - self._generic[1]) / (self._generic[2] - self._generic[1]) - 1.0
            data.append((o, a, nx))
            returns.append(ret)
            samples += len(o)
            ends.append(samples)
            episode += 1
            self._log_episode(ret, prior_samples + samples, planned)
            if ckpt is not None:
                write_checkpoint(ckpt, {**run, "returns": returns, "ends": ends, "samples": samples,
                                         "episode": episode, "rng": rng.bit_generator.state,
                                         "fitted_at": self._fitted_at, "fit_log": self._fit_log}, data, self.model)
        everything = prior + data
        fit = self._fit(everything, seed + episode) if data else None
        self._data = tuple(np.concatenate(c) for c in zip(*everything)) if everything else None
        self.reset()
        return {"samples": samples, "episodes": episode, "episode_returns": returns, "episode_end_samples": ends,
                "final_fit": fit, "fine_tuned_from": self.config.init_from, "prior_samples": prior_samples,
                **self._fit_stats()}

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """First action of the CEM-MPC plan (normalised on vilc envs, env units otherwise)."""
        if self._generic:
            obs = np.asarray(obs, dtype=np.float64)
            if obs.shape != (self._generic[0],):
                raise ValueError(f"agent 'pets' expects an observation of shape ({self._generic[0]},), got {obs.shape}")
        else:
            obs = self._held_force(self._check_obs(obs))
        return self._to_env_action(self._plan(obs))

    def save(self, path) -> None:
        """Write the agent (vilc envs only: the file format needs the binding and cost weights)."""
        if self._generic or self.weights is None:
            raise RuntimeError("a PETS agent trained on a non-vilc env (no task spec and cost weights) cannot be saved")
        super().save(path)

    def _arrays(self) -> Dict[str, np.ndarray]:
        arrays = super()._arrays()
        if self.config.save_data and self._data is not None:
            arrays.update(zip(_DATA_KEYS, self._data))
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        present = [k for k in _DATA_KEYS if k in arrays]
        if present and len(present) != len(_DATA_KEYS):
            raise ValueError(f"the file holds the transitions {present} but not all of {list(_DATA_KEYS)}")
        super()._restore_arrays({k: v for k, v in arrays.items() if k not in _DATA_KEYS})
        self._data = None
        if present:
            b = self.binding
            data = tuple(np.asarray(arrays[k], dtype=np.float64) for k in _DATA_KEYS)
            expected = ((b.obs_dim,), (b.action_dim,), (b.obs_dim,))
            if len({len(d) for d in data}) != 1 or any(d.shape[1:] != e for d, e in zip(data, expected)):
                raise ValueError(f"saved transitions of shapes {[d.shape for d in data]} do not fit obs_dim="
                                 f"{b.obs_dim}, action_dim={b.action_dim}")
            self._data = data
