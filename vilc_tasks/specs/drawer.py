"""Backend-neutral logic of DrawerOpening: parameters, the pull reference, success, observation, metrics.

Both backends (:class:`vilc_tasks.robosuite.tasks.DrawerOpening`,
:class:`vilc_tasks.maniskill.tasks.drawer_opening.DrawerOpening`) mix in
:class:`DrawerTaskMixin` and keep only the simulator reads (:meth:`DrawerTaskMixin.opening`)
and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Tuple

import numpy as np

from vilc_tasks.specs.base import CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

DRAWER_OPENING = TaskSpec(name="DrawerOpening", adapted_dofs=("x",), fixed_stiffness=(20.0, 1000.0, 1000.0),
                          horizon=50, extras=(("drawer_opening", 1),), cost=CostWeights(alpha_R=0.1))

CABINET_X = 0.15  # m, cabinet centre; the drawer front faces the robot (-x)
SLIDE_TRAVEL = 0.25  # m, how far the drawer slide can open
SUCCESS_MARGIN = 0.01  # m, success: the drawer ends at least ``distance - SUCCESS_MARGIN`` open
#: fingertips between the handle bar and the drawer front: offset from the handle bar's centre (m, world)
INSIDE_OFFSET = np.array([0.024, 0.0, 0.0])
#: the settle first moves the fingertips this far above the gap (m, world)
APPROACH_OFFSET = np.array([0.0, 0.0, 0.12])


@dataclass(frozen=True)
class DrawerOpeningParams(TaskParams):
    """Parameters of DrawerOpening (see the task cards)."""

    SPEC = DRAWER_OPENING

    distance: float = 0.15
    """how far the reference pulls (m), in (0, ``SLIDE_TRAVEL``]."""
    t_command: float = 0.5
    """when the pull starts (s)."""
    ramp_time: float = 1.5
    """duration of the linear pull (s); at least 1e-6 s."""
    friction_range: Tuple[float, float] = (6.0, 10.0)
    """the slide's dry friction ~ U(low, high) (N), 0 <= low <= high."""
    damping: float = 10.0
    """the slide's viscous damping (N s/m), >= 0."""

    def __post_init__(self) -> None:
        if not 0 < self.distance <= SLIDE_TRAVEL:
            raise ValueError(f"distance must be in (0, 0.25] m (the slide's travel), got {self.distance}")
        lo, hi = (float(f) for f in self.friction_range)
        if not 0 <= lo <= hi:
            raise ValueError(f"friction_range must satisfy 0 <= low <= high (N), got {self.friction_range}")
        self._normalise(**self._numbers(non_negative=("damping",)), distance=float(self.distance),
                        t_command=float(self.t_command), ramp_time=max(float(self.ramp_time), 1e-6),
                        friction_range=(lo, hi))


def pull_reference(t: float, start_pos: np.ndarray, distance: float, t_command: float,
                   ramp_time: float) -> np.ndarray:
    """End-effector reference (m, world) at episode time ``t`` (s): ``start_pos`` until
    ``t_command``, then moving ``distance`` along -x linearly over ``ramp_time`` (s)."""
    s = np.clip((t - t_command) / ramp_time, 0.0, 1.0)
    return start_pos + s * np.array([-distance, 0.0, 0.0])


class DrawerTaskMixin:
    """DrawerOpening's methods over a few accessors; put it first in a task's bases.

    The task provides ``opening()`` (m), ``distance`` (m), ``t_command`` (s), ``ramp_time``
    (s), ``start_pos`` (m, world; set at the episode start) and ``core`` (the backend's task core).
    """

    distance: float
    t_command: float
    ramp_time: float
    start_pos: np.ndarray
    core: Any

    def _configure(self) -> None:
        super()._configure()
        self.start_pos = np.zeros(3)

    def opening(self) -> float:
        """How far the drawer is open (m); read from the simulator by the backend."""
        raise NotImplementedError

    def _set_pull_reference(self, t: float) -> None:
        """Set the core's goal and the arm's reference to :func:`pull_reference` at time ``t`` (s)."""
        core = self.core
        core.goal_pos = pull_reference(t, self.start_pos, self.distance, self.t_command, self.ramp_time)
        core.arm.set_reference(core.goal_pos)

    def task_info(self) -> Dict[str, Any]:
        """The base per-step info plus ``opening_m`` (m) and ``is_success``."""
        return {**super().task_info(), "opening_m": self.opening(), "is_success": self._check_success()}

    def _check_success(self) -> bool:
        """True when the drawer is at least ``distance - SUCCESS_MARGIN`` (m) open."""
        return self.opening() >= self.distance - SUCCESS_MARGIN

    def vilc_observation(self) -> np.ndarray:
        """The core's observation with the ``drawer_opening`` entry (m)."""
        return self.core.observation({"drawer_opening": np.array([self.opening()])})

    def episode_metrics(self) -> Dict[str, float]:
        """The core's impedance statistics plus ``opening_m`` (m) and ``success`` (0 / 1)."""
        out = self.core.episode_metrics()
        out["opening_m"] = self.opening()
        out["success"] = float(self._check_success())
        return out
