"""robosuite task environments, registered by class name on import."""
from vilc_tasks.robosuite.tasks.cartesian_compliance import CartesianCompliance

TASKS = {"CartesianCompliance": CartesianCompliance}

__all__ = ["TASKS", "CartesianCompliance"]
