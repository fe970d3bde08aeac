"""robosuite glue: the VILC composite controller, the cup gripper and the task environments.

Importing this module registers the controller with robosuite, the
``CupGripper`` in robosuite's gripper mapping, and the tasks in
``robosuite.REGISTERED_ENVS`` by class name (``robosuite.make("FallingObject", ...)``).
"""
from vilc_tasks.robosuite import controllers, mjcf  # noqa: F401  (registration side effects)
from vilc_tasks.robosuite.tasks import TASKS

__all__ = ["TASKS"]
