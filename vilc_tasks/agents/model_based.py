"""Model-based agents' shared parts: CEM-MPC over a learnt (or injected) model, on the task's reward.

:class:`ModelBasedAgent` plans with the cross-entropy method through a PENN ensemble
(:class:`~vilc_tasks.agents.penn.PENN`, TS-inf particles) or known dynamics, on the task's
own pure reward rebuilt from the saved binding (:func:`task_reward_fn`), so a loaded agent
plans on the same objective. PETS (:mod:`~vilc_tasks.agents.pets`) and MPVIC
(:mod:`~vilc_tasks.agents.mpvic`) subclass it and say what their model sees.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np
import torch

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.binding import EnvBinding
from vilc_tasks.agents.optim import CEM, ICEM, CEMConfig, ICEMConfig
from vilc_tasks.agents.penn import PENN, FitConfig, PENNConfig
from vilc_tasks.agents.rollout import Dynamics, ModelDynamics, RewardFn, rollout_objective
from vilc_tasks.agents.training_log import TrainingLog, check_log_folder
from vilc_tasks.specs.base import CostWeights, TaskSpec, reward

#: the MPC planners by name (:attr:`MPCConfig.planner`)
PLANNERS = {"cem": CEM, "icem": ICEM}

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
        refit_growth: refit the model only once its transitions have grown by this fraction
            since the last fit (:func:`refit_due`); 0 (default) refits after every episode, as
            PETS and Algorithm 6 do. A fit over N transitions costs about N x epochs / batch_size
            gradient steps, so refitting after every 100-step episode of a 20 000-step run costs
            about 100 fits over the final data; at 0.1 about 10 (the fits grow geometrically).
            The last fit of a ``train`` always runs.
        force_smoothing: a in [0, 1): when acting, the planner holds over its horizon, per axis,
            a force of the sign of the running mean m <- a m + (1 - a) f of the sensed force f (N)
            and of magnitude sqrt(m^2 + v), v <- a v + (1 - a) (f - m)^2 its running variance:
            the force whose square is the expected square of the next one, which is what a
            deviation cost Q (f / K)^2 averages; 0 (default) holds the last reading, as the thesis
            does. Under a push with white noise (CartesianCompliance's +-5 N every step) the
            reading repeats a noise sample that is gone by the next step, and a planner holding
            it lowers the stiffness where the next push may be strong (``benchmarks/ablation_cc.py``).
        planner: "cem" (default, the thesis's) or "icem" (:class:`~vilc_tasks.agents.optim.ICEM`:
            ``population`` is then its first iteration's, shrinking by ``population_decay``).
        noise_beta, population_decay, keep_elites: iCEM's options (:class:`ICEMConfig`);
            unused by "cem".
        tensorboard_log: folder of TensorBoard event files of ``train``
            (:mod:`~vilc_tasks.agents.training_log`: episode returns, model losses, planner
            statistics); None (default): no logging. It changes no result.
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
    refit_growth: float = 0.0
    force_smoothing: float = 0.0
    planner: str = "cem"
    noise_beta: float = 2.0
    population_decay: float = 1.25
    keep_elites: float = 0.3
    tensorboard_log: Optional[str] = None

    def __post_init__(self) -> None:
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        if self.planner not in PLANNERS:
            raise ValueError(f"unknown planner {self.planner!r}; valid planners are {sorted(PLANNERS)}")
        self.hidden = tuple(int(h) for h in self.hidden)
        if not (isinstance(self.force_smoothing, (int, float)) and 0.0 <= self.force_smoothing < 1.0):
            raise ValueError(f"force_smoothing must be an averaging factor in [0, 1), got {self.force_smoothing!r}")
        if not (np.isfinite(self.refit_growth) and self.refit_growth >= 0):
            raise ValueError(f"refit_growth must be a finite fraction >= 0, got {self.refit_growth!r}")
        if self.particles % self.ensemble_size or self.particles <= 0:
            raise ValueError(
                f"particles ({self.particles}) must be a positive multiple of ensemble_size ({self.ensemble_size})"
            )
        if self.horizon < 1 or self.random_episodes < 1:
            raise ValueError(f"horizon and random_episodes must be >= 1, got {self.horizon}, {self.random_episodes}")
        self.cem_config()  # validates the CEM options

    def cem_config(self) -> CEMConfig:
        """The planner's options: a :class:`CEMConfig`, or an :class:`ICEMConfig` for "icem"."""
        common = dict(population=self.population, elites=self.elites, iterations=self.iterations, alpha=self.alpha)
        if self.planner == "icem":
            return ICEMConfig(**common, noise_beta=self.noise_beta, population_decay=self.population_decay,
                              keep_elites=self.keep_elites)
        return CEMConfig(**common)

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
            if len(set(binding.action_low)) > 1 or len(set(binding.action_high)) > 1:
                raise ValueError(f"per-axis stiffness bounds {binding.action_low}, {binding.action_high}")
            spec = TaskSpec(name=binding.task_id or "task", adapted_dofs=binding.adapted_dofs,
                            k_min=binding.action_low[0], k_max=binding.action_high[0], extras=extras,
                            action_map=binding.action_map)
        else:
            spec = TaskSpec(name=binding.task_id or "task", adapted_dofs=binding.adapted_dofs, extras=extras,
                            action_kind=binding.action_kind, action_map=binding.action_map,
                            action_bounds=tuple(zip(binding.action_low, binding.action_high)))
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



def refit_due(samples: int, fitted_at: Optional[int], growth: float) -> bool:
    """Whether a model last fitted on ``fitted_at`` transitions (None: never) is refitted on ``samples``.

    Due when there is no fit yet, when ``growth`` is 0 (every call), or once the data has grown
    by the fraction ``growth``: ``samples >= (1 + growth) * fitted_at``.
    """
    if fitted_at is None or growth <= 0:
        return True
    return samples - fitted_at >= growth * fitted_at * (1.0 - 1e-9)  # 10% of 100 is 10, not 10.000000000000002


def fit_schedule(budget: int, episode_steps: int, growth: float, random_episodes: int = 1,
                 prior: int = 0) -> List[int]:
    """Transitions of every fit of a ``train`` of ``budget`` steps in episodes of ``episode_steps``.

    ``prior``: transitions a fine-tuning starts from (its file's model was fitted on them). The
    same :func:`refit_due` as the agents; the last entry is the final fit on everything.
    """
    sizes: List[int] = []
    fitted_at = prior if prior else None
    samples, episode = 0, 0
    while samples < budget:
        planned = prior > 0 or episode >= random_episodes
        if planned and samples > 0 and refit_due(prior + samples, fitted_at, growth):
            sizes.append(prior + samples)
            fitted_at = prior + samples
        samples += min(episode_steps, budget - samples)
        episode += 1
    if samples:
        sizes.append(prior + samples)
    return sizes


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

    With ``tensorboard_log`` a ``train`` logs, at the transitions of its data so far:
    ``train/episode_return`` of every training episode; ``model/train_loss`` (the PENN's
    Gaussian NLL on its training split, normalised units) and ``model/holdout_loss`` (its
    mean squared error on the held-out split, normalised units; where there is one) at every
    fit; and for every planned episode ``planner/evaluations_per_step`` (action sequences the
    planner scored per step) and ``planner/best_objective`` (the mean over its steps of the
    objective of the planner's best sequence: the predicted return over the horizon, plus the
    disagreement bonus while exploring).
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
        self._fitted_at: Optional[int] = None  # transitions of the last fit (refit_due)
        self._fit_log = {"fits": 0, "fit_seconds": 0.0}
        self._force_estimate: Optional[Tuple[np.ndarray, np.ndarray]] = None  # running mean, variance
        self._log = TrainingLog()  # the TensorBoard log of a running train (logs_training)
        self._plans, self._planned_value = 0, 0.0  # plans made and the sum of their best objectives

    # -- what the model sees (per subclass) ---------------------------------------------
    def _model_dims(self) -> Tuple[int, int]:
        raise NotImplementedError

    def _layout(self) -> Tuple[Callable[[torch.Tensor, torch.Tensor], torch.Tensor], torch.Tensor]:
        """(featurize(obs, action) -> model input, observation entries the model predicts)."""
        raise NotImplementedError

    def _held_parts(self) -> Tuple[str, ...]:
        """Observation parts the model takes as given and the planner holds over its horizon."""
        return ()

    def _training_set(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Model inputs and targets for transitions (obs, action, next_obs), rows aligned.

        The held parts (f_ext, the goal) enter with the values that acted during the step.
        On every simulator task (``f_ext_timing == "ended"``) ``next_obs`` holds them, since a
        sensed force describes the step that just ended; ``obs`` holds the previous step's, and
        under a force redrawn every step (CartesianCompliance's training mode, the sinusoid's
        noise) the model would otherwise never see the force that moved the arm.
        """
        acted = np.array(obs, copy=True)
        parts = self._held_parts()
        binding = self._require_binding() if parts else None
        if binding is not None and binding.f_ext_timing == "ended":
            layout = binding.obs_layout
            for sl in (slice(*layout[p]) for p in parts if p in layout):
                acted[:, sl] = next_obs[:, sl]
        return self._inputs(acted, actions), self._targets(obs, next_obs)

    def _targets(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        _, index = self._layout()
        return next_obs[:, index.numpy()] - obs[:, index.numpy()]

    def _inputs(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        featurize, _ = self._layout()
        with torch.no_grad():
            return featurize(torch.as_tensor(obs, dtype=torch.float32),
                             torch.as_tensor(actions, dtype=torch.float32)).numpy()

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
        started = time.perf_counter()
        obs, actions, next_obs = (np.concatenate(c) for c in zip(*data))
        if self.model is None:
            self.set_model(self._new_model(seed))
        fit = self.model.fit(*self._training_set(obs, actions, next_obs), self.config.fit_config(), seed)
        self._fitted_at = len(obs)
        self._fit_log["fits"] += 1
        self._fit_log["fit_seconds"] += time.perf_counter() - started
        self._log.scalar("model/train_loss", fit["train_nll"], len(obs))
        self._log.finite_scalar("model/holdout_loss", fit["holdout_mse"], len(obs))
        return fit

    def _start_fits(self, fitted_at: Optional[int] = None) -> None:
        """A new ``train``: no fit counted yet; the model (if any) was fitted on ``fitted_at`` transitions."""
        self._fitted_at = fitted_at
        self._fit_log = {"fits": 0, "fit_seconds": 0.0}

    def _fit_if_due(self, data: List[Tuple[np.ndarray, np.ndarray, np.ndarray]], seed: int) -> None:
        """Refit on ``data`` if the refit schedule says so (``refit_growth``, :func:`refit_due`)."""
        if refit_due(sum(len(d[0]) for d in data), self._fitted_at, self.config.refit_growth):
            self._fit(data, seed)

    def _fit_stats(self) -> Dict[str, Any]:
        """What the fits of the last ``train`` cost: their number and seconds."""
        return {"fits": self._fit_log["fits"], "fit_seconds": round(self._fit_log["fit_seconds"], 3)}

    def _planner_counters(self) -> Tuple[int, int, float]:
        """(sequences evaluated, plans made, sum of their best objectives) so far, for
        :meth:`_log_episode` to log an episode's planning from."""
        return (self._cem.evaluations if self._cem is not None else 0), self._plans, self._planned_value

    def _log_episode(self, episode_return: float, steps: int,
                     planned_since: Optional[Tuple[int, int, float]] = None) -> None:
        """Log a training episode that ended at ``steps`` transitions: its return and, for a planned
        one (``planned_since``: :meth:`_planner_counters` at its start), the planner's statistics."""
        self._log.episode_return(episode_return, steps)
        if planned_since is None:
            return
        evaluations, plans, value = (now - then for now, then in zip(self._planner_counters(), planned_since))
        if plans > 0:
            self._log.scalars({"planner/evaluations_per_step": evaluations / plans,
                               "planner/best_objective": value / plans}, steps)

    def _start_planner(self, seed: int) -> None:
        n = self._action_dim()
        self.seed = int(seed)
        self._cem = PLANNERS[self.config.planner](self.config.cem_config(), self.config.horizon, n, seed=self.seed)

    def reset(self) -> None:
        """Forget the previous plan and force average, and restart the planner's random stream
        (deterministic acting)."""
        self._force_estimate = None
        if self._cem is not None:
            self._cem.reset()
            self._cem.generator.manual_seed(self.seed)

    def _held_force(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` with its sensed ``f_ext`` replaced by the force ``force_smoothing`` holds (see
        :class:`MPCConfig`; ``obs`` itself when it is 0 or the observation has no ``f_ext``);
        call once per acted step."""
        a = self.config.force_smoothing
        part = self.binding.obs_layout.get("f_ext") if a > 0 and self.binding is not None else None
        if part is None:
            return obs
        sensed = np.asarray(obs[slice(*part)], dtype=np.float64)
        if self._force_estimate is None:
            mean, var = sensed, np.zeros_like(sensed)
        else:
            mean, var = self._force_estimate
            var = a * var + (1.0 - a) * (sensed - mean) ** 2
            mean = a * mean + (1.0 - a) * sensed
        self._force_estimate = (mean, var)
        out = np.array(obs, dtype=np.float64, copy=True)
        out[slice(*part)] = np.where(mean < 0, -1.0, 1.0) * np.sqrt(mean**2 + var)
        return out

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
        self._plans += 1
        self._planned_value += self._cem.last_best_value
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


__all__ = ["MPCConfig", "ModelBasedAgent", "collect_episode", "fit_schedule", "refit_due", "task_reward_fn",
           "task_spec_of"]
