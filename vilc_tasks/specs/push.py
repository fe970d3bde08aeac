"""Backend-neutral logic of Push: the cube's error and success, observation, metrics.

Both backends (:class:`vilc_tasks.robosuite.tasks.Push`, :class:`vilc_tasks.maniskill.tasks.push.PushEnv`)
mix in :class:`PushTaskMixin` and keep the simulator reads (:meth:`PushTaskMixin.cube_pos`)
and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from typing import Any, Dict

import numpy as np

SUCCESS_RADIUS = 0.01  # m, success: the cube's centre ends within this of its target (horizontally)


class PushTaskMixin:
    """Push's methods over a few accessors; put it first in a task's bases. The task provides
    ``cube_pos()`` (m, world), ``cube_target`` (m, world), ``cube_mass`` (kg) and ``core``."""

    cube_target: np.ndarray
    cube_mass: float
    core: Any

    def cube_pos(self) -> np.ndarray:
        """Centre of the cube (m, world); read from the simulator by the backend."""
        raise NotImplementedError

    def cube_error(self) -> float:
        """Horizontal distance of the cube's centre from its target (m)."""
        return float(np.linalg.norm((self.cube_pos() - self.cube_target)[:2]))

    def task_info(self) -> Dict[str, Any]:
        return {**super().task_info(), "cube_error_m": self.cube_error(), "is_success": self._check_success()}

    def _check_success(self) -> bool:
        return self.cube_error() < SUCCESS_RADIUS

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation({"cube_pos": self.cube_pos(), "cube_target": self.cube_target})

    def episode_metrics(self) -> Dict[str, float]:
        out = self.core.episode_metrics()
        out["cube_error_m"] = self.cube_error()
        out["success"] = float(self._check_success())
        out["cube_mass_kg"] = float(self.cube_mass)
        return out
