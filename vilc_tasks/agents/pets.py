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
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np
import torch

from vilc_tasks.agents.base import Agent, EnvBinding, register_agent
from vilc_tasks.agents.models import FitConfig, PENN, PENNConfig
from vilc_tasks.agents.optim import CEM, CEMConfig
from vilc_tasks.agents.rollout import Dynamics, ModelDynamics, RewardFn, rollout_objective
from vilc_tasks.specs.base import CostWeights, TaskSpec, reward

HELD_PARTS: Tuple[str, ...] = ("f_ext", "goal_pos")
#: held over the horizon on force-tracking tasks: the contact force is what the gains shape
#: (and what the reward scores), so the model predicts it; only the set-point is held
FORCE_HELD_PARTS: Tuple[str, ...] = ("f_desired",)
_COMMON_PARTS = ("eef_pos", "eef_vel", "f_ext", "goal_pos", "stiffness")


@dataclass
class MPCConfig:
    """Planner and model options shared by the model-based agents.

    Attributes:
        horizon: MPC horizon (steps).
        particles: TS-inf particles per action sequence (a multiple of ensemble_size).
        population, elites, iterations, alpha: CEM options (alpha = smoothing).
        ensemble_size, hidden, activation: PENN architecture.
        random_episodes: episodes of random actions before the first model fit.
        max_epochs, batch_size, lr: PENN training options.
        sample_noise: rollouts draw each step from the member's Gaussian (aleatoric
            noise, as PETS); False propagates the member means, and each member then
            needs one particle per sequence.
    """

    horizon: int = 5
    particles: int = 20
    population: int = 200
    elites: int = 40
    iterations: int = 10
    alpha: float = 0.1
    ensemble_size: int = 5
    hidden: Tuple[int, ...] = (256, 256, 256)
    activation: str = "silu"
    random_episodes: int = 1
    max_epochs: int = 30
    batch_size: int = 256
    lr: float = 1e-3
    sample_noise: bool = True

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.particles % self.ensemble_size or self.particles <= 0:
            raise ValueError(
                f"particles ({self.particles}) must be a positive multiple of ensemble_size ({self.ensemble_size})"
            )
        if self.horizon < 1 or self.random_episodes < 1:
            raise ValueError(f"horizon and random_episodes must be >= 1, got {self.horizon}, {self.random_episodes}")
        self.cem_config()  # validates the CEM options

    def cem_config(self) -> CEMConfig:
        return CEMConfig(population=self.population, elites=self.elites, iterations=self.iterations, alpha=self.alpha)

    def fit_config(self) -> FitConfig:
        return FitConfig(max_epochs=self.max_epochs, batch_size=self.batch_size, lr=self.lr)


def task_spec_of(binding: EnvBinding) -> TaskSpec:
    """The task spec a binding was read from, as far as the reward needs it.

    Impedance tasks (``action_kind="stiffness"``): adapted axes and one (K_min, K_max) for all
    of them. Force-tracking tasks (``"force_gains"``): the gain names, their (low, high) bounds
    and the action map. Extra observation entries follow the common ones in layout order.

    Raises:
        ValueError: if the binding's layout or bounds are not those of a vilc task spec.
    """
    action_key = "stiffness" if binding.action_kind == "stiffness" else "force_gains"
    if binding.action_kind == "force_gains" and "f_desired" not in binding.obs_layout:
        raise ValueError(f"a force-tracking task's observation has an 'f_desired' entry, this one has no "
                         f"'f_desired': {sorted(binding.obs_layout)}")
    common = _COMMON_PARTS[:-1] + (action_key,)
    extras = tuple((k, b - a) for k, (a, b) in sorted(binding.obs_layout.items(), key=lambda kv: kv[1])
                   if k not in common)
    try:
        if binding.action_kind == "stiffness":
            if len(set(binding.stiffness_min)) > 1 or len(set(binding.stiffness_max)) > 1:
                raise ValueError(f"per-axis stiffness bounds {binding.stiffness_min}, {binding.stiffness_max}")
            spec = TaskSpec(name=binding.task_id or "task", adapted_dofs=binding.adapted_dofs,
                            k_min=binding.stiffness_min[0], k_max=binding.stiffness_max[0], extras=extras,
                            action_map=binding.action_map)
        else:
            spec = TaskSpec(name=binding.task_id or "task", adapted_dofs=binding.adapted_dofs, extras=extras,
                            action_kind=binding.action_kind, action_map=binding.action_map,
                            action_bounds=tuple(zip(binding.stiffness_min, binding.stiffness_max)))
    except ValueError as exc:  # ConfigError is a ValueError
        raise ValueError(f"the binding's action bounds are not those of a vilc task spec: {exc}") from None
    layout = {k: (s.start, s.stop) for k, s in spec.obs_layout.items()}
    if layout != dict(binding.obs_layout):
        raise ValueError(
            f"the observation layout {dict(binding.obs_layout)} is not that of a vilc task spec "
            f"({binding.action_kind} task: expected {layout})"
        )
    return spec


def task_reward_fn(binding: EnvBinding, weights: CostWeights) -> RewardFn:
    """The vilc tasks' pure reward rebuilt from a binding and cost weights.

    Every vilc env's ``reward_fn`` is :func:`vilc_tasks.specs.base.reward` of its spec, which
    depends only on what the binding saves (see :func:`task_spec_of`): the impedance cost
    (thesis eq. 11.2) on stiffness tasks, the force-tracking cost on force-gain tasks.
    """
    spec = task_spec_of(binding)

    def fn(obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return reward(obs, action, next_obs, spec, weights)

    return fn


def held_parts(binding: EnvBinding) -> Tuple[str, ...]:
    """Observation parts that PETS holds at their current value over the planning horizon."""
    return FORCE_HELD_PARTS if binding.action_kind == "force_gains" else HELD_PARTS


def collect_episode(
    env: gym.Env, policy: Callable[[np.ndarray], np.ndarray], max_steps: int, seed: int
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Run one episode of at most ``max_steps`` steps; return (obs, actions, next_obs, return).

    ``policy`` maps an observation to an env action.
    """
    obs, _ = env.reset(seed=seed)
    rows: List[Tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    total = 0.0
    for _ in range(max_steps):
        action = policy(obs)
        next_obs, r, terminated, truncated, _ = env.step(action)
        rows.append((np.asarray(obs, float), np.asarray(action, float), np.asarray(next_obs, float)))
        total += float(r)
        obs = next_obs
        if terminated or truncated:
            break
    o, a, n = (np.stack(c) for c in zip(*rows))
    return o, a, n, total


class ModelBasedAgent(Agent):
    """CEM-MPC over a learnt (or injected) model; subclasses define what the model sees.

    Subclasses implement :meth:`_layout` (model input features and predicted entries)
    and may override :meth:`_model_dims`.
    """

    Config: ClassVar[type] = MPCConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.model: Optional[PENN] = None
        self.dynamics: Optional[Dynamics] = None
        self.reward_fn: Optional[RewardFn] = None
        self.weights: Optional[CostWeights] = None
        self.seed = 0
        self._cem: Optional[CEM] = None
        self._disagreement_weight = 0.0

    # -- what the model sees (per subclass) ---------------------------------------------
    def _model_dims(self) -> Tuple[int, int]:
        raise NotImplementedError

    def _layout(self) -> Tuple[Callable[[torch.Tensor, torch.Tensor], torch.Tensor], torch.Tensor]:
        """(featurize(obs, action) -> model input, observation entries the model predicts)."""
        raise NotImplementedError

    def _training_set(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Model inputs and targets for transitions (obs, action, next_obs), rows aligned."""
        return self._inputs(obs, actions), self._targets(obs, next_obs)

    def _targets(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        _, index = self._layout()
        return next_obs[:, index.numpy()] - obs[:, index.numpy()]

    def _inputs(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        featurize, _ = self._layout()
        with torch.no_grad():
            return featurize(torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(actions, dtype=torch.float32)).numpy()

    # -- model and planner ----------------------------------------------------------------
    def _new_model(self, seed: int) -> PENN:
        in_dim, out_dim = self._model_dims()
        cfg = self.config
        return PENN(PENNConfig(in_dim, out_dim, cfg.ensemble_size, cfg.hidden, cfg.activation), seed=seed)

    def set_model(self, model: PENN) -> None:
        """Plan with ``model`` (its dimensions must fit this agent's binding)."""
        expected = self._model_dims()
        got = (model.config.in_dim, model.config.out_dim)
        if got != expected:
            raise ValueError(f"model maps {got[0]} inputs to {got[1]} outputs, this agent needs {expected}")
        if self.config.particles % model.ensemble_size:
            raise ValueError(
                f"particles ({self.config.particles}) must be a multiple of the model's {model.ensemble_size} members"
            )
        self.model = model
        featurize, index = self._layout()
        self.dynamics = ModelDynamics(model, featurize, index, self.config.sample_noise)

    def set_dynamics(self, dynamics: Dynamics) -> None:
        """Plan with known dynamics instead of a PENN (e.g. the analytic toy model)."""
        self.model = None
        self.dynamics = dynamics

    def _fit(self, data: List[Tuple[np.ndarray, np.ndarray, np.ndarray]], seed: int) -> Dict[str, Any]:
        obs, actions, next_obs = (np.concatenate(c) for c in zip(*data))
        if self.model is None:
            self.set_model(self._new_model(seed))
        return self.model.fit(*self._training_set(obs, actions, next_obs), self.config.fit_config(), seed)

    def _start_planner(self, seed: int) -> None:
        n = self._action_dim()
        self.seed = int(seed)
        self._cem = CEM(self.config.cem_config(), self.config.horizon, n, seed=self.seed)

    def reset(self) -> None:
        """Forget the previous plan and restart the planner's random stream (deterministic acting)."""
        if self._cem is not None:
            self._cem.reset()
            self._cem.generator.manual_seed(self.seed)

    def _plan(self, obs: np.ndarray, particles: Optional[int] = None) -> np.ndarray:
        """First action (normalised, [-1, 1]) of the CEM-MPC plan from ``obs`` (config particles by default)."""
        if self.dynamics is None or self._cem is None:
            raise RuntimeError(f"agent {self.name!r} has no model: call train(env, budget, seed) or load() first")
        obs_t = torch.as_tensor(obs, dtype=torch.float32)
        particles = particles or self.config.particles
        weight = self._disagreement_weight

        def objective(pop: torch.Tensor) -> torch.Tensor:
            return rollout_objective(self.dynamics, obs_t, pop, particles, self.reward_fn, weight, self._cem.generator)

        with torch.inference_mode():
            plan = self._cem.plan(objective)
        return plan[0].numpy().astype(np.float32)

    def _action_dim(self) -> int:
        return self._require_binding().action_dim

    # -- persistence ---------------------------------------------------------------------
    def _arrays(self) -> Dict[str, np.ndarray]:
        if self.model is None:
            raise RuntimeError(f"agent {self.name!r} plans with injected dynamics, which cannot be saved")
        arrays = self.model.to_arrays(prefix="model.")
        arrays["seed"] = np.array(self.seed)
        arrays["cost_weights"] = np.array([getattr(self.weights, f.name) for f in dataclasses.fields(CostWeights)])
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        for key in ("seed", "cost_weights"):
            if key not in arrays:
                raise ValueError(f"{type(self).__name__} file lacks the array {key!r}")
        names = [f.name for f in dataclasses.fields(CostWeights)]
        values = np.asarray(arrays["cost_weights"], dtype=float)
        if values.shape != (len(names),):
            raise ValueError(f"cost_weights has shape {values.shape}, expected ({len(names)},)")
        self.weights = CostWeights(**dict(zip(names, values.tolist())))
        self.reward_fn = task_reward_fn(self.binding, self.weights)
        in_dim, out_dim = self._model_dims()
        model = PENN.from_arrays({k: v for k, v in arrays.items() if k.startswith("model.")}, "model.", in_dim, out_dim)
        self.set_model(model)
        self._start_planner(int(arrays["seed"]))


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


_CHECKPOINT_KEY = "__pets_checkpoint__"


_MODEL_PREFIX = "model/"


def run_identity(env: gym.Env, budget: int, seed: int, action_dim: int,
                 init_from: Optional[str] = None) -> Dict[str, Any]:
    """What a training checkpoint must match to be resumed: budget, seed, task id, dimensions
    and the agent file a fine-tuning starts from (None: from scratch)."""
    return {"budget": int(budget), "seed": int(seed), "task": getattr(getattr(env, "spec", None), "id", None),
            "obs_dim": int(env.observation_space.shape[0]), "action_dim": int(action_dim),
            "init_from": None if init_from is None else str(init_from)}


def write_checkpoint(path: Path, meta: Dict[str, Any], data: List[Tuple[np.ndarray, ...]],
                      model: Optional[PENN]) -> None:
    """Write a model-based agent's training state to ``path`` atomically: ``meta`` (JSON: the run's
    identity, counters, random state), every episode's (obs, action, next_obs) and the model."""
    arrays = {f"{k}{i}": part for i, episode in enumerate(data) for k, part in zip("oan", episode)}
    if model is not None:  # each fit continues from the last one: the weights are part of the state
        arrays.update(model.to_arrays(_MODEL_PREFIX))
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays, **{_CHECKPOINT_KEY: np.array(json.dumps(meta))})
    os.replace(tmp, path)


def read_checkpoint(path: Path, expected: Dict[str, Any]
                     ) -> Tuple[Dict[str, Any], List[Tuple[np.ndarray, ...]], Optional[PENN]]:
    """The checkpoint's state, data and model; refuses a file of another run with a clear error."""
    try:
        with np.load(path) as f:
            meta = json.loads(str(f[_CHECKPOINT_KEY]))
            data = [tuple(f[f"{k}{i}"] for k in "oan") for i in range(int(meta["episode"]))]
            model_arrays = {k: f[k] for k in f.files if k.startswith(_MODEL_PREFIX)}
            model = PENN.from_arrays(model_arrays, _MODEL_PREFIX) if model_arrays else None
    except (OSError, KeyError, ValueError) as e:
        raise ValueError(f"{path} is not a readable training checkpoint ({e}); delete it to start over") from None
    wrong = {k: (meta.get(k), v) for k, v in expected.items() if meta.get(k) != v}
    if wrong:
        raise ValueError(f"checkpoint {path} belongs to another run: {wrong} (found, expected); "
                         "delete it or pass another checkpoint path")
    return meta, data, model


_DATA_KEYS = ("data.obs", "data.actions", "data.next_obs")


@register_agent
class PETSAgent(ModelBasedAgent):
    """PETS on the task's own reward; see the module docstring."""

    name: ClassVar[str] = "pets"
    Config: ClassVar[type] = PETSConfig

    def __init__(self, config: Any = None, reward_fn: Optional[RewardFn] = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._given_reward = reward_fn
        self._generic: Optional[Tuple[int, np.ndarray, np.ndarray]] = None  # obs_dim, action low, high
        # transitions of the last training (and of the file it fine-tuned), saved with save_data
        self._data: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None

    @classmethod
    def from_model(cls, path: str, **options: Any) -> "PETSAgent":
        """An agent that fine-tunes the PETS agent saved at ``path``: ``train(env, budget, seed)``
        continues from its model (and saved transitions); a budget of 0 only binds ``env``."""
        return cls(init_from=str(path), **options)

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
            self.reward_fn = self._given_reward or (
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

    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Random episodes, then alternate model fit and CEM-MPC episodes; at most ``budget`` steps.

        With ``init_from`` (fine-tuning) there are no random episodes: the first episode plans
        with the file's model, then every episode refits it on the file's transitions (if saved)
        and the new ones; a budget of 0 only binds ``env`` to the file's model.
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
        if ckpt is not None and ckpt.exists():
            meta, data, model = read_checkpoint(ckpt, run)
            returns, ends, samples, episode = list(meta["returns"]), list(meta["ends"]), meta["samples"], meta["episode"]
            rng.bit_generator.state = meta["rng"]
            if model is not None:
                self.set_model(model)
        n = self._action_dim()
        while samples < budget:
            if not fine_tune and episode < self.config.random_episodes:
                policy = lambda obs: self._to_env_action(rng.uniform(-1, 1, n).astype(np.float32))  # noqa: E731
            else:
                if data:  # a fine-tuning's first episode plans with the file's model as it is
                    self._fit(prior + data, seed + episode)
                self.reset()
                policy = lambda obs: self._to_env_action(self._plan(np.asarray(obs, float)))  # noqa: E731
            o, a, nx, ret = collect_episode(env, policy, budget - samples, seed + episode)
            if self._generic:  # the model sees normalised actions
                a = 2.0 * (a - self._generic[1]) / (self._generic[2] - self._generic[1]) - 1.0
            data.append((o, a, nx))
            returns.append(ret)
            samples += len(o)
            ends.append(samples)
            episode += 1
            if ckpt is not None:
                write_checkpoint(ckpt, {**run, "returns": returns, "ends": ends, "samples": samples,
                                         "episode": episode, "rng": rng.bit_generator.state}, data, self.model)
        everything = prior + data
        fit = self._fit(everything, seed + episode) if data else None
        self._data = tuple(np.concatenate(c) for c in zip(*everything)) if everything else None
        self.reset()
        return {"samples": samples, "episodes": episode, "episode_returns": returns, "episode_end_samples": ends,
                "final_fit": fit, "fine_tuned_from": self.config.init_from,
                "prior_samples": int(sum(len(d[0]) for d in prior))}

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """First action of the CEM-MPC plan (normalised on vilc envs, env units otherwise)."""
        if self._generic:
            obs = np.asarray(obs, dtype=np.float64)
            if obs.shape != (self._generic[0],):
                raise ValueError(f"agent 'pets' expects an observation of shape ({self._generic[0]},), got {obs.shape}")
        else:
            obs = self._check_obs(obs)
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
