"""robosuite glue: the VILC composite controller and the task environments.

Importing this module registers the controller with robosuite and the tasks
in ``robosuite.REGISTERED_ENVS`` by class name.
"""
from vilc_tasks.robosuite import controllers  # noqa: F401  (registers the VILC composite controller)
