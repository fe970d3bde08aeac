"""The ManiSkill tasks (``VILC-<Task>-v1``), by task name; importing registers them."""
from __future__ import annotations

from vilc_tasks.maniskill.tasks.cartesian_compliance import CartesianComplianceEnv
from vilc_tasks.maniskill.tasks.drawer_opening import DrawerOpeningEnv
from vilc_tasks.maniskill.tasks.falling_object import FallingObjectEnv
from vilc_tasks.maniskill.tasks.push import PushEnv
from vilc_tasks.maniskill.tasks.sweep_force_tracking import SweepForceTrackingEnv
from vilc_tasks.maniskill.tasks.water import WaterFillingEnv, WaterPouringEnv

TASKS = {
    "CartesianCompliance": CartesianComplianceEnv,
    "FallingObject": FallingObjectEnv,
    "Push": PushEnv,
    "DrawerOpening": DrawerOpeningEnv,
    "WaterFilling": WaterFillingEnv,
    "WaterPouring": WaterPouringEnv,
    "SweepForceTracking": SweepForceTrackingEnv,
}

__all__ = ["TASKS"]
