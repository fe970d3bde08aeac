"""Backend-neutral task definitions: specs, pure batched rewards."""
from vilc_tasks.specs.base import LINEAR_Q_SLOPE, Q_MODES, CostWeights, TaskSpec, impedance_cost, reward
from vilc_tasks.specs.tasks import SPECS

__all__ = ["CostWeights", "LINEAR_Q_SLOPE", "Q_MODES", "SPECS", "TaskSpec", "impedance_cost", "reward"]
