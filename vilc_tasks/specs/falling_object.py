"""Backend-neutral logic of FallingObject: the ball in play, observation, metrics.

Both backends mix in :class:`FallingObjectMixin` and keep the simulator reads
(``ball_pos(i)``, placing and parking a ball) and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np

VARIANTS = ("single", "sequence")
BALL_RADIUS = 0.03  # m

#: half width of the cup's inside footprint (m) and the height above its floor (m) that
#: :meth:`FallingObjectMixin.balls_in_cup` counts
CUP_HALF_WIDTH = 0.065
CUP_HEIGHT = 0.1


def default_masses(variant: str) -> tuple:
    """The ball masses (kg) of a variant: one 0.5 kg ball, or four of 0.25-1.0 kg."""
    return (0.5,) if variant == "single" else (0.25, 0.5, 0.75, 1.0)


class FallingObjectMixin:
    """FallingObject's parameters, drop schedule and methods over a few accessors; put it first in
    a task's bases. The task provides ``ball_pos(i)`` (m, world), ``_place(i, p)`` (ball ``i`` at
    rest at ``p``), ``_park(i)`` (ball ``i`` out of play), ``SPEC`` and ``core``."""

    SPEC: Any
    core: Any

    def _set_drop_params(self, variant: str, masses: Optional[Sequence[float]], height_range: Sequence[float],
                         drop_period: float, first_drop: float, hold_time: float) -> None:
        """Check and store the parameters (see the task cards); raises ValueError naming the bad one."""
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        self.masses = tuple(float(m) for m in (masses if masses is not None else default_masses(variant)))
        if not self.masses or min(self.masses) <= 0:
            raise ValueError(f"masses must be positive (kg), got {self.masses}")
        lo, hi = (float(h) for h in height_range)
        if not 0 < lo <= hi:
            raise ValueError(f"height_range must satisfy 0 < low <= high (m), got {height_range}")
        self.variant, self.height_range = variant, (lo, hi)
        self.drop_period, self.first_drop, self.hold_time = float(drop_period), float(first_drop), float(hold_time)
        n = len(self.masses)
        self.drop_times, self.remove_times = np.full(n, np.inf), np.full(n, np.inf)
        self.drop_heights, self.drop_offsets = np.zeros(n), np.zeros((n, 2))
        self._dropped, self._removed = np.zeros(n, bool), np.zeros(n, bool)

    def default_horizon(self, control_freq: float) -> int:
        """Agent steps of an episode: the spec's for "single", the whole sequence plus 0.5 s otherwise."""
        if self.variant == "single":
            return self.SPEC.horizon
        return int(round((self.first_drop + self.drop_period * len(self.masses) + 0.5) * control_freq))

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

    def _update_drops(self, t: float) -> None:
        """Drop the balls due at time ``t`` (s) above the home pose; park those whose hold is over."""
        for i in range(len(self.masses)):
            if not self._dropped[i] and t >= self.drop_times[i]:
                offset = np.array([*self.drop_offsets[i], self.drop_heights[i] + BALL_RADIUS])
                self._place(i, self.core.home_pos + offset)
                self._dropped[i] = True
            if self._dropped[i] and not self._removed[i] and t >= self.remove_times[i]:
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

    def balls_in_cup(self) -> int:
        """Number of balls within the cup's footprint, at most ``CUP_HEIGHT`` above its floor."""
        pos = self.core.arm.state.pos
        n = 0
        for i in range(len(self._dropped)):
            p = self.ball_pos(i)
            if np.all(np.abs(p[:2] - pos[:2]) < CUP_HALF_WIDTH) and -0.01 < p[2] - pos[2] < CUP_HEIGHT:
                n += 1
        return n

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
        return out
