"""Backend-neutral task definitions: specs, pure batched rewards."""
from vilc_tasks.specs.base import CostWeights, TaskSpec, impedance_cost, reward
from vilc_tasks.specs.tasks import SPECS

__all__ = ["CostWeights", "SPECS", "TaskSpec", "impedance_cost", "reward"]
