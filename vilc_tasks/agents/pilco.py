"""PILCO for force tracking (Deisenroth & Rasmussen 2011; thesis ch. 9, Algorithm 4).

The agent learns the parameters of a force controller (e.g. the adaptive law's
(gamma_P, gamma_D)) as a state-feedback policy of the contact state
x = (F, p_z, v_z) = (f_ext[2], eef_pos[2], eef_vel[2]) (N, m, m/s):

1. a few episodes with uniformly random actions;
2. repeat within the sample budget: fit a GP dynamics model (x, u) -> x' - x
   (:class:`vilc_tasks.agents.gp.ExactGP`; optionally one model for contact
   establishment and one for the sweep, chosen by the observation's ``phase``:
   the contact phase is the value episodes start in, whatever the task numbers it,
   e.g. 1 / 2 on SweepForceTracking, 0 / 1 on the contact toy);
   propagate the state distribution analytically over the horizon
   (:mod:`vilc_tasks.agents.moment_matching`); minimise the summed expected
   saturating cost sum_t E[1 - exp(-(F_t - F_d)^2 / sigma_c^2)] over the policy
   parameters with L-BFGS on autograd gradients, with random restarts; run one
   episode with the new policy.

Policies act on the state standardised with the statistics of the random
episodes and end in the sine squashing u = sin(u~), so actions stay in
[-1, 1]: an RBF network (default) or a linear map.

When the gains change (option ``param_mode``): ``"episode"`` chooses them once, from
the episode's first state, and holds them (the rollout carries that action in the
propagated distribution instead of recomputing it); ``"step"`` is the thesis's
state-feedback policy, gains chosen at every step from the current state (the env
must accept them every step: ``gym.make("vilc/SweepForceTracking-v0",
param_mode="step")``); None (default) follows the env's own ``param_mode``.
The budget counts env steps, or whole episodes with ``budget_unit="episodes"``.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Sequence, Tuple

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor

from vilc_tasks.agents.base import EnvBinding, EpisodeBudgetAgent
from vilc_tasks.agents.gp import ExactGP, GPConfig
from vilc_tasks.agents.moment_matching import (
    GPTensors,
    Moments,
    PolicyMoments,
    expected_saturating_cost,
    joint_state_action,
    linear_policy_moments,
    propagate,
    propagate_joint,
    rbf_policy_moments,
    squashed,
)
from vilc_tasks.agents.rollout import TrainingBudget, check_budget_unit
from vilc_tasks.agents.training_log import TrainingLog, check_log_folder, logs_training

__all__ = ["PILCOAgent", "PILCOConfig", "rollout_cost", "rollout_cost_and_grad_time"]

DTYPE = torch.float64
POLICIES = ("rbf", "linear")
#: when the policy sets the gains: once per episode (held) or at every step (state feedback)
PARAM_MODES = ("episode", "step")
# (observation key, component) of each state variable: F, p_z, v_z.
STATE_PARTS: Tuple[Tuple[str, int], ...] = (("f_ext", 2), ("eef_pos", 2), ("eef_vel", 2))
STATE_DIM = len(STATE_PARTS)
_GP_KEYS = ("X_train", "lengthscales", "signal_var", "noise_var", "y_mean", "beta", "chol")


@dataclass
class PILCOConfig:
    """Options of :class:`PILCOAgent`.

    Attributes:
        policy: "rbf" (RBF network with ``n_basis`` Gaussian basis functions) or "linear".
        n_basis: number of RBF basis functions.
        random_episodes: episodes with uniformly random actions before the first fit.
        sigma_c: width of the saturating cost (N).
        target_force: desired force F_d (N); None reads the observation's ``f_desired``.
        horizon: rollout length (agent steps); None uses the length of the recorded episodes.
        restarts: random restarts of the policy search besides the warm start.
        lbfgs_iterations: L-BFGS iterations per start.
        gp_iterations: Adam steps of the GP hyperparameter fit.
        max_points: GP training points kept (subset of data); None keeps all.
        two_models: one GP for contact establishment (the phase episodes start in) and one
            for the sweep (the other phase value of the observation's ``phase``).
        include_noise: propagate the GP's observation noise into the predicted states.
        init_weight_std: standard deviation of the initial policy weights.
        keep_best: end with the policy of the learnt episode of lowest force MSE rather than
            the last one optimised (whose real episode may have been worse).
        param_mode: ``"episode"`` (gains chosen from the first state and held for the episode),
            ``"step"`` (state feedback: gains chosen at every step; needs an env that accepts
            them every step) or None (follow the env's ``param_mode``).
        budget_unit: what ``train``'s budget counts: ``"steps"`` (env steps) or ``"episodes"``.
        tensorboard_log: folder of TensorBoard event files of ``train`` (see
            :meth:`PILCOAgent.train`); None (default): no logging. It changes no result.
    """

    policy: str = "rbf"
    n_basis: int = 20
    random_episodes: int = 2
    sigma_c: float = 1.0
    target_force: Optional[float] = None
    horizon: Optional[int] = None
    restarts: int = 1
    lbfgs_iterations: int = 30
    gp_iterations: int = 100
    max_points: Optional[int] = 300
    two_models: bool = False
    include_noise: bool = False
    init_weight_std: float = 0.5
    keep_best: bool = True
    param_mode: Optional[str] = None
    budget_unit: str = "steps"
    tensorboard_log: Optional[str] = None

    def __post_init__(self) -> None:
        check_budget_unit(self.budget_unit)
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        if self.param_mode is not None and self.param_mode not in PARAM_MODES:
            raise ValueError(f"param_mode must be None (follow the env) or one of {list(PARAM_MODES)}, "
                             f"got {self.param_mode!r}")
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {list(POLICIES)}, got {self.policy!r}")
        for name in ("n_basis", "random_episodes", "lbfgs_iterations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        for name in ("restarts", "gp_iterations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ValueError(f"{name} must be an int >= 0, got {v!r}")
        for name in ("horizon", "max_points"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be None or an int >= 1, got {v!r}")
        for name in ("sigma_c", "init_weight_std"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if self.target_force is not None and not math.isfinite(self.target_force):
            raise ValueError(f"target_force must be None or a finite force in N, got {self.target_force!r}")


# -- policies -----------------------------------------------------------------------------
def _policy_shapes(policy: str, n_basis: int, action_dim: int) -> Dict[str, Tuple[int, ...]]:
    """Names and shapes of a policy's parameters."""
    if policy == "rbf":
        return {"centres": (n_basis, STATE_DIM), "log_lengthscales": (STATE_DIM,), "weights": (action_dim, n_basis)}
    return {"W": (action_dim, STATE_DIM), "b": (action_dim,)}


def _policy_moments(policy: str, params: Mapping[str, Tensor], state_mean: Tensor, state_std: Tensor) -> PolicyMoments:
    """Moment map of u = sin(g(z)), z = (x - state_mean) / state_std, g the RBF network or linear map."""

    def raw(m: Tensor, S: Tensor) -> Moments:
        mz = (m - state_mean) / state_std
        Sz = S / (state_std.unsqueeze(-1) * state_std.unsqueeze(-2))
        if policy == "rbf":
            out = rbf_policy_moments(mz, Sz, params["centres"], params["weights"],
                                     torch.exp(params["log_lengthscales"]))
        else:
            out = linear_policy_moments(mz, Sz, params["W"], params["b"])
        return Moments(out.mean, out.cov, out.cross * state_std.unsqueeze(-1))  # Cov[x, .] = diag(std) Cov[z, .]

    action_dim = (params["weights"] if policy == "rbf" else params["W"]).shape[0]
    return squashed(raw, torch.ones(action_dim, dtype=DTYPE))


def _random_policy(policy: str, n_basis: int, action_dim: int, std: float, gen: torch.Generator) -> Dict[str, Tensor]:
    """Initial parameters: centres spread like the standardised states, small random weights."""
    shapes = _policy_shapes(policy, n_basis, action_dim)
    if policy == "rbf":
        return {"centres": torch.randn(shapes["centres"], generator=gen, dtype=DTYPE),
                "log_lengthscales": torch.zeros(shapes["log_lengthscales"], dtype=DTYPE),
                "weights": std * torch.randn(shapes["weights"], generator=gen, dtype=DTYPE)}
    return {name: std * torch.randn(shape, generator=gen, dtype=DTYPE) for name, shape in shapes.items()}


# -- rollout --------------------------------------------------------------------------------
def rollout_cost(
    policy: PolicyMoments,
    models: Sequence[GPTensors],
    model_index: Sequence[int],
    m0: Tensor,
    S0: Tensor,
    target: Tensor,
    sigma_c: float,
    hold_action: bool = False,
    include_noise: bool = False,
) -> Tensor:
    """Summed expected saturating cost of the force over a moment-matched rollout.

    Args:
        policy: moment map of the action given the state.
        models: dynamics GPs (x, u) -> x' - x.
        model_index: per step t, which of ``models`` predicts step t -> t + 1
            (its length is the horizon).
        m0, S0: (D,), (D, D) initial state distribution; state[0] is the force (N).
        target: (1,) desired force (N).
        sigma_c: cost width (N).
        hold_action: carry the first action through the rollout (episode-wise parameters).
        include_noise: add the GPs' observation noise to the predicted deltas.

    Returns:
        sum_{t=1..H} E[c(F_t)], a scalar tensor.
    """
    D = m0.shape[-1]
    total = m0.new_zeros(())
    m_joint, S_joint = joint_state_action(m0, S0, policy)
    m, S = m0, S0
    for k in model_index:
        if hold_action:
            m_joint, S_joint = propagate_joint(m_joint, S_joint, models[k], D, include_noise=include_noise)
            m, S = m_joint[:D], S_joint[:D, :D]
        else:
            m, S = propagate(m, S, policy, models[k], include_noise=include_noise)
        total = total + expected_saturating_cost(m[:1], S[:1, :1], target, sigma_c)
    return total


def rollout_cost_and_grad_time(n_points: int, horizon: int, n_basis: int = 20, action_dim: int = 2,
                               seed: int = 0) -> float:
    """Wall time (s) of one moment-matched rollout plus its policy gradient.

    A random GP with ``n_points`` training points on (x, u) (D = 3 + action_dim
    inputs, 3 outputs) and an RBF policy; for timing against data size.
    """
    gen = torch.Generator().manual_seed(seed)
    X = torch.randn(n_points, STATE_DIM + action_dim, generator=gen, dtype=DTYPE)
    Y = 0.1 * torch.randn(n_points, STATE_DIM, generator=gen, dtype=DTYPE)
    gp = ExactGP(iterations=0).fit(X, Y)
    params = {k: v.requires_grad_() for k, v in _random_policy("rbf", n_basis, action_dim, 0.5, gen).items()}
    policy = _policy_moments("rbf", params, torch.zeros(STATE_DIM, dtype=DTYPE), torch.ones(STATE_DIM, dtype=DTYPE))
    start = time.perf_counter()
    cost = rollout_cost(policy, [GPTensors.from_gp(gp)], [0] * horizon, torch.zeros(STATE_DIM, dtype=DTYPE),
                        0.01 * torch.eye(STATE_DIM, dtype=DTYPE), torch.ones(1, dtype=DTYPE), 1.0)
    cost.backward()
    return time.perf_counter() - start


def env_param_mode(env: gym.Env) -> Optional[str]:
    """The env's ``param_mode`` ("episode": it holds the first action of an episode; "step"),
    read from the env or from the simulator task a gymnasium adapter wraps; None if it has none."""
    base = env.unwrapped
    for holder in (base, getattr(base, "sim_env", None)):
        mode = getattr(holder, "param_mode", None)
        if mode is not None:
            return str(mode)
    return None


def phase_groups(phases: np.ndarray, starts: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Masks (contact, sweep) of the steps of ``phases``: contact steps carry the phase value that
    the episodes start in (``starts``: each episode's first phase), sweep steps any other value.

    Raises:
        ValueError: if the episodes start in different phases or more than two values appear.
    """
    first = np.unique(np.asarray(starts, dtype=float))
    values = np.unique(phases)
    if len(first) != 1 or len(values) > 2:
        raise ValueError(f"two_models needs episodes that start in one phase and two phase values in all, got "
                         f"first phases {first.tolist()} and phase values {values.tolist()}")
    contact = np.isclose(phases, first[0])
    return contact, ~contact


# -- the agent --------------------------------------------------------------------------------
@dataclass
class _Episode:
    states: np.ndarray  # (T + 1, D)
    actions: np.ndarray  # (T, F), the actions in effect during each step
    phases: np.ndarray  # (T,), phase at the start of each step
    target: float  # desired force (N)
    force_mse: float
    reward: float  # the env's summed reward


class PILCOAgent(EpisodeBudgetAgent):
    """PILCO with GP dynamics, moment matching and L-BFGS policy search (module docstring)."""

    name: ClassVar[str] = "pilco"
    version: ClassVar[int] = 1
    Config: ClassVar[type] = PILCOConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.policy_params: Dict[str, Tensor] = {}
        self.models: List[ExactGP] = []
        self.state_mean = torch.zeros(STATE_DIM, dtype=DTYPE)
        self.state_std = torch.ones(STATE_DIM, dtype=DTYPE)
        self.target = torch.zeros(1, dtype=DTYPE)
        self.hold_action = False
        self.contact_phase: Optional[float] = None  # phase value of contact establishment (two_models)
        self._held: Optional[np.ndarray] = None  # the episode's gains when the agent holds them itself
        self._log = TrainingLog()  # the TensorBoard log of a running train (logs_training)

    def reset(self) -> None:
        """Start of an episode: with ``param_mode="episode"`` the next action is chosen afresh."""
        self._held = None

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        if binding.action_kind != "force_gains":
            return f"it learns force-controller gains, but the task's action sets {binding.action_kind}"
        layout = binding.obs_layout
        for key, index in STATE_PARTS:
            if key not in layout or layout[key][1] - layout[key][0] <= index:
                return f"the observation has no {key!r} with a z component (PILCO's state is F, p_z, v_z)"
        return None

    # -- acting -------------------------------------------------------------------------------
    def _state(self, obs: np.ndarray) -> np.ndarray:
        lay = self.binding.obs_layout
        return np.array([obs[lay[key][0] + i] for key, i in STATE_PARTS], dtype=np.float64)

    def _policy(self, params: Optional[Mapping[str, Tensor]] = None) -> PolicyMoments:
        return _policy_moments(self.config.policy, params or self.policy_params, self.state_mean, self.state_std)

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """sin(g(standardised (F, p_z, v_z))) for the observation; deterministic. With
        ``param_mode="episode"`` the first action after :meth:`reset` is repeated until the next."""
        obs = self._check_obs(obs)
        if not self.policy_params:
            raise RuntimeError("PILCO has no policy yet: call train(env, budget, seed) or load() first")
        if self._held is not None:
            return self._held.copy()
        x = torch.as_tensor(self._state(obs), dtype=DTYPE)
        with torch.no_grad():
            u = self._policy()(x, torch.zeros(STATE_DIM, STATE_DIM, dtype=DTYPE)).mean
        action = np.clip(u.numpy(), -1.0, 1.0).astype(np.float32)
        if self.config.param_mode == "episode":
            self._held = action.copy()
        return action

    def _resolve_param_mode(self, env: gym.Env) -> bool:
        """Whether the rollout holds the first action (episode-wise gains), from the option and the env."""
        wanted, env_mode = self.config.param_mode, env_param_mode(env)
        if wanted == "step" and env_mode == "episode":
            task = getattr(getattr(env, "spec", None), "id", None) or type(env.unwrapped).__name__
            raise ValueError(f"param_mode='step' (state-feedback gains) needs an env that accepts gains at every "
                             f"step, but {task} holds the first action of each episode (its param_mode is "
                             f"'episode'): make it with param_mode='step', or use PILCO's param_mode='episode'")
        return (wanted or env_mode or "step") == "episode"

    # -- training -------------------------------------------------------------------------------
    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Random episodes, then model fit / policy search / one episode until the budget is spent.

        ``budget`` counts env steps, or whole episodes with ``budget_unit="episodes"``.

        Returns:
            ``samples`` (env steps used), ``episodes``, ``episode_force_mse`` (per episode, N^2),
            ``episode_random`` (whether each episode used random actions),
            ``predicted_cost`` (the optimised rollout cost before each learnt episode),
            ``model_points`` (per fit, the data points of each dynamics model) and
            ``hold_action`` (whether the gains were held per episode).

        With ``tensorboard_log`` it logs, at the env steps so far: ``train/episode_return`` of
        every episode, ``train/episode_force_mse`` (N^2), at every fit
        ``gp/neg_log_marginal_likelihood`` (per data point, summed over the outputs, standardised
        units; with two models ``..._contact`` and ``..._sweep``) and after every policy search
        ``policy/predicted_cost`` (the optimised rollout cost).
        """
        cfg = self.config
        spend = TrainingBudget(budget, cfg.budget_unit)
        binding = self._bind(env)
        self.hold_action = self._resolve_param_mode(env)
        self.contact_phase = None
        rng = np.random.default_rng(seed)
        gen = torch.Generator().manual_seed(seed)
        episodes: List[_Episode] = []
        stats: Dict[str, Any] = {"samples": 0, "episodes": 0, "episode_force_mse": [], "episode_random": [],
                                 "predicted_cost": [], "model_points": [], "hold_action": self.hold_action}
        self.policy_params = _random_policy(cfg.policy, cfg.n_basis, binding.action_dim, cfg.init_weight_std, gen)
        best: Optional[Tuple[float, Any]] = None  # (force MSE, policy) of the best learnt episode
        while spend.left:
            random_phase = len(episodes) < cfg.random_episodes
            if not random_phase:
                if len(episodes) == cfg.random_episodes:
                    self._set_normalisation(episodes)
                stats["predicted_cost"].append(self._improve_policy(episodes, gen, seed + len(episodes), stats))
            episode = self._run_episode(env, spend.episode_steps(), rng if random_phase else None,
                                        int(rng.integers(2**31 - 1)))
            episodes.append(episode)
            spend.spend(len(episode.actions))
            stats["samples"], stats["episodes"] = spend.steps, spend.episodes
            stats["episode_force_mse"].append(episode.force_mse)
            stats["episode_random"].append(random_phase)
            self._log.episode_return(episode.reward, spend.steps)
            self._log.scalar("train/episode_force_mse", episode.force_mse, spend.steps)
            if not random_phase and (best is None or episode.force_mse < best[0]):
                best = (episode.force_mse, copy.deepcopy(self.policy_params))
        if len(episodes) <= cfg.random_episodes:
            self._set_normalisation(episodes)
            self._improve_policy(episodes, gen, seed, stats)
        elif cfg.keep_best and best is not None:
            self.policy_params = best[1]
        return stats

    def _run_episode(self, env: gym.Env, max_steps: int, rng: Optional[np.random.Generator], seed: int) -> _Episode:
        """One episode (at most ``max_steps``); random uniform actions when ``rng`` is given."""
        binding = self.binding
        lay = binding.obs_layout
        obs, info = env.reset(seed=seed)
        self.reset()
        states, actions, phases, sq_err, total = [self._state(obs)], [], [], [], 0.0
        target = self._target_from(obs)
        held_random: Optional[np.ndarray] = None
        for _ in range(max_steps):
            if rng is not None:
                a = rng.uniform(-1.0, 1.0, binding.action_dim).astype(np.float32)
                if self.config.param_mode == "episode":  # random gains held for the episode too
                    held_random = a if held_random is None else held_random
                    a = held_random
            else:
                a = self.act(obs, info)
            phases.append(float(obs[lay["phase"][0]]) if "phase" in lay else 0.0)
            obs, reward, terminated, truncated, info = env.step(a)
            total += float(reward)
            # The parameters in effect are read back, so a held (episode-wise) action is recorded as applied.
            applied = binding.stiffness_to_action(binding.obs_part(obs, "force_gains")) if "force_gains" in lay else a
            actions.append(np.asarray(applied, dtype=np.float64))
            states.append(self._state(obs))
            sq_err.append((states[-1][0] - target) ** 2)
            if terminated or truncated:
                break
        metrics = info.get("episode_metrics", {}) if isinstance(info, Mapping) else {}
        force_mse = float(metrics.get("force_mse", np.mean(sq_err)))
        return _Episode(np.array(states), np.array(actions), np.array(phases), target, force_mse, total)

    def _target_from(self, obs: np.ndarray) -> float:
        if self.config.target_force is not None:
            return float(self.config.target_force)
        lay = self.binding.obs_layout
        if "f_desired" not in lay:
            raise ValueError("the observation has no 'f_desired': give PILCO target_force=... (N)")
        return float(obs[lay["f_desired"][0]])

    def _set_normalisation(self, episodes: Sequence[_Episode]) -> None:
        states = np.concatenate([e.states for e in episodes])
        self.state_mean = torch.as_tensor(states.mean(0), dtype=DTYPE)
        std = states.std(0)
        self.state_std = torch.as_tensor(np.where(std > 1e-12, std, 1.0), dtype=DTYPE)

    def _fit_models(self, episodes: Sequence[_Episode], seed: int) -> Tuple[List[int], List[int]]:
        """Fit the dynamics GP(s); returns the model index of each step of the rollout horizon
        and the number of data points of each model.

        With ``two_models`` the steps split by :func:`phase_groups`; while one phase has fewer
        than 2 steps (e.g. no episode has reached the sweep yet) a single model takes them all.
        """
        cfg = self.config
        X = np.concatenate([np.hstack([e.states[:-1], e.actions]) for e in episodes])
        Y = np.concatenate([e.states[1:] - e.states[:-1] for e in episodes])
        phases = np.concatenate([e.phases for e in episodes])
        gp_config = GPConfig(iterations=cfg.gp_iterations, max_points=cfg.max_points, seed=seed)
        groups = [np.ones(len(X), dtype=bool)]
        if cfg.two_models:
            contact, sweep = phase_groups(phases, [e.phases[0] for e in episodes])
            self.contact_phase = float(episodes[0].phases[0])
            if contact.sum() >= 2 and sweep.sum() >= 2:
                groups = [contact, sweep]
        self.models = [ExactGP(gp_config).fit(torch.as_tensor(X[g]), torch.as_tensor(Y[g])) for g in groups]
        names = [""] if len(self.models) == 1 else ["_contact", "_sweep"]
        for gp, name in zip(self.models, names):
            self._log.scalar(f"gp/neg_log_marginal_likelihood{name}", gp.train_nll, len(X))
        # The phase of each rollout step follows the latest episode (held after its end).
        last = episodes[-1].phases
        horizon = cfg.horizon or len(last)
        schedule = np.pad(last[:horizon], (0, max(horizon - len(last), 0)), mode="edge")
        if len(self.models) == 1:
            return [0] * len(schedule), [int(len(X))]
        return [0 if np.isclose(p, self.contact_phase) else 1 for p in schedule], [int(g.sum()) for g in groups]

    def _initial_distribution(self, episodes: Sequence[_Episode]) -> Tuple[Tensor, Tensor]:
        x0 = np.stack([e.states[0] for e in episodes])
        cov = np.cov(x0.T, bias=True) if len(x0) > 1 else np.zeros((STATE_DIM, STATE_DIM))
        jitter = 1e-6 * np.diag(self.state_std.numpy() ** 2)
        return torch.as_tensor(x0.mean(0), dtype=DTYPE), torch.as_tensor(cov + jitter, dtype=DTYPE)

    def _improve_policy(self, episodes: Sequence[_Episode], gen: torch.Generator, seed: int,
                        stats: Optional[Dict[str, Any]] = None) -> float:
        """Fit the model(s) and minimise the rollout cost with L-BFGS from the current and random starts."""
        cfg = self.config
        model_index, points = self._fit_models(episodes, seed)
        if stats is not None:
            stats["model_points"].append(points)
        models = [GPTensors.from_gp(gp) for gp in self.models]
        m0, S0 = self._initial_distribution(episodes)
        self.target = torch.tensor([episodes[-1].target], dtype=DTYPE)

        def cost_of(params: Mapping[str, Tensor]) -> Tensor:
            return rollout_cost(self._policy(params), models, model_index, m0, S0, self.target, cfg.sigma_c,
                                hold_action=self.hold_action, include_noise=cfg.include_noise)

        starts = [{k: v.detach().clone() for k, v in self.policy_params.items()}]
        starts += [_random_policy(cfg.policy, cfg.n_basis, self.binding.action_dim, cfg.init_weight_std, gen)
                   for _ in range(cfg.restarts)]
        with torch.no_grad():
            best_params, best_cost = starts[0], float(cost_of(starts[0]))
        for start in starts:
            params = {k: v.clone().requires_grad_() for k, v in start.items()}
            opt = torch.optim.LBFGS(list(params.values()), max_iter=cfg.lbfgs_iterations,
                                    line_search_fn="strong_wolfe")

            def closure() -> Tensor:
                opt.zero_grad()
                loss = cost_of(params)
                loss.backward()
                return loss

            try:
                opt.step(closure)
                with torch.no_grad():
                    final = float(cost_of(params))
            except torch.linalg.LinAlgError:
                continue  # a start that drives the moments to a singular covariance is dropped
            if math.isfinite(final) and final < best_cost:
                best_params, best_cost = {k: v.detach().clone() for k, v in params.items()}, final
        self.policy_params = best_params
        self._log.scalar("policy/predicted_cost", best_cost, sum(len(e.actions) for e in episodes))
        return best_cost

    # -- persistence ------------------------------------------------------------------------------
    def _arrays(self) -> Dict[str, np.ndarray]:
        arrays = {f"policy_{k}": v.detach().numpy() for k, v in self.policy_params.items()}
        arrays.update(state_mean=self.state_mean.numpy(), state_std=self.state_std.numpy(),
                      target=self.target.numpy(), hold_action=np.array(self.hold_action))
        for i, gp in enumerate(self.models):
            arrays.update({f"gp{i}_{k}": v for k, v in gp.state_dict().items()})
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        cfg, binding = self.config, self.binding
        F = binding.action_dim
        shapes: Dict[str, Tuple[int, ...]] = {f"policy_{k}": s
                                              for k, s in _policy_shapes(cfg.policy, cfg.n_basis, F).items()}
        shapes.update(state_mean=(STATE_DIM,), state_std=(STATE_DIM,), target=(1,), hold_action=())
        n_models = len({k.split("_", 1)[0] for k in arrays if k.startswith("gp")})
        for i in range(n_models):
            n = arrays[f"gp{i}_X_train"].shape[0] if f"gp{i}_X_train" in arrays else 0
            D, E = STATE_DIM + F, STATE_DIM
            shapes.update({f"gp{i}_X_train": (n, D), f"gp{i}_lengthscales": (E, D), f"gp{i}_signal_var": (E,),
                           f"gp{i}_noise_var": (E,), f"gp{i}_y_mean": (E,), f"gp{i}_beta": (E, n),
                           f"gp{i}_chol": (E, n, n)})
        self._expect_arrays(arrays, shapes)
        self.policy_params = {k[len("policy_"):]: torch.as_tensor(np.array(v), dtype=DTYPE)
                              for k, v in arrays.items() if k.startswith("policy_")}
        self.state_mean = torch.as_tensor(np.array(arrays["state_mean"]), dtype=DTYPE)
        self.state_std = torch.as_tensor(np.array(arrays["state_std"]), dtype=DTYPE)
        self.target = torch.as_tensor(np.array(arrays["target"]), dtype=DTYPE)
        self.hold_action = bool(arrays["hold_action"])
        self.models = [ExactGP().load_state_dict({k: arrays[f"gp{i}_{k}"] for k in _GP_KEYS}) for i in range(n_models)]
