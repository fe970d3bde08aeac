"""Backend-neutral logic of FallingObject: the ball in play, observation, metrics.

Both backends mix in :class:`FallingObjectMixin` and keep the simulator reads
(``ball_pos(i)``, placing and parking a ball) and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple

import numpy as np

from vilc_tasks.specs.base import CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

FALLING_OBJECT = TaskSpec(name="FallingObject", adapted_dofs=("z",), fixed_stiffness=(1000.0, 1000.0, 20.0),
                          horizon=30, extras=(("object_pos", 3),), cost=CostWeights(alpha_R=0.1))

VARIANTS = ("single", "sequence")
BALL_RADIUS = 0.03  # m

#: half width of the cup's inside footprint (m) and the height above its floor (m) that
#: :meth:`FallingObjectMixin.balls_in_cup` counts
CUP_HALF_WIDTH = 0.065
CUP_HEIGHT = 0.1


def default_masses(variant: str) -> tuple:
    """The ball masses (kg) of a variant: one 0.5 kg ball, or four of 0.25-1.0 kg."""
    return (0.5,) if variant == "single" else (0.25, 0.5, 0.75, 1.0)


@dataclass(frozen=True)
class FallingObjectParams(TaskParams):
    """Parameters of FallingObject (see the task cards)."""

    SPEC = FALLING_OBJECT

    variant: str = "single"
    """"single" (one ball, removed after its hold) or "sequence" (balls stay in the cup)."""
    masses: Optional[Tuple[float, ...]] = None
    """ball masses (kg); None: :func:`default_masses` of the variant."""
    height_range: Tuple[float, float] = (0.5, 1.0)
    """drop heights above the cup ~ U(low, high) (m)."""
    drop_period: float = 2.0
    """time between drops (s)."""
    first_drop: float = 0.5
    """time of the first drop (s)."""
    hold_time: float = 1.0
    """"single": time the ball stays in play after landing (s)."""

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        masses = tuple(float(m) for m in (self.masses if self.masses is not None else default_masses(self.variant)))
        if not masses or min(masses) <= 0:
            raise ValueError(f"masses must be positive (kg), got {masses}")
        lo, hi = (float(h) for h in self.height_range)
        if not 0 < lo <= hi:
            raise ValueError(f"height_range must satisfy 0 < low <= high (m), got {self.height_range}")
        self._normalise(masses=masses, height_range=(lo, hi), drop_period=float(self.drop_period),
                        first_drop=float(self.first_drop), hold_time=float(self.hold_time))

    def default_horizon(self, control_freq: float) -> int:
        """Agent steps of an episode: the spec's for "single", the whole sequence plus 0.5 s otherwise."""
        if self.variant == "single":
            return self.spec.horizon
        return int(round((self.first_drop + self.drop_period * len(self.masses) + 0.5) * control_freq))


class FallingObjectMixin:
    """FallingObject's drop schedule, hooks and methods over a few accessors; put it first in
    a task's bases. The task provides ``ball_pos(i)`` (m, world), ``_place(i, p)`` (ball ``i`` at
    rest at ``p``), ``_park(i)`` (ball ``i`` out of play), the parameters' attributes and ``core``."""

    masses: Tuple[float, ...]
    core: Any
    _t: float

    def _configure(self) -> None:
        super()._configure()
        n = len(self.masses)
        self.drop_times, self.remove_times = np.full(n, np.inf), np.full(n, np.inf)
        self.drop_heights, self.drop_offsets = np.zeros(n), np.zeros((n, 2))
        self._dropped, self._removed, self._caught = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)

    def _episode_start(self) -> None:
        self._draw_drops()

    def _substep_hook(self) -> None:
        self._update_drops(self._t)

    def _draw_drops(self) -> None:
        """The episode's drop times, heights and offsets (from the core's generator), at t = 0."""
        rng = self.core.rng
        n = len(self.masses)
        self.drop_times = self.first_drop + self.drop_period * np.arange(n)
        self.drop_heights = rng.uniform(*self.height_range, n)
        self.drop_offsets = rng.uniform(-0.01, 0.01, (n, 2))
        fall = np.sqrt(2 * self.drop_heights / 9.81)
        self.remove_times = self.drop_times + fall + self.hold_time if self.variant == "single" else np.full(n, np.inf)
        self._dropped = np.zeros(n, bool)
        self._removed = np.zeros(n, bool)
        self._caught = np.zeros(n, bool)  # whether each parked ball was in the cup when its hold ended

    def _update_drops(self, t: float) -> None:
        """Drop the balls due at time ``t`` (s) above the home pose; park those whose hold is over."""
        for i in range(len(self.masses)):
            if not self._dropped[i] and t >= self.drop_times[i]:
                offset = np.array([*self.drop_offsets[i], self.drop_heights[i] + BALL_RADIUS])
                self._place(i, self.core.home_pos + offset)
                self._dropped[i] = True
            if self._dropped[i] and not self._removed[i] and t >= self.remove_times[i]:
                self._caught[i] = self._in_cup(i)
                self._park(i)
                self._removed[i] = True

    def _place(self, i: int, p: np.ndarray) -> None:
        """Put ball ``i`` at rest at ``p`` (m, world); the backend writes the simulator."""
        raise NotImplementedError

    def _park(self, i: int) -> None:
        """Take ball ``i`` out of play; the backend writes the simulator."""
        raise NotImplementedError

    def ball_pos(self, i: int) -> np.ndarray:
        """Centre of ball ``i`` (m, world); read from the simulator by the backend."""
        raise NotImplementedError

    def _in_cup(self, i: int) -> bool:
        """Whether ball ``i`` lies within the cup's footprint, at most ``CUP_HEIGHT`` above its floor."""
        pos, p = self.core.arm.state.pos, self.ball_pos(i)
        return bool(np.all(np.abs(p[:2] - pos[:2]) < CUP_HALF_WIDTH) and -0.01 < p[2] - pos[2] < CUP_HEIGHT)

    def balls_in_cup(self) -> int:
        """Number of balls within the cup's footprint, at most ``CUP_HEIGHT`` above its floor."""
        return sum(self._in_cup(i) for i in range(len(self._dropped)))

    def balls_caught(self) -> Tuple[int, int]:
        """(caught, dropped): of the balls dropped so far, those in the cup when their hold ended
        ("single"; in play: in the cup now) or now ("sequence")."""
        caught = [bool(self._caught[i]) if self._removed[i] else self._in_cup(i)
                  for i in range(len(self._dropped)) if self._dropped[i]]
        return sum(caught), len(caught)

    def object_pos(self) -> np.ndarray:
        """Position of the most recently dropped ball still in play (m), or zeros."""
        live = [i for i in range(len(self._dropped)) if self._dropped[i] and not self._removed[i]]
        return self.ball_pos(live[-1]) if live else np.zeros(3)

    def task_info(self) -> Dict[str, Any]:
        return {**super().task_info(), "balls_in_cup": self.balls_in_cup()}

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation({"object_pos": self.object_pos()})

    def episode_metrics(self) -> Dict[str, float]:
        out = self.core.episode_metrics()
        out["balls_in_cup"] = float(self.balls_in_cup())
        caught, dropped = self.balls_caught()
        out["balls_caught"] = float(caught)
        out["success"] = float(dropped > 0 and caught == dropped)
        return out
