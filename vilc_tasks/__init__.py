"""vilc-tasks: variable impedance learning control tasks for robosuite and ManiSkill3.

Importing the package registers every task with gymnasium as ``vilc/<Task>-v0``
(tasks with a controller choice also as ``vilc/<Task>-<CONTROLLER>-v0`` for each
non-default controller, e.g. ``vilc/SweepForceTracking-HFMC-v0``) and, when robosuite is
installed, the tasks (by class name), the ``VILC``
composite controller and the ``CupGripper`` with robosuite, so plugin use
(``robosuite.make("FallingObject", ...)``) works after ``import vilc_tasks``. With the
``maniskill`` extra installed it also adds our control modes to ManiSkill's Panda and
registers the ManiSkill tasks as ``VILC-<Task>-v1`` (:mod:`vilc_tasks.maniskill`).
No simulator is started.
"""
from __future__ import annotations

__version__ = "0.1.0"

import vilc_tasks.robosuite  # noqa: F401,E402  (registers tasks, controller and gripper with robosuite)

try:  # the ManiSkill backend is an extra: ``pip install 'vilc-tasks[maniskill]'``
    import mani_skill  # noqa: F401
except ImportError:
    MANISKILL = False
else:
    import vilc_tasks.maniskill  # noqa: F401,E402  (control modes, agents and VILC-<Task>-v1 envs)

    MANISKILL = True

from vilc_tasks.envs import register_gym_envs  # noqa: E402

#: the gymnasium ids of every registered task (:func:`vilc_tasks.envs.registered_task_ids`)
TASK_IDS = register_gym_envs()

from vilc_tasks.env_checker import check_env  # noqa: E402
from vilc_tasks.wrappers import CommonStiffness  # noqa: E402

__all__ = ["MANISKILL", "TASK_IDS", "CommonStiffness", "__version__", "check_env"]
