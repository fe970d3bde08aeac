"""The ManiSkill tasks (``VILC-<Task>-v1``), by task name; importing registers them."""
from __future__ import annotations

from vilc_tasks.maniskill.tasks.cartesian_compliance import CartesianComplianceEnv

TASKS = {
    "CartesianCompliance": CartesianComplianceEnv,
}

__all__ = ["TASKS"]
