"""The table of task specs, read from the declared tasks (one module per task in this package).

Every module of :mod:`vilc_tasks.specs` other than ``base``, ``registry`` and this one declares
one or more tasks (a :class:`~vilc_tasks.specs.registry.TaskParams` subclass with its
``TaskSpec``); the names here are filled in when first read, so importing this module loads no
task module.
"""
from __future__ import annotations

import importlib
import pkgutil
from typing import Any, Dict

from vilc_tasks.specs.registry import task_params

_NOT_TASKS = ("base", "registry", "tasks")
#: the spec constants, by name, and the task module that holds each
_CONSTANTS = {
    "CARTESIAN_COMPLIANCE": "cartesian_compliance", "FALLING_OBJECT": "falling_object", "PUSH": "push",
    "DRAWER_OPENING": "drawer", "WATER_FILLING": "water", "WATER_POURING": "water",
    "SWEEP_VIC_FORCE": "sweep", "SWEEP_HFMC": "sweep",
}


def load_task_modules() -> None:
    """Import every task module of this package (each declares its tasks)."""
    import vilc_tasks.specs as package

    for module in pkgutil.iter_modules(package.__path__):
        if module.name not in _NOT_TASKS:
            importlib.import_module(f"{package.__name__}.{module.name}")


def specs() -> Dict[str, Any]:
    """Task name -> default spec of every declared task, alphabetical."""
    load_task_modules()
    return {name: params.SPEC for name, params in task_params().items()}


def spec_variants() -> Dict[str, Dict[str, Any]]:
    """Task name -> (controller -> spec) of the tasks with a controller choice."""
    load_task_modules()
    return {name: dict(params.VARIANTS) for name, params in task_params().items() if params.VARIANTS}


def __getattr__(name: str) -> Any:
    # SPECS, SPEC_VARIANTS and the spec constants, read when first asked for
    if name == "SPECS":
        return specs()
    if name == "SPEC_VARIANTS":
        return spec_variants()
    if name in _CONSTANTS:
        return getattr(importlib.import_module(f"vilc_tasks.specs.{_CONSTANTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
