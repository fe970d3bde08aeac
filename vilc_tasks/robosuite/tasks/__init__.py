"""robosuite task environments, registered by class name on import."""
from vilc_tasks.robosuite.tasks.cartesian_compliance import CartesianCompliance
from vilc_tasks.robosuite.tasks.drawer_opening import DrawerOpening
from vilc_tasks.robosuite.tasks.falling_object import FallingObject
from vilc_tasks.robosuite.tasks.push import Push
from vilc_tasks.robosuite.tasks.sweep_force_tracking import SweepForceTracking

TASKS = {
    "CartesianCompliance": CartesianCompliance,
    "FallingObject": FallingObject,
    "Push": Push,
    "DrawerOpening": DrawerOpening,
    "SweepForceTracking": SweepForceTracking,
}

__all__ = ["TASKS", "CartesianCompliance", "DrawerOpening", "FallingObject", "Push", "SweepForceTracking"]
