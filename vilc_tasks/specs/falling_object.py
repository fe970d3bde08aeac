"""Backend-neutral logic of FallingObject: the ball in play, observation, metrics.

Both backends mix in :class:`FallingObjectMixin` and keep the simulator reads
(``ball_pos(i)``) and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from typing import Any, Dict, Sequence

import numpy as np

#: half width of the cup's inside footprint (m) and the height above its floor (m) that
#: :meth:`FallingObjectMixin.balls_in_cup` counts
CUP_HALF_WIDTH = 0.065
CUP_HEIGHT = 0.1


class FallingObjectMixin:
    """FallingObject's methods over a few accessors; put it first in a task's bases. The task
    provides ``ball_pos(i)`` (m, world), the per-ball flags ``_dropped`` and
    ``_removed``, and ``core``."""

    _dropped: Sequence[bool]
    _removed: Sequence[bool]
    core: Any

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
