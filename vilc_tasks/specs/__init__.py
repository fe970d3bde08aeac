"""Backend-neutral task definitions: one module per task (spec, parameters, shared logic), pure batched rewards."""
from typing import Any

from vilc_tasks.specs.base import LINEAR_Q_SLOPE, Q_MODES, CostWeights, TaskSpec, impedance_cost, reward
from vilc_tasks.specs.registry import TaskParams, register_task, registered_task_ids

__all__ = ["CostWeights", "LINEAR_Q_SLOPE", "Q_MODES", "SPECS", "TaskParams", "TaskSpec", "impedance_cost",
           "register_task", "registered_task_ids", "reward"]


def __getattr__(name: str) -> Any:
    # the spec table loads the task modules, which import vilc_tasks.core: read it when first asked for
    if name == "SPECS":
        from vilc_tasks.specs.tasks import specs

        return specs()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
