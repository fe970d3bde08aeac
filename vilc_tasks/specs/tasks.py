"""Specs of the robosuite tasks: adapted axes, stiffness bounds, horizon, cost defaults.

One entry per task; the backend files import their spec from here, so the
observation layout, bounds and reward are identical on every backend.
"""
from __future__ import annotations

import dataclasses

from vilc_tasks.controllers.config import HFMCConfig, VICForceConfig
from vilc_tasks.specs.base import CostWeights, TaskSpec

_VIC_FORCE, _HFMC = VICForceConfig(), HFMCConfig()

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

WATER_FILLING = TaskSpec(
    name="WaterFilling",
    adapted_dofs=("z",),
    fixed_stiffness=(1000.0, 1000.0, 20.0),
    horizon=60,
    extras=(("water_mass", 1),),
    cost=CostWeights(alpha_R=0.1),
)

WATER_POURING = TaskSpec(
    name="WaterPouring",
    adapted_dofs=("z",),
    fixed_stiffness=(1000.0, 1000.0, 300.0),
    horizon=60,
    extras=(("water_mass", 1), ("tilt", 1)),
    cost=CostWeights(alpha_R=0.1),
)

#: SweepForceTracking with the VIC force-tracking controller: the action sets the adaptive law's
#: gamma_P (m^2 s) and gamma_D (m^2/s), log-uniformly over the bounds of ``VICForceConfig``.
SWEEP_VIC_FORCE = TaskSpec(
    name="SweepForceTracking",
    adapted_dofs=("gamma_p", "gamma_d"),
    fixed_stiffness=(1000.0, 1000.0, 50.0),
    horizon=50,
    extras=(("f_desired", 1), ("phase", 1)),
    action_kind="force_gains",
    action_bounds=(_VIC_FORCE.gamma_p_bounds, _VIC_FORCE.gamma_d_bounds),
    action_map="log",
)

#: SweepForceTracking with HFMC: the action sets the force PD gains K_lambda (1/s^2) and
#: D_lambda (1/s), log-uniformly over the bounds of ``HFMCConfig``.
SWEEP_HFMC = dataclasses.replace(SWEEP_VIC_FORCE, adapted_dofs=("k_lambda", "d_lambda"),
                                 action_bounds=(_HFMC.k_lambda_bounds, _HFMC.d_lambda_bounds))

#: one spec per task name; tasks with a controller choice list the alternatives in ``SPEC_VARIANTS``
SPECS = {s.name: s for s in (CARTESIAN_COMPLIANCE, FALLING_OBJECT, PUSH, DRAWER_OPENING, WATER_FILLING,
                              WATER_POURING, SWEEP_VIC_FORCE)}
SPEC_VARIANTS = {"SweepForceTracking": {"vic_force": SWEEP_VIC_FORCE, "hfmc": SWEEP_HFMC}}
