"""The vilc env contract, once: what agents read from an env built on a :class:`TaskSpec`.

:class:`SpecEnvContract` gives a gymnasium env the contract's attributes and methods
(observation layout, adapted DoFs, action kind and map, the stiffness <-> action map, the
pure batched reward) and the common action check. The env sets ``task_spec``, ``weights``
(its :class:`CostWeights`), ``stiffness_min`` / ``stiffness_max`` and ``action_space``.
"""
from __future__ import annotations

from typing import Any, Dict, Tuple

import numpy as np

from vilc_tasks.specs.base import action_to_values, reward, values_to_action


class SpecEnvContract:
    """Mixin: the vilc env contract read off ``self.task_spec`` (see the module docstring)."""

    @property
    def obs_layout(self) -> Dict[str, slice]:
        """Observation part name -> slice of the flat float32 observation."""
        return self.task_spec.obs_layout

    @property
    def adapted_dofs(self) -> Tuple[str, ...]:
        """Names of the action entries: adapted axes, or force-controller gains."""
        return self.task_spec.adapted_dofs

    @property
    def action_kind(self) -> str:
        """``"stiffness"`` (action = adapted K) or ``"force_gains"`` (action = force-controller gains)."""
        return self.task_spec.action_kind

    @property
    def action_map(self) -> str:
        """``"linear"`` or ``"log"``: how [-1, 1] maps onto [stiffness_min, stiffness_max]."""
        return self.task_spec.action_map

    @property
    def supports_adaptive_law(self) -> bool:
        """Whether the controller adapts on its own (force tracking): the ``adaptive`` baseline applies."""
        return self.task_spec.action_kind == "force_gains"

    def stiffness_to_action(self, K: np.ndarray) -> np.ndarray:
        """Normalised action for stiffness K (N/m) of the adapted axes (or for gains)."""
        return values_to_action(K, self.stiffness_min, self.stiffness_max, self.action_map).astype(np.float32)

    def action_to_stiffness(self, a: np.ndarray) -> np.ndarray:
        """Stiffness (N/m) or gains commanded by a normalised action."""
        return action_to_values(a, self.stiffness_min, self.stiffness_max, self.action_map)

    def reward_fn(self, obs: Any, action: Any, next_obs: Any) -> Any:
        """The env's reward as a pure, batched function (numpy or torch)."""
        return reward(obs, action, next_obs, self.task_spec, self.weights)

    def checked_action(self, action: Any) -> np.ndarray:
        """``action`` as float64 clipped to [-1, 1]; ValueError for a wrong shape or NaN / inf."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a}; actions are normalised {self.action_kind} "
                             f"{self.adapted_dofs} in [-1, 1]")
        return np.clip(a, -1.0, 1.0)
