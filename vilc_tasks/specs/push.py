"""Backend-neutral part of Push: spec, parameters, the push reference, the cube's error and success,
observation, metrics.

Both backends (:class:`vilc_tasks.robosuite.tasks.Push`, :class:`vilc_tasks.maniskill.tasks.push.Push`)
mix in :class:`PushTaskMixin` and keep the simulator reads (:meth:`PushTaskMixin.cube_pos`)
and the scene building. No simulator is imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Tuple

import numpy as np

from vilc_tasks.specs.base import TABLE_TOP, CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

PUSH = TaskSpec(name="Push", adapted_dofs=("x", "y"), fixed_stiffness=(20.0, 20.0, 1000.0), horizon=40,
                extras=(("cube_pos", 3), ("cube_target", 3)), cost=CostWeights(alpha_R=0.1))

SUCCESS_RADIUS = 0.01  # m, success: the cube's centre ends within this of its target (horizontally)
CUBE_HALF = 0.025  # m, half the cube's edge
CUBE_START = (0.0, -0.05, TABLE_TOP + CUBE_HALF)  # m, world: the cube's centre at t = 0


@dataclass(frozen=True)
class PushParams(TaskParams):
    """Parameters of Push (see the task cards)."""

    SPEC = PUSH

    mass_range: Tuple[float, float] = (0.5, 3.0)
    """cube mass ~ U(low, high) (kg), drawn at every reset."""
    offset: Tuple[float, float] = (0.1, 0.1)
    """(dx, dy) of the reference's move and of the cube's target from its start (m, world); non-zero."""
    t_command: float = 0.5
    """when the reference starts moving (s)."""
    ramp_time: float = 1.0
    """duration of the reference's linear move (s); at least 1e-6 s."""
    table_friction: float = 0.4
    """friction coefficient of the table and the cube (>= 0)."""

    def __post_init__(self) -> None:
        lo, hi = (float(m) for m in self.mass_range)
        if not 0 < lo <= hi:
            raise ValueError(f"mass_range must satisfy 0 < low <= high (kg), got {self.mass_range}")
        off = np.asarray(self.offset, dtype=float).reshape(-1)
        if off.shape != (2,) or not np.all(np.isfinite(off)) or not np.linalg.norm(off) > 0:
            raise ValueError(f"offset must be a non-zero (dx, dy) in m, got {self.offset}")
        self._normalise(**self._numbers(non_negative=("table_friction",)), mass_range=(lo, hi),
                        offset=(float(off[0]), float(off[1])), t_command=float(self.t_command),
                        ramp_time=max(float(self.ramp_time), 1e-6))

    def attributes(self) -> Dict[str, Any]:
        """The fields, with ``offset`` as a 3-vector (m, world; z = 0)."""
        return {**super().attributes(), "offset": np.array([*self.offset, 0.0])}


def push_heading(offset: np.ndarray) -> float:
    """Heading (rad, about world z) of the push direction ``offset`` (m, world)."""
    return float(np.arctan2(offset[1], offset[0]))


class PushTaskMixin:
    """Push's hooks and methods over a few accessors; put it first in a task's bases. The task
    provides ``cube_pos()`` (m, world), ``TCP_STANDOFF`` / ``TCP_HEIGHT`` (m), ``core`` and the
    parameters' attributes."""

    offset: np.ndarray
    mass_range: Tuple[float, float]
    t_command: float
    ramp_time: float
    cube_target: np.ndarray
    cube_mass: float
    start_pos: np.ndarray
    core: Any
    _t: float
    #: the end-effector's start behind the cube face it pushes, along the push (m), and above the table (m)
    TCP_STANDOFF: float
    TCP_HEIGHT: float

    def _configure(self) -> None:
        super()._configure()
        self.cube_mass = float(self.mass_range[0])
        self.cube_target = np.array(CUBE_START) + self.offset
        self.start_pos = np.zeros(3)

    def contact_point(self) -> np.ndarray:
        """Where the end-effector starts (m, world): ``TCP_STANDOFF`` behind the cube's face along
        the push, ``TCP_HEIGHT`` above the table."""
        u = self.offset / np.linalg.norm(self.offset)
        contact = np.array(CUBE_START) - (CUBE_HALF + self.TCP_STANDOFF) * u
        contact[2] = TABLE_TOP + self.TCP_HEIGHT
        return contact

    def _substep_hook(self) -> None:
        """The reference of time ``_t``: ``offset`` from the start, linearly over ``ramp_time`` from ``t_command``."""
        core = self.core
        s = np.clip((self._t - self.t_command) / self.ramp_time, 0.0, 1.0)
        core.goal_pos = self.start_pos + s * self.offset
        core.arm.set_reference(core.goal_pos)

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
