"""Specs of the robosuite tasks: adapted axes, stiffness bounds, horizon, cost defaults.

One entry per task; the backend files import their spec from here, so the
observation layout, bounds and reward are identical on every backend.
"""
from __future__ import annotations

from vilc_tasks.specs.base import CostWeights, TaskSpec

CARTESIAN_COMPLIANCE = TaskSpec(
    name="CartesianCompliance",
    adapted_dofs=("x", "y", "z"),
    fixed_stiffness=(20.0, 20.0, 20.0),
    horizon=100,
    cost=CostWeights(alpha_R=0.1),
)

FALLING_OBJECT = TaskSpec(
    name="FallingObject",
    adapted_dofs=("z",),
    fixed_stiffness=(1000.0, 1000.0, 20.0),
    horizon=30,
    extras=(("object_pos", 3),),
    cost=CostWeights(alpha_R=0.1),
)

PUSH = TaskSpec(
    name="Push",
    adapted_dofs=("x", "y"),
    fixed_stiffness=(20.0, 20.0, 1000.0),
    horizon=40,
    extras=(("cube_pos", 3), ("cube_target", 3)),
    cost=CostWeights(alpha_R=0.1),
)

DRAWER_OPENING = TaskSpec(
    name="DrawerOpening",
    adapted_dofs=("x",),
    fixed_stiffness=(20.0, 1000.0, 1000.0),
    horizon=50,
    extras=(("drawer_opening", 1),),
    cost=CostWeights(alpha_R=0.1),
)

SPECS = {s.name: s for s in (CARTESIAN_COMPLIANCE, FALLING_OBJECT, PUSH, DRAWER_OPENING)}
