"""vilc-tasks: variable impedance learning control tasks for robosuite and ManiSkill3.

Importing the package registers every task with gymnasium as ``vilc/<Task>-v0``
and, when robosuite is installed, the tasks (by class name), the ``VILC``
composite controller and the ``CupGripper`` with robosuite, so plugin use
(``robosuite.make("FallingObject", ...)``) works after ``import vilc_tasks``.
No simulator is started.
"""
from __future__ import annotations

import gymnasium as gym

from vilc_tasks.specs.tasks import SPECS

__version__ = "0.1.0"

TASK_IDS = tuple(f"vilc/{name}-v0" for name in SPECS)

for _name in SPECS:
    _id = f"vilc/{_name}-v0"
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="vilc_tasks.envs:make_env", kwargs={"task": _name})

import vilc_tasks.robosuite  # noqa: F401,E402  (registers tasks, controller and gripper with robosuite)

__all__ = ["TASK_IDS", "__version__"]
