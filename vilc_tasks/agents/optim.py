"""Cross-entropy method (CEM) over action sequences, for model-predictive control.

Each iteration samples a population of action sequences from a diagonal
Gaussian, scores the whole population with ONE call of the objective, and
moves the Gaussian towards the elites with smoothing (thesis ch. 11:
new = alpha * old + (1 - alpha) * elite statistic, alpha = 0.1). Samples are
clipped to the action bounds, so bound-optimal plans are reachable exactly.
Between MPC steps the plan is shifted by one step (warm start).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Tuple

import torch

Objective = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class CEMConfig:
    """Options of :class:`CEM`.

    Attributes:
        population: action sequences sampled per iteration.
        elites: best sequences that define the next Gaussian.
        iterations: iterations per optimisation.
        alpha: smoothing: new = alpha * old + (1 - alpha) * elite statistic.
        init_std: initial standard deviation, as a fraction of the bound width.
        min_std: stop early once every standard deviation is below this
            fraction of the bound width (0 never stops early).
    """

    population: int = 200
    elites: int = 40
    iterations: int = 10
    alpha: float = 0.1
    init_std: float = 0.25
    min_std: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.elites <= self.population and self.iterations >= 1):
            raise ValueError(
                f"CEM needs 0 < elites <= population and iterations >= 1, got elites={self.elites}, "
                f"population={self.population}, iterations={self.iterations}"
            )
        if not (0.0 <= self.alpha < 1.0 and self.init_std > 0 and self.min_std >= 0):
            raise ValueError(f"CEM needs 0 <= alpha < 1, init_std > 0, min_std >= 0; got {self}")


class CEM:
    """CEM maximising an objective over action sequences (H, n) in a box.

    Args:
        config: CEM options.
        horizon: plan length H (steps).
        action_dim: action size n.
        lower, upper: action bounds (scalars or (n,)).
        seed: seed of the sampling.
    """

    def __init__(
        self,
        config: CEMConfig,
        horizon: int,
        action_dim: int,
        lower: float | torch.Tensor = -1.0,
        upper: float | torch.Tensor = 1.0,
        seed: int = 0,
    ) -> None:
        if horizon < 1 or action_dim < 1:
            raise ValueError(f"CEM needs horizon >= 1 and action_dim >= 1, got {horizon}, {action_dim}")
        self.config = config
        self.horizon, self.action_dim = int(horizon), int(action_dim)
        self.lower = torch.as_tensor(lower, dtype=torch.float32).expand(action_dim).clone()
        self.upper = torch.as_tensor(upper, dtype=torch.float32).expand(action_dim).clone()
        if not torch.all(self.upper > self.lower):
            raise ValueError(f"CEM bounds need upper > lower, got {self.lower.tolist()}, {self.upper.tolist()}")
        self.generator = torch.Generator().manual_seed(int(seed))
        self._plan: Optional[torch.Tensor] = None

    def reset(self) -> None:
        """Forget the previous plan (start of an episode)."""
        self._plan = None

    def _center(self) -> torch.Tensor:
        return (0.5 * (self.lower + self.upper)).expand(self.horizon, self.action_dim).clone()

    def optimize(self, objective: Objective, init_mean: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Maximise ``objective`` and return the final elite mean (H, n).

        Args:
            objective: maps a population (pop, H, n) to values (pop,), higher is better.
            init_mean: initial mean (H, n); default the centre of the bounds.

        Returns:
            (plan, info) with info["iterations"] run and info["best_value"] of the last iteration.
        """
        cfg = self.config
        width = self.upper - self.lower
        mean = self._center() if init_mean is None else init_mean.clone().float()
        std = (cfg.init_std * width).expand(self.horizon, self.action_dim).clone()
        best_value, it = -math.inf, 0
        for it in range(1, cfg.iterations + 1):
            noise = torch.randn((cfg.population, self.horizon, self.action_dim), generator=self.generator)
            samples = torch.maximum(torch.minimum(mean + std * noise, self.upper), self.lower)
            values = objective(samples)
            if values.shape != (cfg.population,):
                raise ValueError(f"CEM objective must return shape ({cfg.population},), got {tuple(values.shape)}")
            values = torch.nan_to_num(values, nan=-math.inf)
            top = torch.topk(values, cfg.elites).indices
            elites = samples[top]
            best_value = float(values[top[0]])
            mean = cfg.alpha * mean + (1 - cfg.alpha) * elites.mean(0)
            std = cfg.alpha * std + (1 - cfg.alpha) * elites.std(0, unbiased=False)
            if cfg.min_std > 0 and torch.all(std < cfg.min_std * width):
                break
        return mean, {"iterations": it, "best_value": best_value}

    def plan(self, objective: Objective) -> torch.Tensor:
        """MPC step: optimise warm-started from the previous plan shifted by one step; return the plan (H, n).

        The shifted plan repeats its last action at the end.
        """
        init = None
        if self._plan is not None:
            init = torch.cat([self._plan[1:], self._plan[-1:]], dim=0)
        self._plan, _ = self.optimize(objective, init)
        return self._plan
