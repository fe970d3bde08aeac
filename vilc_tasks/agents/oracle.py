"""``oracle``: a privileged stiffness schedule, optimised per evaluation episode in hindsight.

The other end of every score (SPEC 4): what a variable stiffness can win over the tuned
constant on a task. The oracle knows each evaluation episode in advance. Before the episode,
:meth:`OracleAgent.plan_episode` replays it from ``env.reset(seed=reset_seed)`` - the
episode's random draws included, since a vilc env is deterministic under its reset seed -
as many times as its budget allows, and optimises an open-loop stiffness schedule for it:
per adapted axis, the tuned constant scaled by a power of the external force of each step
(as the tuned constant's replay senses it, known before the step: no sensing delay) and
bent by a piecewise-linear curve through knots every ``knot_period`` s (:class:`_Schedule`).
It tries the quasi-static optimum K(t) = K_tuned sqrt(|f(t)| / rms f) first, then CMA-ES (the
``cma`` package) over the scale and exponent, then over every parameter. The tuned constant
is evaluated first, so the oracle's episode never costs more than the tuned constant's; the
episode the leaderboard records is one more replay, of the best schedule found.

Honest reading: this is a cheap, documented stand-in for full MPC on the true simulator. A
better optimiser can only find a lower cost, so the oracle's cost is an upper bound on the
best achievable cost, and the headroom it shows, 1 - C_oracle / C_tuned, a lower bound on
the task's true headroom; a learner may score above 1.

Privileged: it reads the env during evaluation (:attr:`Agent.privileged`) and is labelled so
in every report. An env that does not reproduce an episode from its reset seed raises.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent, EnvBinding, env_name
from vilc_tasks.agents.cmaes import CMAES
from vilc_tasks.agents.training_log import TrainingLog, check_log_folder, logs_training
from vilc_tasks.agents.tuned import TunedConfig, replay, search_constant, search_episodes

__all__ = ["OracleAgent", "OracleConfig"]

@dataclass
class OracleConfig:
    """Options of :class:`OracleAgent`.

    Attributes:
        knot_period: seconds between two knots of the schedule's piecewise-linear part (> 0).
        max_evals: episode replays per evaluation episode, the two replays of the tuned constant
            included (>= 2; CMA-ES runs where the budget leaves it a generation).
        sigma0: CMA-ES's initial step size, in units of log stiffness (> 0).
        tuned: options of the tuned-constant search that gives the starting point
            (:class:`~vilc_tasks.agents.tuned.TunedConfig`).
        tensorboard_log: folder of TensorBoard event files of ``train``: the return of every
            episode of the tuned search (``train/episode_return``, at the env steps so far);
            None (default): no logging. It changes no result.
    """

    knot_period: float = 1.0
    max_evals: int = 120
    sigma0: float = 0.2
    tuned: Mapping[str, Any] = field(default_factory=dict)
    tensorboard_log: Optional[str] = None

    def __post_init__(self) -> None:
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        if not (isinstance(self.knot_period, (int, float)) and math.isfinite(self.knot_period)
                and self.knot_period > 0):
            raise ValueError(f"knot_period must be a positive number of seconds, got {self.knot_period!r}")
        if isinstance(self.max_evals, bool) or not isinstance(self.max_evals, int) or self.max_evals < 2:
            raise ValueError(f"max_evals must be an int >= 2 (episode replays per evaluation episode), "
                             f"got {self.max_evals!r}")
        if not (isinstance(self.sigma0, (int, float)) and math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"sigma0 must be a positive step size (normalised action units), got {self.sigma0!r}")
        if not isinstance(self.tuned, Mapping):
            raise ValueError(f"tuned must be a mapping of TunedConfig options, got {self.tuned!r}")
        self.tuned = dict(self.tuned)
        TunedConfig(**self.tuned)  # a bad search option fails here, naming itself


class OracleAgent(Agent):
    """A schedule optimised in hindsight for each evaluation episode; privileged. See the module doc."""

    name: ClassVar[str] = "oracle"
    Config: ClassVar[type] = OracleConfig
    privileged: ClassVar[bool] = True

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._tuned_action: Optional[np.ndarray] = None
        self._schedule: Optional[np.ndarray] = None
        self._step = 0
        self._fresh = False  # a schedule planned for the coming episode
        self._log = TrainingLog()  # the TensorBoard log of a running train (logs_training)

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        if binding.action_kind != "stiffness":
            return f"it schedules stiffness, but the task's action sets {binding.action_kind}"
        other = binding.non_translational_dofs()
        if other:
            return f"it schedules translational stiffness only, but the task adapts {list(other)}"
        return None

    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Search the tuned constant (the schedule's starting point) on training episodes."""
        binding = self._bind(env)
        stiffness, stats = search_constant(env, binding, TunedConfig(**self.config.tuned), seed, self._log)
        self._tuned_action = binding.stiffness_to_action(stiffness).astype(np.float64)
        return stats

    def simulated_episodes(self, action_dim: int) -> Tuple[int, int]:
        """The tuned search's training episodes; ``max_evals`` replays per evaluation episode."""
        return search_episodes(TunedConfig(**self.config.tuned), action_dim), self.config.max_evals

    def _require_start(self) -> np.ndarray:
        self._require_binding()
        if self._tuned_action is None:
            raise RuntimeError("agent 'oracle' has no starting constant: call train(env, budget, seed) first")
        return self._tuned_action

    def plan_episode(self, env: gym.Env, reset_seed: int) -> Dict[str, Any]:
        """Optimise the schedule of the episode ``env.reset(seed=reset_seed)`` will play.

        Returns:
            ``tuned_return`` and ``planned_return`` (the episode's return under the tuned
            constant and under the schedule found), ``evaluations`` (replays), ``knots`` and
            ``mean_stiffness`` (N/m per axis over the schedule).

        Raises:
            ValueError: if ``env`` does not reproduce the episode from its reset seed (two
                replays of the same schedule differ), or differs from the bound env.
        """
        start = self._require_start()
        binding = self.binding
        diffs = binding.differences(EnvBinding.from_env(env))
        if diffs:
            raise ValueError(f"agent 'oracle' was trained on other dimensions than {env_name(env)}: "
                             + "; ".join(diffs))
        constant = start.astype(np.float32)
        base_return, forces, rewards = replay(env, reset_seed, lambda _t, _obs: constant)
        again, _, rewards_again = replay(env, reset_seed, lambda _t, _obs: constant)
        if rewards_again != rewards:
            raise ValueError(
                f"agent 'oracle' needs an env that reproduces an episode from its reset seed, but two replays of "
                f"{env_name(env)} from seed {reset_seed} differ (returns {base_return} and {again}): it has no "
                f"deterministic state to restore, so no episode can be optimised in hindsight")
        schedule = _Schedule(binding, start, forces, self.config.knot_period)
        best = {"cost": -base_return, "z": schedule.zero(), "evals": 2}
        budget = self.config.max_evals

        def cost(z: np.ndarray) -> float:
            actions = schedule(z).astype(np.float32)
            ret, _, _ = replay(env, reset_seed, lambda t, _obs: actions[min(t, schedule.steps - 1)],
                               max_steps=schedule.steps)
            best["evals"] += 1
            if -ret < best["cost"]:
                best.update(cost=-ret, z=np.array(z))
            return -ret

        # the quasi-static schedule K(t) = K_tuned sqrt(|f(t)| / rms f) first, if the budget allows
        if best["evals"] < budget:
            cost(schedule.quasi_static())
        # then CMA-ES: over the schedule's shape (scale, exponent) alone, then with the knots too
        for dims, share in ((schedule.shape_dims, 0.4), (schedule.dims, 1.0)):
            room = int((budget - best["evals"]) * share)
            self._cma(cost, best["z"], dims, room, reset_seed)
        self._schedule = schedule(best["z"]).astype(np.float32)
        self._fresh = True
        return {
            "tuned_return": base_return,
            "planned_return": float(-best["cost"]),
            "evaluations": best["evals"],
            "knots": schedule.knots,
            "mean_stiffness": binding.action_to_stiffness(self._schedule).mean(axis=0).tolist(),
        }

    def _cma(self, cost: Any, z0: np.ndarray, dims: np.ndarray, room: int, seed: int) -> None:
        """CMA-ES over the entries ``dims`` of the schedule's parameters from ``z0``, in at most
        ``room`` replays (none if it leaves no whole generation)."""
        popsize = 4 + int(3 * math.log(max(len(dims), 2)))  # cma's default
        # a generation may overshoot CMA-ES's budget by popsize - 1, and its final mean costs one more
        room -= popsize
        if room < 1:
            return

        def objective(X: np.ndarray) -> np.ndarray:
            out = np.empty(len(X))
            for j, x in enumerate(X):
                z = z0.copy()
                z[dims] = x
                out[j] = cost(z)
            return out

        cma = CMAES(sigma0=self.config.sigma0, popsize=popsize, restarts=0, noise_handling=False, final_evals=1,
                    max_evals=room, seed=int(seed) % (2**31))
        cma.minimize(objective, z0[dims])

    def reset(self) -> None:
        """Start of an episode: the planned schedule's clock returns to step 0; an episode that
        was not planned (no :meth:`plan_episode` since the last reset) plays the tuned constant."""
        self._step = 0
        if not self._fresh:
            self._schedule = None
        self._fresh = False

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """The planned action of this step (the tuned constant where no episode was planned)."""
        self._check_obs(obs)
        start = self._require_start()
        if self._schedule is None:
            action = start.astype(np.float32)
        else:
            action = self._schedule[min(self._step, len(self._schedule) - 1)]
        self._step += 1
        return action.copy()

    def _arrays(self) -> Dict[str, np.ndarray]:
        return {"tuned_action": self._require_start()}

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        self._tuned_action = self._saved_action(arrays, "tuned_action", np.float64)


class _Schedule:
    """The oracle's schedule family over one episode: per adapted axis a, in log stiffness,

        log K_a(t) = log K_tuned,a + s_a + p_a log((|f_a(t)| + eps_a) / rms_a) + b_a(t),

    clipped to [K_min, K_max]: s_a a scale, p_a an exponent on the hindsight force (0 = the
    constant, 1/2 = the quasi-static optimum of Q (f/K)^2 + R K^2), b_a piecewise linear through
    knots every ``knot_period`` s. Parameters z = (s, p, knots of every axis); z = 0 is the tuned
    constant.
    """

    def __init__(self, binding: EnvBinding, start: np.ndarray, forces: np.ndarray, knot_period: float) -> None:
        self.binding = binding
        self.steps = len(forces)
        self.n = binding.action_dim
        self.log_k0 = np.log(binding.action_to_stiffness(start))
        self.log_min, self.log_max = np.log(binding.action_low), np.log(binding.action_high)
        f = np.abs(forces[:, list(binding.axis_indices())])  # (T, n), N
        rms = np.sqrt(np.mean(f**2, axis=0)) + 1e-6
        self.log_force = np.log((f + 0.05 * rms) / rms)
        self.knots = max(2, int(math.ceil(self.steps * binding.control_dt / knot_period)) + 1)
        self.t_knots = np.arange(self.knots) * knot_period
        self.t_steps = np.arange(self.steps) * binding.control_dt
        self.dims = np.arange(self.n * (2 + self.knots))
        self.shape_dims = np.arange(2 * self.n)

    def zero(self) -> np.ndarray:
        return np.zeros(len(self.dims))

    def quasi_static(self) -> np.ndarray:
        z = self.zero()
        z[self.n:2 * self.n] = 0.5
        return z

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Normalised actions (T, n) of parameters ``z``."""
        scale, power = z[:self.n], z[self.n:2 * self.n]
        knots = z[2 * self.n:].reshape(self.n, self.knots)
        bend = np.stack([np.interp(self.t_steps, self.t_knots, knots[a]) for a in range(self.n)], axis=1)
        log_k = self.log_k0 + scale + power * self.log_force + bend
        k = np.exp(np.clip(log_k, self.log_min, self.log_max))
        return np.clip(self.binding.stiffness_to_action(k), -1.0, 1.0)
