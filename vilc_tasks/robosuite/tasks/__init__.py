"""robosuite task environments: every module here defines task classes registered with
:func:`~vilc_tasks.specs.registry.register_task` (and, by class name, with robosuite)."""
import importlib
import pkgutil

from vilc_tasks.specs.registry import task_classes

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

#: task name -> robosuite task class
TASKS = task_classes("robosuite")
globals().update({cls.__name__: cls for cls in TASKS.values()})

__all__ = ["TASKS", *(cls.__name__ for cls in TASKS.values())]
