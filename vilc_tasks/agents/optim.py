"""Cross-entropy method (CEM) over action sequences, for model-predictive control.

Each iteration samples a population of action sequences from a diagonal
Gaussian, scores the whole population with ONE call of the objective, and
moves the Gaussian towards the elites with smoothing (thesis ch. 11:
new = alpha * old + (1 - alpha) * elite statistic, alpha = 0.1). Samples are
clipped to the action bounds, so bound-optimal plans are reachable exactly.
Between MPC steps the plan is shifted by one step (warm start).

:class:`ICEM` is the improved CEM of Pinneri et al. (2020, "Sample-efficient cross-entropy
method for real-time planning"): samples with coloured noise (power spectrum 1/f^beta along
the horizon, so sequences vary smoothly), a population that shrinks from iteration to
iteration, a share of the elites kept into the next iteration and, shifted, into the next MPC
step, the mean itself evaluated in the last iteration, and the best sequence found executed.
It reaches CEM's plans with fewer evaluations of the objective (``benchmarks/icem.py``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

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
        #: action sequences evaluated by the objective since construction (each costs the
        #: objective's model rollouts: the planner's work)
        self.evaluations = 0
        #: the objective of the best sequence of the last :meth:`plan` (CEM: of its last
        #: iteration; iCEM: of all its iterations, the sequence it returns); NaN before any
        self.last_best_value = math.nan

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
        self.evaluations += it * cfg.population
        return mean, {"iterations": it, "best_value": best_value, "evaluations": it * cfg.population}

    def plan(self, objective: Objective) -> torch.Tensor:
        """MPC step: optimise warm-started from the previous plan shifted by one step; return the plan (H, n).

        The shifted plan repeats its last action at the end.
        """
        init = None
        if self._plan is not None:
            init = torch.cat([self._plan[1:], self._plan[-1:]], dim=0)
        self._plan, info = self.optimize(objective, init)
        self.last_best_value = info["best_value"]
        return self._plan


@dataclass
class ICEMConfig(CEMConfig):
    """Options of :class:`ICEM` (those of :class:`CEMConfig`, ``population`` being the first
    iteration's).

    Attributes:
        noise_beta: exponent beta of the samples' power spectrum 1/f^beta along the horizon
            (0: white noise, CEM's).
        population_decay: gamma >= 1: iteration i (from 0) samples
            max(population / gamma^i, 2 elites) sequences.
        keep_elites: share of the elites carried into the next iteration and, shifted by one
            step, into the first iteration of the next MPC step.
    """

    population: int = 100
    elites: int = 10
    iterations: int = 4
    noise_beta: float = 2.0
    population_decay: float = 1.25
    keep_elites: float = 0.3

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.noise_beta) and self.noise_beta >= 0):
            raise ValueError(f"iCEM needs noise_beta >= 0, got {self.noise_beta}")
        if not (math.isfinite(self.population_decay) and self.population_decay >= 1.0):
            raise ValueError(f"iCEM needs population_decay >= 1, got {self.population_decay}")
        if not 0.0 <= self.keep_elites <= 1.0:
            raise ValueError(f"iCEM needs keep_elites in [0, 1], got {self.keep_elites}")
        if 2 * self.elites > self.population:
            raise ValueError(f"iCEM needs population >= 2 elites (its smallest population), got "
                             f"population={self.population}, elites={self.elites}")

    def kept(self) -> int:
        """Elites carried into the next iteration and the next MPC step."""
        return int(round(self.keep_elites * self.elites))

    def populations(self) -> List[int]:
        """Sequences sampled at each iteration (the kept elites and the mean come on top)."""
        return [max(int(round(self.population / self.population_decay**i)), 2 * self.elites)
                for i in range(self.iterations)]


def colored_noise(shape: Tuple[int, int, int], beta: float, generator: torch.Generator) -> torch.Tensor:
    """Gaussian samples (pop, H, n), each sequence's power spectrum along H proportional to
    1/f^beta (beta = 0: white), scaled to unit variance per entry.

    Built in the frequency domain: independent complex Gaussians at the real FFT's frequencies
    f = k / H with amplitude f^(-beta / 2) (the zero frequency takes the lowest non-zero one's),
    real at f = 0 and, for even H, at the Nyquist frequency, transformed back by the inverse
    real FFT. Each entry then has variance (a_0^2 + 4 sum_{0 < k < H/2} a_k^2 + a_{H/2}^2) / H^2
    (the last term for even H only), which the scaling removes."""
    pop, H, n = shape
    if beta == 0 or H == 1:
        return torch.randn(shape, generator=generator)
    freqs = torch.fft.rfftfreq(H, dtype=torch.float64)
    freqs[0] = freqs[1]
    amp = freqs ** (-beta / 2.0)
    real_only = torch.zeros(freqs.shape[0], dtype=torch.bool)
    real_only[0] = True
    if H % 2 == 0:
        real_only[-1] = True
    amp_imag = torch.where(real_only, 0.0, amp)
    real = torch.randn((pop, n, freqs.shape[0]), generator=generator, dtype=torch.float64) * amp
    imag = torch.randn((pop, n, freqs.shape[0]), generator=generator, dtype=torch.float64) * amp_imag
    series = torch.fft.irfft(torch.complex(real, imag), n=H, dim=-1)
    var = float(torch.where(real_only, amp**2, 4.0 * amp**2).sum()) / H**2
    return (series / math.sqrt(var)).transpose(1, 2).to(torch.float32).contiguous()


class ICEM(CEM):
    """iCEM (see the module docstring) maximising an objective over action sequences (H, n) in
    a box; arguments as :class:`CEM`, with an :class:`ICEMConfig`. :meth:`optimize` returns the
    best sequence evaluated (the executed plan) and, in ``info``, the final mean and the
    objective's evaluations."""

    config: ICEMConfig

    def __init__(self, config: ICEMConfig, *args, **kwargs) -> None:
        if not isinstance(config, ICEMConfig):
            raise TypeError(f"ICEM needs an ICEMConfig, got {type(config).__name__}")
        super().__init__(config, *args, **kwargs)
        self._kept: Optional[torch.Tensor] = None

    def reset(self) -> None:
        super().reset()
        self._kept = None

    def optimize(self, objective: Objective, init_mean: Optional[torch.Tensor] = None,
                 kept: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Maximise ``objective`` from ``init_mean`` (default: the centre) with the elites
        ``kept`` (k, H, n) of a previous optimisation added to the first iteration; returns
        (best sequence (H, n), info with "iterations", "best_value", "mean", "elites" (the
        last iteration's, best first) and "evaluations")."""
        cfg = self.config
        width = self.upper - self.lower
        mean = self._center() if init_mean is None else init_mean.clone().float()
        std = (cfg.init_std * width).expand(self.horizon, self.action_dim).clone()
        best_value, best, evaluations = -math.inf, mean.clone(), 0
        n_keep = cfg.kept()
        elites = torch.empty((0, self.horizon, self.action_dim))
        sizes = cfg.populations()
        for it, size in enumerate(sizes):
            noise = colored_noise((size, self.horizon, self.action_dim), cfg.noise_beta, self.generator)
            parts = [mean + std * noise]
            if it == 0 and kept is not None:
                parts.append(kept)
            elif it > 0 and n_keep:
                parts.append(elites[:n_keep])
            if it == len(sizes) - 1:
                parts.append(mean.unsqueeze(0))
            samples = torch.maximum(torch.minimum(torch.cat(parts), self.upper), self.lower)
            values = objective(samples)
            if values.shape != (samples.shape[0],):
                raise ValueError(f"iCEM objective must return shape ({samples.shape[0]},), got {tuple(values.shape)}")
            evaluations += samples.shape[0]
            values = torch.nan_to_num(values, nan=-math.inf)
            top = torch.topk(values, min(cfg.elites, samples.shape[0])).indices
            elites = samples[top]
            if float(values[top[0]]) > best_value:
                best_value, best = float(values[top[0]]), elites[0].clone()
            mean = cfg.alpha * mean + (1 - cfg.alpha) * elites.mean(0)
            std = cfg.alpha * std + (1 - cfg.alpha) * elites.std(0, unbiased=False)
            if cfg.min_std > 0 and torch.all(std < cfg.min_std * width):
                break
        self.evaluations += evaluations
        return best, {"iterations": it + 1, "best_value": best_value, "mean": mean, "elites": elites,
                      "evaluations": evaluations}

    def plan(self, objective: Objective) -> torch.Tensor:
        """MPC step: optimise from the previous step's mean shifted by one step, with its kept
        elites shifted alike (each repeats its last action); return the best sequence (H, n)."""
        init = kept = None
        if self._plan is not None:
            init = torch.cat([self._plan[1:], self._plan[-1:]], dim=0)
            if self._kept is not None and self._kept.shape[0]:
                kept = torch.cat([self._kept[:, 1:], self._kept[:, -1:]], dim=1)
        best, info = self.optimize(objective, init, kept)
        self._plan, self._kept = info["mean"], info["elites"][:self.config.kept()]
        self.last_best_value = info["best_value"]
        return best
