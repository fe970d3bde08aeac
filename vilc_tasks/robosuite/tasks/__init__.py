"""robosuite task environments, registered by class name on import."""
from vilc_tasks.robosuite.tasks.cartesian_compliance import CartesianCompliance
from vilc_tasks.robosuite.tasks.drawer_opening import DrawerOpening
from vilc_tasks.robosuite.tasks.falling_object import FallingObject
from vilc_tasks.robosuite.tasks.push import Push
from vilc_tasks.robosuite.tasks.sweep_force_tracking import SweepForceTracking
from vilc_tasks.robosuite.tasks.water import WaterFilling, WaterPouring

TASKS = {
    "CartesianCompliance": CartesianCompliance,
    "FallingObject": FallingObject,
    "Push": Push,
    "DrawerOpening": DrawerOpening,
    "WaterFilling": WaterFilling,
    "WaterPouring": WaterPouring,
    "SweepForceTracking": SweepForceTracking,
}

__all__ = ["TASKS", "CartesianCompliance", "DrawerOpening", "FallingObject", "Push", "SweepForceTracking",
           "WaterFilling", "WaterPouring"]
