"""Backend-neutral task definitions: one module per task (spec, parameters, shared logic), pure batched rewards."""
from vilc_tasks.specs.base import LINEAR_Q_SLOPE, Q_MODES, TABLE_TOP, CostWeights, TaskSpec, impedance_cost, reward
from vilc_tasks.specs.registry import TaskParams, register_task, registered_task_ids
from vilc_tasks.specs.tasks import SPECS

__all__ = ["CostWeights", "LINEAR_Q_SLOPE", "Q_MODES", "SPECS", "TABLE_TOP", "TaskParams", "TaskSpec",
           "impedance_cost", "register_task", "registered_task_ids", "reward"]
