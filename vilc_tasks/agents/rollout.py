"""Model rollouts for MPC: particles with TS-inf trajectory sampling, scored by a pure reward.

A :class:`ModelDynamics` says how a PENN acts on the env's flat observation:
``featurize(obs, action)`` builds the model input and the model predicts the
change of the observation entries ``dynamic_index``; every other entry (for
the vilc tasks f_ext and goal_pos) is held at its current value over the
horizon. A model of known analytic dynamics can stand in for the PENN
(:class:`AnalyticDynamics`).

TS-inf (Chua et al. 2018): P particles per action sequence, each keeping one
ensemble member for the whole horizon; tensors are laid out (E, N, ...) with
member e's particles of every sequence in row block e, so each member runs one
matmul chain per step over the whole population. Deterministic dynamics
(member means, no aleatoric noise) give each member's particles of a sequence
the same trajectory, so they run one particle per member and sequence.

:class:`TrainingBudget` counts a training budget in env steps or in whole episodes
(the episode-based agents' option ``budget_unit``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Protocol

import numpy as np
import torch

from vilc_tasks.agents.base import BUDGET_UNITS
from vilc_tasks.agents.penn import PENN

Tensor = torch.Tensor
RewardFn = Callable[[Tensor, Tensor, Tensor], Tensor]

#: longest episode an episode-counted budget runs (env steps): a guard against an env whose
#: episodes never end
MAX_EPISODE_STEPS = 100_000


def check_budget_unit(unit: Any) -> str:
    """``unit`` if it is one of :data:`BUDGET_UNITS`; else ValueError naming the valid ones."""
    if unit not in BUDGET_UNITS:
        raise ValueError(f"budget_unit must be one of {list(BUDGET_UNITS)}, got {unit!r}")
    return unit


@dataclass
class TrainingBudget:
    """A training budget of ``total`` env steps or episodes, and what has been spent of it.

    With ``unit="steps"`` the last episode is cut where the steps run out; with
    ``unit="episodes"`` exactly ``total`` whole episodes run, whatever their length.

    Raises:
        ValueError: for an unknown unit or a ``total`` that is not an int >= ``minimum``.
    """

    total: int
    unit: str = "steps"
    minimum: int = 1
    steps: int = field(default=0, init=False)
    episodes: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        check_budget_unit(self.unit)
        if isinstance(self.total, bool) or not isinstance(self.total, (int, np.integer)) or self.total < self.minimum:
            what = "env steps" if self.unit == "steps" else "episodes"
            size = {0: "non-negative", 1: "positive"}.get(self.minimum, f">= {self.minimum}")
            raise ValueError(f"budget must be a {size} whole number of {what} "
                             f"(budget_unit={self.unit!r}), got {self.total!r}")
        self.total = int(self.total)

    @property
    def left(self) -> bool:
        """Whether another episode may start."""
        spent = self.steps if self.unit == "steps" else self.episodes
        return spent < self.total

    def episode_steps(self) -> int:
        """Most env steps the next episode may take."""
        return self.total - self.steps if self.unit == "steps" else MAX_EPISODE_STEPS

    def spend(self, steps: int) -> None:
        """Record an episode of ``steps`` env steps."""
        self.steps += int(steps)
        self.episodes += 1


class Dynamics(Protocol):
    """What :func:`rollout_objective` needs from a model."""

    ensemble_size: int
    stochastic: bool

    def next_obs(
        self, obs: Tensor, action: Tensor, generator: Optional[torch.Generator], with_disagreement: bool
    ) -> tuple[Tensor, Optional[Tensor]]:
        """Next observations (E, N, D) for obs (E, N, D) and actions (E, N, n), and, if asked, the
        disagreement rho (E, N) of eq. 11.1 at (obs, action)."""


def ensemble_disagreement(member_means: Tensor) -> Tensor:
    """Disagreement rho (thesis eq. 11.1): unbiased variance across members, summed over outputs.

    Args:
        member_means: per-member predicted means (E, ..., out).

    Returns:
        rho (...,), in squared units of ``member_means``.
    """
    return member_means.var(dim=0, unbiased=True).sum(-1)


@dataclass
class ModelDynamics:
    """A PENN predicting the change of some observation entries.

    Attributes:
        model: the ensemble.
        featurize: (obs (..., D), action (..., n)) -> model input (..., in).
        dynamic_index: (out,) observation entries whose change the model predicts.
        sample_noise: draw each step from the member's Gaussian (aleatoric noise, as
            PETS) instead of taking its mean.
    """

    model: PENN
    featurize: Callable[[Tensor, Tensor], Tensor]
    dynamic_index: Tensor
    sample_noise: bool = True

    @property
    def ensemble_size(self) -> int:
        return self.model.ensemble_size

    @property
    def stochastic(self) -> bool:
        return self.sample_noise

    def next_obs(
        self, obs: Tensor, action: Tensor, generator: Optional[torch.Generator], with_disagreement: bool
    ) -> tuple[Tensor, Optional[Tensor]]:
        E, N = obs.shape[:2]
        x = self.featurize(obs, action)
        rho = None
        if with_disagreement:
            # Every member on every particle: disagreement and the TS-inf step from one pass.
            mean_all, var_all = self.model.predict(x.reshape(E * N, -1))
            rho = ensemble_disagreement(mean_all / self.model.y_std).reshape(E, N)
            own = torch.arange(E)
            mean = mean_all.reshape(E, E, N, -1)[own, own]
            var = var_all.reshape(E, E, N, -1)[own, own]
        elif self.sample_noise:
            mean, var = self.model.predict(x)
        else:
            mean, var = self.model.predict_mean(x), None
        delta = mean
        if self.sample_noise:
            delta = mean + var.sqrt() * torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        nxt = obs.clone()
        nxt[..., self.dynamic_index] = obs[..., self.dynamic_index] + delta
        return nxt, rho


@dataclass
class AnalyticDynamics:
    """Known deterministic dynamics as a one-member "ensemble" (zero disagreement).

    Attributes:
        step: (obs (..., D), action (..., n)) -> next obs (..., D), pure and batched.
    """

    step: Callable[[Tensor, Tensor], Tensor]
    ensemble_size: int = 1
    stochastic: bool = False

    def next_obs(
        self, obs: Tensor, action: Tensor, generator: Optional[torch.Generator], with_disagreement: bool
    ) -> tuple[Tensor, Optional[Tensor]]:
        return self.step(obs, action), (torch.zeros(obs.shape[:2]) if with_disagreement else None)


def rollout_objective(
    dynamics: Dynamics,
    obs0: Tensor,
    actions: Tensor,
    particles: int,
    reward_fn: Optional[RewardFn],
    disagreement_weight: float = 0.0,
    generator: Optional[torch.Generator] = None,
) -> Tensor:
    """Expected return of each action sequence under TS-inf particle propagation.

    objective = sum over the horizon of eps * rho + (1 - eps) * r, averaged over
    particles, with eps = ``disagreement_weight`` (eq. 3.2 of the thesis; eps = 1 is
    the pure exploration objective of eq. 11.1, eps = 0 the task return).

    Args:
        dynamics: the model.
        obs0: current observation (D,).
        actions: candidate sequences (pop, H, n).
        particles: P, a multiple of the ensemble size; deterministic dynamics run
            E of them (the others would repeat their members' trajectories).
        reward_fn: pure batched reward(obs, action, next_obs); may be None when eps = 1.
        disagreement_weight: eps in [0, 1].
        generator: randomness of the aleatoric samples.

    Returns:
        (pop,) objective values, higher is better.
    """
    E = dynamics.ensemble_size
    if particles < E or particles % E:
        raise ValueError(f"particles ({particles}) must be a positive multiple of the ensemble size ({E})")
    if not 0.0 <= disagreement_weight <= 1.0:
        raise ValueError(f"disagreement_weight must lie in [0, 1], got {disagreement_weight}")
    if reward_fn is None and disagreement_weight < 1.0:
        raise ValueError("a reward function is needed unless disagreement_weight is 1")
    pop, H, n = actions.shape
    q = particles // E if dynamics.stochastic else 1
    obs = obs0.to(torch.float32).expand(E, pop * q, obs0.shape[-1])
    acts = actions.to(torch.float32)[None, :, None].expand(E, pop, q, H, n).reshape(E, pop * q, H, n)
    total = torch.zeros(E, pop * q)
    explore = disagreement_weight > 0.0
    for t in range(H):
        a = acts[:, :, t]
        nxt, rho = dynamics.next_obs(obs, a, generator, explore)
        if explore:
            total = total + disagreement_weight * rho
        if disagreement_weight < 1.0:
            total = total + (1.0 - disagreement_weight) * reward_fn(obs, a, nxt)
        obs = nxt
    return total.reshape(E, pop, q).mean(dim=(0, 2))
