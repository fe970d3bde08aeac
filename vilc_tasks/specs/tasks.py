"""The table of task specs, read from the declared tasks (one module per task in this package).

Every module of :mod:`vilc_tasks.specs` other than ``base``, ``registry`` and this one declares
one or more tasks (a :class:`~vilc_tasks.specs.registry.TaskParams` subclass with its
``TaskSpec``); importing this module imports them all, so the tables below hold every task.
"""
from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path
from typing import Dict

from vilc_tasks.specs.base import TaskSpec
from vilc_tasks.specs.cartesian_compliance import CARTESIAN_COMPLIANCE
from vilc_tasks.specs.drawer import DRAWER_OPENING
from vilc_tasks.specs.falling_object import FALLING_OBJECT
from vilc_tasks.specs.push import PUSH
from vilc_tasks.specs.registry import task_params
from vilc_tasks.specs.sweep import SWEEP_HFMC, SWEEP_VIC_FORCE
from vilc_tasks.specs.water import WATER_FILLING, WATER_POURING

_NOT_TASKS = ("base", "registry", "tasks")
_PACKAGE = __name__.rpartition(".")[0]

# a task module not named above declares its tasks all the same
for _module in pkgutil.iter_modules([str(Path(__file__).parent)]):
    if _module.name not in _NOT_TASKS:
        importlib.import_module(f"{_PACKAGE}.{_module.name}")


def specs() -> Dict[str, TaskSpec]:
    """Task name -> default spec of every declared task, alphabetical."""
    return {name: params.SPEC for name, params in task_params().items()}


def spec_variants() -> Dict[str, Dict[str, TaskSpec]]:
    """Task name -> (controller -> spec) of the tasks with a controller choice."""
    return {name: dict(params.VARIANTS) for name, params in task_params().items() if params.VARIANTS}


#: task name -> default spec of every task of this package, alphabetical
SPECS = specs()
#: task name -> (controller -> spec) of the tasks with a controller choice
SPEC_VARIANTS = spec_variants()

__all__ = ["CARTESIAN_COMPLIANCE", "DRAWER_OPENING", "FALLING_OBJECT", "PUSH", "SPECS", "SPEC_VARIANTS", "SWEEP_HFMC",
           "SWEEP_VIC_FORCE", "WATER_FILLING", "WATER_POURING", "spec_variants", "specs"]
