"""Backend-neutral part of CartesianCompliance: spec, parameters and the push schedule's hooks.

Both backends (:class:`vilc_tasks.robosuite.tasks.CartesianCompliance`,
:class:`vilc_tasks.maniskill.tasks.cartesian_compliance.CartesianComplianceEnv`) mix in
:class:`CartesianComplianceMixin`; the push itself is :class:`~vilc_tasks.core.ExternalForceProfile`.
No simulator is imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from vilc_tasks.core import ExternalForceProfile
from vilc_tasks.specs.base import CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

CARTESIAN_COMPLIANCE = TaskSpec(name="CartesianCompliance", adapted_dofs=("x", "y", "z"),
                                fixed_stiffness=(20.0, 20.0, 20.0), horizon=100, cost=CostWeights(alpha_R=0.1))


@dataclass(frozen=True)
class CartesianComplianceParams(TaskParams):
    """Parameters of CartesianCompliance (the external force profile, see :class:`ExternalForceProfile`)."""

    SPEC = CARTESIAN_COMPLIANCE

    force_profile: str = "sinusoid"
    """"train", "sinusoid", "pulses" (one unannounced push per cycle, arriving at rest: a task
    variant with headroom for a variable stiffness), "constant" or "none"."""
    force: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    """the "constant" profile's force (N, world)."""
    amplitude: float = 10.0
    """the sinusoid's amplitude (N)."""
    frequency: float = 0.25
    """the sinusoid's frequency, or the pulses' cycles per second (Hz)."""
    noise: float = 5.0
    """half-width of the sinusoid's uniform noise (N), drawn every agent step."""
    resample_period: Optional[float] = None
    """"train": None draws a new force and goal every control step; T > 0 holds each draw T s."""
    force_range: float = 20.0
    """"train": forces ~ U(-force_range, force_range) N per axis."""
    goal_range: float = 0.1
    """"train": goal offsets ~ U(-goal_range, goal_range) m per axis."""
    duty: float = 1.0 / 3.0
    """"pulses": the share of each cycle a push lasts (its peak is ``amplitude`` N)."""

    def __post_init__(self) -> None:
        self.make_profile()  # raises ValueError naming a bad field

    def make_profile(self) -> ExternalForceProfile:
        """A fresh push profile of these parameters."""
        return ExternalForceProfile(self.force_profile, self.force, self.amplitude, self.frequency, self.noise,
                           self.resample_period, self.force_range, self.goal_range, self.duty)


class CartesianComplianceMixin:
    """CartesianCompliance's hooks over ``core`` and the task clock ``_t``; put it first in a task's bases."""

    params: CartesianComplianceParams
    core: Any
    _t: float

    def _configure(self) -> None:
        super()._configure()
        self.profile = self.params.make_profile()

    def _episode_start(self) -> None:
        self.profile.reset()

    def _pre_step(self, action: np.ndarray) -> None:
        self.profile.begin_step(self.core)

    def _substep_hook(self) -> None:
        self.core.apply_external_force(self.profile.substep(self._t, self.core))

    def external_force(self, t: float) -> np.ndarray:
        """External force (N, world) of the current profile at time t (s)."""
        return self.profile.force(t)
