"""Backend-neutral part of CartesianCompliance: spec, parameters, the external force profile
and the push schedule's hooks.

Both backends (:class:`vilc_tasks.robosuite.tasks.cartesian_compliance.CartesianCompliance`,
:class:`vilc_tasks.maniskill.tasks.cartesian_compliance.CartesianCompliance`) mix in
:class:`CartesianComplianceMixin`; the push itself is :class:`ExternalForceProfile`.
No simulator is imported here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Protocol, Tuple

import numpy as np

from vilc_tasks.specs.base import CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

CARTESIAN_COMPLIANCE = TaskSpec(name="CartesianCompliance", adapted_dofs=("x", "y", "z"),
                                fixed_stiffness=(20.0, 20.0, 20.0), horizon=100, cost=CostWeights(alpha_R=0.1))


class ForceProfileCore(Protocol):
    """What :class:`ExternalForceProfile` reads and sets on a task core
    (:class:`~vilc_tasks.core.TaskCoreBase`): its generator, the goal and home positions
    (m, world) and the arm's reference."""

    rng: np.random.Generator
    goal_pos: np.ndarray
    home_pos: np.ndarray
    arm: Any


FORCE_PROFILES = ("train", "sinusoid", "pulses", "constant", "none")


#: the sinusoid profile's phases per axis (rad)
_SINUSOID_PHASES = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])


class ExternalForceProfile:
    """External force profile of CartesianCompliance (N, world), the same on every backend.

    Args:
        profile: "train" (thesis ch. 11 model learning, Alg. 6: a force ~ U(-force_range,
            force_range) N per axis and a goal offset ~ U(-goal_range, goal_range) m per axis,
            both drawn anew at every control step by default, or held ``resample_period`` s),
            "sinusoid" (``amplitude`` N sine at ``frequency`` Hz per axis, phases 0, 2pi/3,
            4pi/3, plus uniform noise +-``noise`` N drawn every agent step), "pulses" (one push
            per cycle of 1 / ``frequency`` s: a half sine of peak ``amplitude`` N lasting
            ``duty`` of the cycle, along a random direction, starting at a random time of the
            cycle; no force in between, so each push arrives at rest, unannounced), "constant"
            (``force``) or "none".
        duty: "pulses" only: the share of each cycle a push lasts, in (0, 1].
        resample_period: "train" only: None (default) draws a new force and goal at the start
            of every control step, as the thesis excites the arm "at every time-step"; a number
            of seconds > 0 holds each draw that long instead (``1.0``: the 1 s hold of earlier
            versions), the draws falling on the physics substep at t = 0, T, 2T, ...

    A draw made at the start of a control step acts over that whole step, so the observation
    that ends the step (its ``goal_pos``, the sensed ``f_ext``), the reward and ``info["external_force"]``
    all belong to the draw that moved the arm.
    """

    def __init__(self, profile: str = "sinusoid", force: Any = (0.0, 0.0, 0.0), amplitude: float = 10.0,
                 frequency: float = 0.25, noise: float = 5.0, resample_period: Optional[float] = None,
                 force_range: float = 20.0, goal_range: float = 0.1, duty: float = 1.0 / 3.0) -> None:
        if profile not in FORCE_PROFILES:
            raise ValueError(f"force_profile must be one of {FORCE_PROFILES}, got {profile!r}")
        force = np.asarray(force, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ValueError(f"force must be three finite numbers (N), got {force!r}")
        if resample_period is not None:
            try:
                period = float(resample_period)
            except (TypeError, ValueError):
                period = float("nan")
            if not (np.isfinite(period) and period > 0):
                raise ValueError(f"resample_period must be None (a new draw every control step) or a number "
                                 f"of seconds > 0 (hold each draw that long), got {resample_period!r}")
            resample_period = period
        self.profile = profile
        self.constant_force = force
        self.amplitude, self.frequency, self.noise = float(amplitude), float(frequency), float(noise)
        self.resample_period: Optional[float] = resample_period
        self.force_range, self.goal_range = float(force_range), float(goal_range)
        if not (isinstance(duty, (int, float)) and 0 < duty <= 1):
            raise ValueError(f"duty must be the share of a cycle a push lasts, in (0, 1], got {duty!r}")
        if profile == "pulses" and not self.frequency > 0:
            raise ValueError(f"the 'pulses' profile needs a frequency > 0 Hz (one push per cycle), got {frequency!r}")
        self.duty = float(duty)
        self.reset()

    @property
    def per_step(self) -> bool:
        """Whether "train" draws a new force and goal at every control step."""
        return self.profile == "train" and self.resample_period is None

    def reset(self) -> None:
        self._next_resample = 0.0
        self._noise = np.zeros(3)
        self._train_force = np.zeros(3)
        self._pulse_start, self._pulse_direction = math.inf, np.zeros(3)

    def begin_step(self, core: ForceProfileCore) -> None:
        """Start of a control step: the sinusoid profile's noise, or the per-step "train" draw
        (the core's goal, the arm's reference and the force), from the core's generator."""
        if self.profile == "sinusoid":
            self._noise = core.rng.uniform(-self.noise, self.noise, 3)
        elif self.per_step:
            self._draw(core)

    def substep(self, t: float, core: ForceProfileCore) -> np.ndarray:
        """The force at time ``t`` (s); a "train" profile with a ``resample_period`` also draws
        a new goal (and the arm's reference) and force when due."""
        if self.profile == "train" and self.resample_period is not None and t >= self._next_resample:
            self._draw(core)
            self._next_resample += self.resample_period
        elif self.profile == "pulses" and t >= self._next_resample:
            period = 1.0 / self.frequency
            self._pulse_start = self._next_resample + core.rng.uniform(0.0, (1.0 - self.duty) * period)
            direction = core.rng.normal(size=3)
            self._pulse_direction = direction / max(float(np.linalg.norm(direction)), 1e-12)
            self._next_resample += period
        return self.force(t)

    def _draw(self, core: ForceProfileCore) -> None:
        core.goal_pos = core.home_pos + core.rng.uniform(-self.goal_range, self.goal_range, 3)
        core.arm.set_reference(core.goal_pos)
        self._train_force = core.rng.uniform(-self.force_range, self.force_range, 3)

    def force(self, t: float) -> np.ndarray:
        """External force (N, world) of the profile at time t (s)."""
        if self.profile == "none":
            return np.zeros(3)
        if self.profile == "constant":
            return self.constant_force
        if self.profile == "train":
            return self._train_force
        if self.profile == "pulses":
            width = self.duty / self.frequency
            phase = (t - self._pulse_start) / width
            if not 0.0 <= phase < 1.0:
                return np.zeros(3)
            return self.amplitude * math.sin(math.pi * phase) * self._pulse_direction
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t + _SINUSOID_PHASES) + self._noise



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
