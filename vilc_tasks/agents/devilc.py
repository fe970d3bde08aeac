"""DEVILC: data-efficient variable impedance learning control (thesis chapter 10, Algorithm 5).

Model: one GP per output DoF (an :class:`~vilc_tasks.agents.gp.ExactGP` with E = 2n
independent outputs, n = adapted axes) on

    input  (e_t, v_t, f_t, K_t)            (m, m/s, N, N/m; adapted axes only)
    output (x_{t+1} - x_t, v_{t+1} - v_t)  (m, m/s)

with x the end-effector position, e_t = x_t - goal_t its offset from the
reference held over the step, v the velocity and f_t the external force sensed
when the step starts (``f_ext`` of the observation: on the simulator tasks the
force of the step before, ``f_ext_timing == "ended"``). The policy sees the same
reading, so model, rollouts and acting share one sensing delay; a push that
starts within a step shows in the model's noise until it is sensed. The thesis's state is the absolute
[x, dx/dt]; using the offset from the reference makes the model independent of
where the task puts its goal, and a moving reference (Push) enters the rollout
through the replayed goal sequence: e_{t+1} = e_t + dx - (goal_{t+1} - goal_t).
With ``goal_input`` the reference's move over the step, goal_{t+1} - goal_t (m), is a
fifth input per axis.

Policy: K_t = pi(e_t, v_t, f_t) = a network with one hidden layer of 32 tanh
units and a tanh output, i.e. the normalised action in [-1, 1]^n; its inputs are
standardised with the mean / std of the first data set (saved with the policy).

Policy search: BIPOP-CMA-ES with UH noise handling (:mod:`vilc_tasks.agents.cmaes`)
on the expected cost over Monte-Carlo rollouts of the GP. One objective call
rolls out the whole population at once: every candidate runs ``mc_samples``
rollouts, sample j starting from the first state of a recorded episode and
replaying that episode's f_ext and goal sequence step by step (thesis eq. 10.4);
the next state is drawn from the GP's marginal predictive (observation noise included; with
``include_noise=False`` from the latent function's, as PILCO propagates by default).
Within one call every candidate sees the same episodes and the same normal
draws (common random numbers), so candidates are ranked on the same noise.
The cost of a step is minus the task's own pure reward
``env.unwrapped.reward_fn(obs, action, next_obs)`` evaluated on synthetic
observations built from the rollout state (goal at the origin, end-effector at
e on the adapted axes and on the goal elsewhere), so the search optimises the
env's cost restricted to the axes the policy controls.

Training (``train``): ``n_random_episodes`` episodes with uniformly random
stiffness per step, then episodes alternating "fit the GP on every recorded
step, search the policy, run it once"; with ``final_search`` the policy is
searched once more on all the data when the budget is spent. No data is
downsampled (``gp_max_points=None``). The budget counts env steps, or whole
episodes with ``budget_unit="episodes"`` (the thesis's "10 episodes":
``DevilcAgent(budget_unit="episodes").train(env, 12, seed)`` runs 2 random and 10
learnt episodes).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor

from vilc_tasks.agents.base import EnvBinding, EpisodeBudgetAgent
from vilc_tasks.agents.cmaes import CMAES, CMAConfig
from vilc_tasks.agents.gp import ExactGP, GPConfig
from vilc_tasks.agents.rollout import TrainingBudget, check_budget_unit
from vilc_tasks.agents.training_log import TrainingLog, check_log_folder, logs_training

__all__ = ["DevilcAgent", "DevilcConfig", "policy_forward", "policy_size", "rollout_costs"]

_OBS_PARTS = ("eef_pos", "eef_vel", "f_ext", "goal_pos")
_GP_PREFIX = "gp_"


@dataclass
class DevilcConfig:
    """Options of :class:`DevilcAgent`.

    Attributes:
        n_random_episodes: episodes with uniformly random stiffness before learning.
        hidden: hidden units of the policy network.
        mc_samples: Monte-Carlo rollouts per candidate policy and objective call.
        gp_iterations: Adam steps of each GP hyperparameter fit.
        gp_max_points: ``None`` fits the GP on every recorded step; else a
            subset of at most this many points (farthest-point selection).
        cma_sigma0: initial CMA-ES step size (policy weights).
        cma_popsize: population of the first CMA-ES run; ``None`` = cma's default.
        cma_restarts: large-population restarts (BIPOP small runs come on top).
        cma_max_iter: generations per CMA-ES run.
        search_evals: objective evaluations (candidate policies scored) per policy
            search, restarts and UH re-evaluations included.
        include_noise: draw each rollout step from the GP's predictive with its observation
            noise (True, the recorded default) or from the latent function's (False): the
            noise then stays out of the rollouts' states.
        goal_input: give the GP the reference's move over each step (goal_{t+1} - goal_t) as
            an input as well (False, the recorded default: the model sees (e, v, f, K) only,
            so on a task whose reference moves, e.g. Push, it cannot tell the arm's following
            it from noise).
        warm_start: start each search from the previous policy (else from zero).
        final_search: search once more on all the data after the last episode.
        budget_unit: what ``train``'s budget counts: ``"steps"`` (env steps, the agent
            protocol's default; the last episode is cut where they run out) or ``"episodes"``
            (exactly that many whole episodes, the random ones included, as the thesis counts).
        tensorboard_log: folder of TensorBoard event files of ``train`` (see
            :meth:`DevilcAgent.train`); None (default): no logging. It changes no result.
    """

    n_random_episodes: int = 2
    hidden: int = 32
    mc_samples: int = 5
    gp_iterations: int = 150
    gp_max_points: Optional[int] = None
    cma_sigma0: float = 0.5
    cma_popsize: Optional[int] = None
    cma_restarts: int = 1
    cma_max_iter: int = 60
    search_evals: int = 4000
    include_noise: bool = True
    goal_input: bool = False
    warm_start: bool = True
    final_search: bool = True
    budget_unit: str = "steps"
    tensorboard_log: Optional[str] = None

    def __post_init__(self) -> None:
        check_budget_unit(self.budget_unit)
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        ints = (("n_random_episodes", 1, False), ("hidden", 1, False), ("mc_samples", 1, False),
                ("gp_iterations", 0, False), ("gp_max_points", 2, True), ("cma_popsize", 2, True),
                ("cma_restarts", 0, False), ("cma_max_iter", 1, False), ("search_evals", 1, False))
        for name, minimum, optional in ints:
            value = getattr(self, name)
            if value is None and optional:
                continue
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
                raise ValueError(f"{name} must be an int >= {minimum}{' or None' if optional else ''}, got {value!r}")
        if not (isinstance(self.cma_sigma0, (int, float)) and math.isfinite(self.cma_sigma0) and self.cma_sigma0 > 0):
            raise ValueError(f"cma_sigma0 must be a positive step size, got {self.cma_sigma0!r}")
        for name in ("include_noise", "goal_input", "warm_start", "final_search"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")


# -- the policy network, batched over candidate parameter vectors -----------------------
def policy_size(in_dim: int, hidden: int, out_dim: int) -> int:
    """Number of weights of the one-hidden-layer policy."""
    return hidden * in_dim + hidden + out_dim * hidden + out_dim


def policy_forward(theta: Tensor, x: Tensor, hidden: int, out_dim: int) -> Tensor:
    """Normalised actions tanh(W2 tanh(W1 x + b1) + b2) for P parameter vectors at once.

    Args:
        theta: (P, policy_size) flat weights [W1 (hidden, in), b1, W2 (out, hidden), b2].
        x: (P, ..., in) standardised policy inputs.

    Returns:
        (P, ..., out_dim) actions in [-1, 1].
    """
    P, in_dim = theta.shape[0], x.shape[-1]
    w1, b1, w2, b2 = torch.split(theta, (hidden * in_dim, hidden, out_dim * hidden, out_dim), dim=1)
    flat = x.reshape(P, -1, in_dim)
    h = torch.tanh(torch.baddbmm(b1.unsqueeze(1), flat, w1.reshape(P, hidden, in_dim).transpose(1, 2)))
    out = torch.baddbmm(b2.unsqueeze(1), h, w2.reshape(P, out_dim, hidden).transpose(1, 2))
    return torch.tanh(out).reshape(x.shape[:-1] + (out_dim,))


# -- the Monte-Carlo rollout over the GP ---------------------------------------------------
def rollout_costs(
    theta: Tensor,
    gp: ExactGP,
    start: Tensor,
    forces: Tensor,
    goal_steps: Tensor,
    noise: Tensor,
    in_offset: Tensor,
    in_scale: Tensor,
    stiffness_range: Tuple[Tensor, Tensor],
    step_cost: Callable[[Tensor, Tensor, Tensor], Tensor],
    hidden: int,
    include_noise: bool = True,
    goal_input: bool = False,
) -> Tensor:
    """Mean summed cost of every candidate policy over S sampled GP rollouts of T steps.

    Args:
        theta: (P, policy_size) candidate policies.
        gp: fitted model, inputs (e, v, f, K), outputs (dx, dv); 2n outputs.
        start: (S, 2n) initial (e, v) of each rollout (m, m/s).
        forces: (S, T, n) replayed external force per step (N).
        goal_steps: (S, T, n) replayed goal change goal_{t+1} - goal_t (m).
        noise: (T, S, 2n) standard normal draws, shared by all candidates.
        in_offset, in_scale: (3n,) policy input standardisation.
        stiffness_range: (K_min, K_max), each (n,) N/m.
        step_cost: cost of a step from (e', v', action), each (P, S, n) -> (P, S).
        hidden: hidden units of the policy.
        include_noise: draw the next state with the GP's observation noise (else the latent
            function's variance only).
        goal_input: the GP's inputs end with the step's goal change (``goal_steps[:, t]``).

    Returns:
        (P,) expected cumulative cost.
    """
    P = theta.shape[0]
    S, T, n = forces.shape
    k_min, k_max = stiffness_range
    e = start[:, :n].expand(P, S, n)
    v = start[:, n:].expand(P, S, n)
    total = torch.zeros(P, S, dtype=theta.dtype)
    for t in range(T):
        f = forces[:, t].expand(P, S, n)
        x_pol = (torch.cat([e, v, f], -1) - in_offset) / in_scale
        action = policy_forward(theta, x_pol, hidden, n)
        K = k_min + 0.5 * (action + 1.0) * (k_max - k_min)
        inputs = [e, v, f, K] + ([goal_steps[:, t].expand(P, S, n)] if goal_input else [])
        mean, var = gp.predict(torch.cat(inputs, -1), include_noise=include_noise)
        delta = mean + var.sqrt() * noise[t]
        e = e + delta[..., :n] - goal_steps[:, t]
        v = v + delta[..., n:]
        total = total + step_cost(e, v, action)
    return total.mean(1)


@dataclass
class _Episode:
    """One recorded episode on the adapted axes: T transitions."""

    e: np.ndarray  # (T + 1, n) offset from the goal (m)
    v: np.ndarray  # (T + 1, n) velocity (m/s)
    f: np.ndarray  # (T, n) external force over each step (N)
    goal: np.ndarray  # (T + 1, n) goal (m)
    K: np.ndarray  # (T, n) commanded stiffness (N/m)
    cost: float  # summed env cost (-reward)

    @property
    def steps(self) -> int:
        return len(self.f)


class DevilcAgent(EpisodeBudgetAgent):
    """GP dynamics + NN stiffness policy searched by BIPOP/UH-CMA-ES (thesis ch. 10); see the module doc."""

    name: ClassVar[str] = "devilc"
    version: ClassVar[int] = 1
    Config: ClassVar[type] = DevilcConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.theta: Optional[np.ndarray] = None
        self.in_offset: Optional[np.ndarray] = None
        self.in_scale: Optional[np.ndarray] = None
        self.gp: Optional[ExactGP] = None
        self._log = TrainingLog()  # the TensorBoard log of a running train (logs_training)

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        other = binding.non_translational_dofs()
        if other:
            return f"it learns translational stiffness only, but the task adapts {list(other)}"
        sizes = {k: stop - start for k, (start, stop) in binding.obs_layout.items()}
        missing = [k for k in _OBS_PARTS if sizes.get(k) != 3]
        if missing:
            return f"the observation lacks the 3-vectors {missing}"
        if not callable(getattr(env.unwrapped, "reward_fn", None)):
            return "the env has no pure reward_fn(obs, action, next_obs) to plan with"
        return None

    # -- acting ---------------------------------------------------------------------------
    def _adapted_parts(self, obs: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(eef_pos, eef_vel, f_ext, goal_pos) on the adapted axes of observations (..., obs_dim)."""
        b = self.binding
        axes = list(b.axis_indices())
        return tuple(obs[..., slice(*b.obs_layout[key])][..., axes] for key in _OBS_PARTS)

    def _policy_input(self, obs: np.ndarray) -> np.ndarray:
        pos, vel, f, goal = self._adapted_parts(obs)
        return np.concatenate([pos - goal, vel, f])

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Normalised stiffness action of the learnt policy for ``obs``."""
        obs = self._check_obs(obs)
        if self.theta is None:
            raise RuntimeError("DEVILC has no policy yet: train() did not finish its first policy search")
        x = (torch.as_tensor(self._policy_input(obs)) - torch.as_tensor(self.in_offset))
        x = x / torch.as_tensor(self.in_scale)
        with torch.no_grad():
            a = policy_forward(torch.as_tensor(self.theta)[None], x[None], self.config.hidden, self.binding.action_dim)
        return a[0].numpy().astype(np.float32)

    # -- training ---------------------------------------------------------------------------
    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Random-stiffness episodes, then alternate GP fit / policy search / one episode.

        ``budget`` counts env steps, or whole episodes with ``budget_unit="episodes"``.

        Returns:
            ``samples`` (env steps), ``episodes``, ``episode_costs`` (summed env cost per episode,
            the learning curve), ``episode_kinds`` ("random" / "policy"),
            ``predicted_costs`` (the GP's estimate of each searched policy's
            cost), ``search_seconds``, ``fit_seconds``, ``search_evaluations``,
            ``search_generations`` and ``gp_points`` per search.

        With ``tensorboard_log`` it logs, at the env steps so far: ``train/episode_return`` of
        every episode (minus its summed cost), at every fit ``gp/neg_log_marginal_likelihood``
        (per data point, summed over the 2n outputs, standardised units) and after every
        policy search ``policy/predicted_cost`` (the GP's estimate of the found policy's cost).
        """
        cfg = self.config
        spend = TrainingBudget(budget, cfg.budget_unit)
        binding = self._bind(env)
        n = binding.action_dim
        rng = np.random.default_rng(seed)
        torch_gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        self.theta = self.in_offset = self.in_scale = self.gp = None
        episodes: List[_Episode] = []
        stats: Dict[str, Any] = {"samples": 0, "episodes": 0, "budget_unit": cfg.budget_unit,
                                 "episode_costs": [], "episode_kinds": [], "predicted_costs": [],
                                 "search_seconds": [], "fit_seconds": [], "search_evaluations": [],
                                 "search_generations": [], "gp_points": []}
        step_cost = self._step_cost(env.unwrapped)
        first_reset = True
        while spend.left:
            if len(episodes) >= cfg.n_random_episodes:
                self._learn(episodes, step_cost, rng, torch_gen, stats)
                policy = self.act
            else:
                def policy(obs, info=None):
                    return rng.uniform(-1.0, 1.0, n).astype(np.float32)
            episode = self._run_episode(env, policy, spend.episode_steps(), seed if first_reset else None)
            first_reset = False
            episodes.append(episode)
            spend.spend(episode.steps)
            stats["samples"], stats["episodes"] = spend.steps, spend.episodes
            stats["episode_costs"].append(episode.cost)
            stats["episode_kinds"].append("policy" if len(episodes) > cfg.n_random_episodes else "random")
            self._log.episode_return(-episode.cost, spend.steps)
        if cfg.final_search or self.theta is None:
            self._learn(episodes, step_cost, rng, torch_gen, stats)
        return stats

    def _run_episode(self, env: gym.Env, policy: Callable, max_steps: int, seed: Optional[int]) -> _Episode:
        b = self.binding
        obs, info = env.reset(seed=seed)
        observations, stiffness, cost = [np.asarray(obs, dtype=np.float64)], [], 0.0
        for _ in range(max_steps):
            action = np.asarray(policy(observations[-1], info), dtype=np.float32)
            obs, r, terminated, truncated, info = env.step(action)
            observations.append(np.asarray(obs, dtype=np.float64))
            stiffness.append(b.action_to_stiffness(action))
            cost -= float(r)
            if terminated or truncated:
                break
        pos, vel, f, goal = self._adapted_parts(np.stack(observations))
        return _Episode(e=pos - goal, v=vel, f=f[:-1], goal=goal, K=np.stack(stiffness), cost=cost)

    def _step_cost(self, base: Any) -> Callable[[Tensor, Tensor, Tensor], Tensor]:
        """Cost (P, S) of a rollout step from the task's pure reward on synthetic observations."""
        b = self.binding
        axes = list(b.axis_indices())
        pos_idx = [b.obs_layout["eef_pos"][0] + i for i in axes]
        vel_idx = [b.obs_layout["eef_vel"][0] + i for i in axes]
        reward_fn = base.reward_fn

        def step_cost(e: Tensor, v: Tensor, action: Tensor) -> Tensor:
            # Goal at the origin, so eef_pos = e; non-adapted axes sit on the goal at rest.
            next_obs = torch.zeros(e.shape[:-1] + (b.obs_dim,), dtype=e.dtype)
            next_obs[..., pos_idx] = e
            next_obs[..., vel_idx] = v
            return -reward_fn(next_obs, action, next_obs)

        return step_cost

    def _learn(self, episodes: List[_Episode], step_cost: Callable, rng: np.random.Generator,
               torch_gen: torch.Generator, stats: Dict[str, Any]) -> None:
        """Fit the GP on every recorded step, then search the policy on it."""
        cfg = self.config
        n = self.binding.action_dim
        X = np.concatenate([np.concatenate([ep.e[:-1], ep.v[:-1], ep.f, ep.K]
                                           + ([np.diff(ep.goal, axis=0)] if cfg.goal_input else []), 1)
                            for ep in episodes])
        Y = np.concatenate([np.concatenate([np.diff(ep.e + ep.goal, axis=0), np.diff(ep.v, axis=0)], 1)
                            for ep in episodes])
        t0 = time.perf_counter()
        self.gp = ExactGP(GPConfig(iterations=cfg.gp_iterations, max_points=cfg.gp_max_points,
                                   seed=int(rng.integers(2**31)))).fit(torch.as_tensor(X), torch.as_tensor(Y))
        stats["fit_seconds"].append(time.perf_counter() - t0)
        stats["gp_points"].append(int(self.gp.X_train.shape[0]))
        self._log.scalar("gp/neg_log_marginal_likelihood", self.gp.train_nll, len(X))
        if self.in_offset is None:
            self.in_offset = X[:, : 3 * n].mean(0)
            self.in_scale = np.where(X[:, : 3 * n].std(0) > 1e-9, X[:, : 3 * n].std(0), 1.0)

        replay = [ep for ep in episodes if ep.steps == max(e.steps for e in episodes)]
        T = replay[0].steps
        dtype = self.gp.dtype
        forces = torch.as_tensor(np.stack([ep.f for ep in replay]), dtype=dtype)
        goal_steps = torch.as_tensor(np.stack([np.diff(ep.goal, axis=0) for ep in replay]), dtype=dtype)
        starts = torch.as_tensor(np.stack([np.concatenate([ep.e[0], ep.v[0]]) for ep in replay]), dtype=dtype)
        k_range = tuple(torch.as_tensor(np.asarray(k), dtype=dtype)
                        for k in (self.binding.action_low, self.binding.action_high))
        offset, scale = torch.as_tensor(self.in_offset, dtype=dtype), torch.as_tensor(self.in_scale, dtype=dtype)

        def objective(thetas: np.ndarray) -> np.ndarray:
            pick = torch.randint(len(replay), (cfg.mc_samples,), generator=torch_gen)
            noise = torch.randn(T, cfg.mc_samples, 2 * n, generator=torch_gen, dtype=dtype)
            with torch.no_grad():
                costs = rollout_costs(torch.as_tensor(thetas, dtype=dtype), self.gp, starts[pick], forces[pick],
                                      goal_steps[pick], noise, offset, scale, k_range, step_cost, cfg.hidden,
                                      cfg.include_noise, cfg.goal_input)
            return costs.numpy()

        dim = policy_size(3 * n, cfg.hidden, n)
        x0 = self.theta if (cfg.warm_start and self.theta is not None) else np.zeros(dim)
        search = CMAES(CMAConfig(sigma0=cfg.cma_sigma0, popsize=cfg.cma_popsize, restarts=cfg.cma_restarts,
                                 max_iter=cfg.cma_max_iter, max_evals=cfg.search_evals,
                                 seed=int(rng.integers(2**31))))
        t0 = time.perf_counter()
        result = search.minimize(objective, x0)
        stats["search_seconds"].append(time.perf_counter() - t0)
        stats["search_evaluations"].append(result.evaluations)
        stats["search_generations"].append(result.generations)
        stats["predicted_costs"].append(result.f)
        self._log.scalar("policy/predicted_cost", result.f, len(X))
        self.theta = result.x.astype(np.float64)

    # -- persistence -------------------------------------------------------------------------
    def _arrays(self) -> Dict[str, np.ndarray]:
        if self.theta is None:
            raise RuntimeError("DEVILC has no policy to save: train it first")
        arrays = {"theta": self.theta, "in_offset": self.in_offset, "in_scale": self.in_scale}
        arrays.update({_GP_PREFIX + k: v for k, v in self.gp.state_dict().items()})
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        n = self.binding.action_dim
        gp_state = {k[len(_GP_PREFIX):]: v for k, v in arrays.items() if k.startswith(_GP_PREFIX)}
        own = {k: v for k, v in arrays.items() if not k.startswith(_GP_PREFIX)}
        self._expect_arrays(own, {"theta": (policy_size(3 * n, self.config.hidden, n),),
                                  "in_offset": (3 * n,), "in_scale": (3 * n,)})
        gp = ExactGP().load_state_dict(gp_state)
        inputs = (5 if self.config.goal_input else 4) * n
        if (gp.input_dim, gp.output_dim) != (inputs, 2 * n):
            raise ValueError(
                f"saved GP maps {gp.input_dim} inputs to {gp.output_dim} outputs, expected {inputs} -> {2 * n} "
                f"for {n} adapted DoFs"
            )
        if not (np.all(np.isfinite(own["theta"])) and np.all(own["in_scale"] > 0)):
            raise ValueError("saved policy weights are not finite or its input scales not positive")
        self.theta = np.asarray(own["theta"], dtype=np.float64)
        self.in_offset = np.asarray(own["in_offset"], dtype=np.float64)
        self.in_scale = np.asarray(own["in_scale"], dtype=np.float64)
        self.gp = gp
