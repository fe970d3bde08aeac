"""``tuned``: the best constant stiffness of a task, found by a search on training episodes.

The reference every leaderboard score is measured against (SPEC 4, "What every score is
measured against"): a variable-stiffness learner earns its keep only by beating the
constant that a user would tune once. The search runs the task itself, on reset seeds
:func:`search_seeds` that lie apart from every evaluation seed of the leaderboard, and
minimises the mean episode cost (= -return) over ``search_episodes`` episodes:

1. a grid of ``grid`` stiffnesses, log-spaced over [k_low, k_high] (N/m), the same on
   every adapted axis;
2. a golden-section refinement in log K between the best grid point's neighbours
   (``refine`` evaluations);
3. with several adapted axes and ``per_axis``, a golden-section search on each axis in
   turn (``refine_axis`` evaluations each) around the common value: a constant *per
   adapted axis*.

Every candidate and its cost go into the training statistics (``search``), so the record
shows how the constant was chosen. Under a quasi-static push f, cost Q (f/K)^2 + R K^2 is
smallest at K* = (Q f^2 / R)^(1/4); ``tests/unit/test_tuned_oracle.py`` checks that the
search lands there on the impedance toy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Dict, List, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent, EnvBinding
from vilc_tasks.agents.baselines import FixedStiffnessAgent
from vilc_tasks.agents.training_log import TrainingLog, check_log_folder, logs_training

__all__ = ["TunedConfig", "TunedStiffnessAgent", "replay", "search_constant", "search_episodes", "search_seeds"]

#: the search's reset seeds start here: evaluation seeds are ``eval_seed_offset + 1000 s + i``
#: (1 000 000 to 1 999 999 with the leaderboard's default offset), training seeds of the
#: learners are below 1 000 000
SEARCH_SEED_BASE = 3_000_000
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def search_seeds(seed: int, episodes: int) -> Tuple[int, ...]:
    """Reset seeds of the tuning episodes of training seed ``seed``."""
    return tuple(SEARCH_SEED_BASE + 1000 * int(seed) + i for i in range(episodes))


def replay(env: gym.Env, reset_seed: int, action_at: Callable[[int, np.ndarray], np.ndarray],
           max_steps: int = 10_000) -> Tuple[float, np.ndarray, List[float]]:
    """One episode from ``env.reset(seed=reset_seed)`` with the action ``action_at(step, obs)``.

    Returns:
        The return, the sensed external force of every step (T, 3) in N (``info["f_ext"]``
        after the step: the force that acted during it; zeros where the env gives none), and
        the per-step rewards.
    """
    obs, _ = env.reset(seed=int(reset_seed))
    rewards: List[float] = []
    forces: List[np.ndarray] = []
    done = False
    while not done and len(rewards) < max_steps:
        obs, reward, terminated, truncated, info = env.step(action_at(len(rewards), obs))
        rewards.append(float(reward))
        forces.append(np.asarray(info.get("f_ext", np.zeros(3)), dtype=float).reshape(-1)[:3])
        done = terminated or truncated
    return float(np.sum(rewards)), np.asarray(forces).reshape(-1, 3), rewards


@dataclass
class TunedConfig:
    """Options of :class:`TunedStiffnessAgent` (and the starting point of ``oracle``).

    Attributes:
        k_range: (low, high) search range in N/m; ``None`` = the task's [K_min, K_max]. Must
            lie inside the task's range, with low < high.
        grid: log-spaced grid points over the range (>= 3).
        refine: golden-section evaluations after the grid (>= 0).
        per_axis: with several adapted axes, refine each axis' constant in turn.
        refine_axis: golden-section evaluations per axis (>= 0).
        search_episodes: training episodes per candidate (>= 1); their reset seeds are
            :func:`search_seeds`, apart from every evaluation seed.
        tensorboard_log: folder of TensorBoard event files of ``train``: the return of every
            search episode (``train/episode_return``, at the env steps so far); None (default):
            no logging. It changes no result (``oracle`` takes its own).
    """

    k_range: Optional[Tuple[float, float]] = None
    grid: int = 7
    refine: int = 6
    per_axis: bool = True
    refine_axis: int = 3
    search_episodes: int = 2
    tensorboard_log: Optional[str] = None

    def __post_init__(self) -> None:
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        if self.k_range is not None:
            try:
                low, high = (float(k) for k in self.k_range)
            except (TypeError, ValueError):
                raise ValueError(f"k_range must be None or a pair (low, high) in N/m, got {self.k_range!r}") from None
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
                raise ValueError(f"k_range must satisfy 0 < low < high (N/m), got {self.k_range!r}: an empty or "
                                 f"inverted search range")
            self.k_range = (low, high)
        for name, minimum in (("grid", 3), ("refine", 0), ("refine_axis", 0), ("search_episodes", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
        if not isinstance(self.per_axis, bool):
            raise ValueError(f"per_axis must be True or False, got {self.per_axis!r}")


def search_episodes(config: TunedConfig, action_dim: int) -> int:
    """Training episodes the search runs at most on a task of ``action_dim`` adapted axes."""
    per_axis = config.refine_axis * action_dim if action_dim > 1 and config.per_axis else 0
    return (config.grid + config.refine + per_axis) * config.search_episodes


def _search_range(config: TunedConfig, binding: EnvBinding) -> Tuple[np.ndarray, np.ndarray]:
    k_min, k_max = np.asarray(binding.action_low, dtype=float), np.asarray(binding.action_high, dtype=float)
    if config.k_range is None:
        return k_min, k_max
    low, high = config.k_range
    if np.any(low < k_min - 1e-9) or np.any(high > k_max + 1e-9):
        raise ValueError(f"k_range {config.k_range} N/m lies outside the task's range "
                         f"[{k_min.tolist()}, {k_max.tolist()}] N/m")
    return np.full_like(k_min, low), np.full_like(k_max, high)


def _golden(cost: Callable[[float], float], a: float, b: float, evaluations: int) -> None:
    """Golden-section search of ``cost`` over [a, b] (log K) with ``evaluations`` calls (results cached by ``cost``)."""
    if evaluations <= 0:
        return
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = cost(c), cost(d) if evaluations > 1 else math.inf
    for _ in range(evaluations - 2):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = cost(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = cost(d)


def search_constant(env: gym.Env, binding: EnvBinding, config: TunedConfig, seed: int,
                    log: Optional[TrainingLog] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
    """The constant stiffness (n,) in N/m of lowest mean training-episode cost, and the search's log;
    ``log`` (if given) takes the return of every episode played.

    Returns:
        ``(stiffness, stats)`` with stats ``samples`` (env steps run), ``search`` (every
        candidate: stiffness in N/m and mean cost), ``search_seeds``, ``stiffness`` (the chosen
        constant, N/m) and ``cost`` (its mean episode cost on them).
    """
    low, high = _search_range(config, binding)
    seeds = search_seeds(seed, config.search_episodes)
    n = binding.action_dim
    log_low, log_high = np.log(low), np.log(high)
    tried: Dict[Tuple[float, ...], float] = {}
    steps = 0

    def cost_of(k: np.ndarray) -> float:
        nonlocal steps
        k = np.clip(np.asarray(k, dtype=float), low, high)
        key = tuple(round(float(v), 6) for v in k)
        if key not in tried:
            action = binding.stiffness_to_action(k).astype(np.float32)
            costs = []
            for s in seeds:
                ret, forces, _ = replay(env, s, lambda _t, _obs: action)
                costs.append(-ret)
                steps += len(forces)
                if log is not None:
                    log.episode_return(ret, steps)
            tried[key] = float(np.mean(costs))
        return tried[key]

    def best() -> np.ndarray:
        return np.asarray(min(tried, key=tried.__getitem__), dtype=float)

    # 1. common grid (in log K, as a fraction u in [0, 1] of each axis' log range)
    def common(u: float) -> float:
        return cost_of(np.exp(log_low + u * (log_high - log_low)))

    grid = np.linspace(0.0, 1.0, config.grid)
    grid_costs = [common(u) for u in grid]
    i = int(np.argmin(grid_costs))
    # 2. golden section between the best grid point's neighbours
    _golden(common, grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)], config.refine)
    # 3. each axis in turn around the best common constant, within one grid step either side
    if n > 1 and config.per_axis and config.refine_axis > 0:
        step = 1.0 / (config.grid - 1)
        for axis in range(n):
            centre = best()

            def on_axis(u: float, axis: int = axis, centre: np.ndarray = centre) -> float:
                k = centre.copy()
                k[axis] = math.exp(log_low[axis] + u * (log_high[axis] - log_low[axis]))
                return cost_of(k)

            u0 = (math.log(centre[axis]) - log_low[axis]) / (log_high[axis] - log_low[axis])
            _golden(on_axis, max(u0 - step, 0.0), min(u0 + step, 1.0), config.refine_axis)
    chosen = best()
    stats = {
        "samples": steps,
        "search": [{"stiffness": list(k), "cost": c} for k, c in tried.items()],
        "search_seeds": list(seeds),
        "stiffness": chosen.tolist(),
        "cost": tried[tuple(round(float(v), 6) for v in chosen)],
    }
    return chosen, stats


class TunedStiffnessAgent(FixedStiffnessAgent):
    """The constant stiffness per adapted axis of lowest cost on training episodes; see the module doc.

    ``train(env, budget, seed)`` runs the search (its size is the config's: the budget caps
    it, 0 = no cap) and then acts like ``fixed`` at the chosen stiffness, which it saves.
    """

    name: ClassVar[str] = "tuned"
    Config: ClassVar[type] = TunedConfig
    learns: ClassVar[bool] = True  # the search plays training episodes

    def __init__(self, config: Any = None, **options: Any) -> None:
        # FixedStiffnessAgent's constructor reads a ``stiffness`` option; the search replaces it
        Agent.__init__(self, config, **options)
        self._action: Optional[np.ndarray] = None
        self._stiffness: Optional[np.ndarray] = None
        self._log = TrainingLog()  # the TensorBoard log of a running train (logs_training)

    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Search the constant on training episodes of ``env`` (seeds :func:`search_seeds` of ``seed``)."""
        binding = self._bind(env)
        stiffness, stats = search_constant(env, binding, self.config, seed, self._log)
        if budget and stats["samples"] > budget:
            raise ValueError(f"agent 'tuned': the search needs {stats['samples']} env steps, more than the budget "
                             f"{budget}: lower grid, refine, refine_axis or search_episodes, or give budget 0")
        self._set_stiffness(stiffness)
        return stats

    def _on_bind(self, env: gym.Env, binding: EnvBinding) -> None:  # train sets the stiffness itself
        pass

    def simulated_episodes(self, action_dim: int) -> Tuple[int, int]:
        """The search's training episodes; none per evaluation episode."""
        return search_episodes(self.config, action_dim), 0
