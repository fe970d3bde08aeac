"""ManiSkill3 / SAPIEN backend: our control modes on the Panda and the tasks as ``VILC-<Task>-v1``.

Importing this package (``import vilc_tasks`` does it when mani-skill is installed) adds the
control modes ``"vic"``, ``"vic_force"`` and ``"hfmc"`` to ManiSkill's ``panda`` agent,
registers the tool agents ``vilc_panda_cup`` and ``vilc_panda_sweep`` and the task envs.
CPU backend, one env per process.
"""
from __future__ import annotations

import vilc_tasks.maniskill.robots  # noqa: F401  (registers the agents)
from vilc_tasks.maniskill.tasks import TASKS

__all__ = ["TASKS"]
