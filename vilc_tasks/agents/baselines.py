"""Baseline agents that learn nothing: the reference points of the leaderboard.

- ``compliant`` / ``stiff`` / ``fixed``: a constant stiffness (default K_min,
  K_max, or a value you give in N/m). The two ends of the accuracy-compliance
  trade-off every learnt agent should beat on the task cost.
- ``force_scheduled``: the hand-written rule "stiffen in proportion to the sensed
  push", K = clip(|f_ext| / d_allow, K_min, K_max) per adapted axis. At steady
  state Hooke's law gives a deflection |f_ext| / K = d_allow while the bounds
  allow it, so d_allow (m) is the deflection the rule tolerates.
- ``adaptive``: the controller's own online adaptive law (SPEC 1.2) with its
  default parameters, on tasks whose controller has one (force tracking).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Dict, Mapping, Optional, Sequence, Tuple, Union

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent, EnvBinding, NoConfig
from vilc_tasks.agents.registry import applicable, why_not_applicable

__all__ = [
    "AdaptiveLawAgent",
    "CompliantAgent",
    "FixedStiffnessAgent",
    "FixedStiffnessConfig",
    "ForceScheduledAgent",
    "ForceScheduledConfig",
    "StiffAgent",
    "applicable",
    "why_not_applicable",
]


class _UntrainedAgent(Agent):
    """An agent whose ``train`` only binds the env and uses no samples."""

    learns: ClassVar[bool] = False
    #: what the env's action may set (``EnvBinding.action_kind``) for this agent to apply
    action_kinds: ClassVar[Tuple[str, ...]] = ("stiffness",)

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        kind = binding.action_kind
        if kind not in cls.action_kinds:
            return f"it sets {' or '.join(cls.action_kinds)}, but the task's action sets {kind}"
        return None

    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Bind ``env`` (:meth:`bind`); no learning, so the budget is left unused."""
        return self.bind(env, seed)

    def bind(self, env: gym.Env, seed: int) -> Dict[str, Any]:
        """Bind ``env`` and precompute what :meth:`act` needs from it."""
        self._on_bind(env, self._bind(env))
        return {"samples": 0}

    def _on_bind(self, env: gym.Env, binding: EnvBinding) -> None:
        """Precompute what :meth:`act` needs from the env (nothing by default)."""

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """The held action (``self._action``, set at binding), whatever the observation."""
        self._check_obs(obs)
        return self._action.copy()


@dataclass
class FixedStiffnessConfig:
    """Options of the constant-stiffness agents.

    Attributes:
        stiffness: stiffness in N/m, one number for every adapted DoF or one per
            DoF; ``None`` means the agent's default end of the range (K_min for
            "compliant", K_max for "stiff"). Must lie in [K_min, K_max].
    """

    stiffness: Optional[Union[float, Sequence[float]]] = None

    def __post_init__(self) -> None:
        if self.stiffness is None:
            return
        values = np.atleast_1d(np.asarray(self.stiffness, dtype=float))
        if values.ndim != 1 or not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ValueError(
                f"stiffness must be finite non-negative N/m (a number or one per DoF), got {self.stiffness!r}"
            )
        # Tuples keep the config hashable and JSON-friendly.
        self.stiffness = float(values[0]) if np.ndim(self.stiffness) == 0 else tuple(float(v) for v in values)


class FixedStiffnessAgent(_UntrainedAgent):
    """Constant stiffness on every adapted DoF, given in N/m (``stiffness=``, required)."""

    name: ClassVar[str] = "fixed"
    Config: ClassVar[type] = FixedStiffnessConfig
    # Which end of [K_min, K_max] to use when no stiffness is given; None = required.
    default_level: ClassVar[Optional[str]] = None

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        if self.config.stiffness is None and self.default_level is None:
            raise ValueError(f"agent {self.name!r} needs stiffness=... (N/m, a number or one per adapted DoF)")
        self._action: Optional[np.ndarray] = None
        self._stiffness: Optional[np.ndarray] = None

    @property
    def stiffness(self) -> np.ndarray:
        """The constant stiffness (n,) in N/m (after binding)."""
        self._require_binding()
        return self._stiffness.copy()

    def _on_bind(self, env: gym.Env, binding: EnvBinding) -> None:
        self._set_stiffness(self._resolve(binding))

    def _resolve(self, binding: EnvBinding) -> np.ndarray:
        n = binding.action_dim
        k_min, k_max = np.asarray(binding.action_low), np.asarray(binding.action_high)
        if self.config.stiffness is None:
            return (k_min if self.default_level == "min" else k_max).copy()
        k = np.asarray(self.config.stiffness, dtype=float)
        if k.ndim == 0:
            k = np.full(n, float(k))
        if k.shape != (n,):
            raise ValueError(
                f"stiffness {self.config.stiffness!r} has {k.size} values for {n} adapted DoFs {binding.adapted_dofs}"
            )
        if np.any(k < k_min - 1e-9) or np.any(k > k_max + 1e-9):
            raise ValueError(
                f"stiffness {k.tolist()} N/m lies outside the task's range [{k_min.tolist()}, {k_max.tolist()}] N/m"
            )
        return k.copy()

    def _set_stiffness(self, stiffness: np.ndarray) -> None:
        self._stiffness = np.asarray(stiffness, dtype=float)
        self._action = self.binding.stiffness_to_action(self._stiffness)

    def _arrays(self) -> Dict[str, np.ndarray]:
        return {"stiffness": self._stiffness}

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        self._expect_arrays(arrays, {"stiffness": (self.binding.action_dim,)})
        stiffness = np.asarray(arrays["stiffness"], dtype=float)
        k_min, k_max = np.asarray(self.binding.action_low), np.asarray(self.binding.action_high)
        if not np.all(np.isfinite(stiffness)) or np.any(stiffness < k_min - 1e-9) or np.any(stiffness > k_max + 1e-9):
            raise ValueError(f"saved stiffness {stiffness.tolist()} N/m lies outside its saved range")
        self._set_stiffness(stiffness)


class CompliantAgent(FixedStiffnessAgent):
    """Constant low stiffness: K_min unless ``stiffness=`` (N/m) is given."""

    name: ClassVar[str] = "compliant"
    default_level: ClassVar[Optional[str]] = "min"


class StiffAgent(FixedStiffnessAgent):
    """Constant high stiffness: K_max unless ``stiffness=`` (N/m) is given."""

    name: ClassVar[str] = "stiff"
    default_level: ClassVar[Optional[str]] = "max"


@dataclass
class ForceScheduledConfig:
    """Options of :class:`ForceScheduledAgent`.

    Attributes:
        d_allow: allowed deflection (m): the stiffness is the one that would hold
            the sensed force with this deflection at rest.
    """

    d_allow: float = 0.01

    def __post_init__(self) -> None:
        if not (isinstance(self.d_allow, (int, float)) and math.isfinite(self.d_allow) and self.d_allow > 0):
            raise ValueError(f"d_allow must be a positive deflection in m, got {self.d_allow!r}")
        self.d_allow = float(self.d_allow)


class ForceScheduledAgent(_UntrainedAgent):
    """K = clip(|f_ext| / d_allow, K_min, K_max) per adapted axis, f_ext read from the observation.

    f_ext is the force the environment exerts on the robot (N, world frame), so
    a push along an adapted axis raises that axis' stiffness at the next decision.
    """

    name: ClassVar[str] = "force_scheduled"
    Config: ClassVar[type] = ForceScheduledConfig

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        reason = super()._why_not(binding, env)
        if reason is not None:
            return reason
        other = binding.non_translational_dofs()
        if other:
            return f"it schedules translational stiffness only, but the task adapts {list(other)}"
        f_range = binding.obs_layout.get("f_ext")
        if f_range is None or f_range[1] - f_range[0] != 3:
            return "the observation has no 3-vector 'f_ext'"
        return None

    def _on_bind(self, env: gym.Env, binding: EnvBinding) -> None:
        self._axes = np.asarray(binding.axis_indices())

    def stiffness_for(self, f_ext: np.ndarray) -> np.ndarray:
        """Scheduled stiffness (n,) in N/m for a sensed force ``f_ext`` (3,) in N."""
        binding = self._require_binding()
        k = np.abs(np.asarray(f_ext, dtype=float)[self._axes]) / self.config.d_allow
        return np.clip(k, binding.action_low, binding.action_high)

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Action for the stiffness scheduled on the observation's f_ext."""
        obs = self._check_obs(obs)
        return self.binding.stiffness_to_action(self.stiffness_for(self.binding.obs_part(obs, "f_ext")))

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        super()._restore_arrays(arrays)
        try:
            self._axes = np.asarray(self.binding.axis_indices())
        except ValueError:
            raise ValueError(f"saved adapted DoFs {self.binding.adapted_dofs} are not all translational") from None


class AdaptiveLawAgent(_UntrainedAgent):
    """Lets the controller's own adaptive law run with its default parameters.

    Applicable only where ``env.unwrapped.supports_adaptive_law``. The action that
    selects the default law, ``env.unwrapped.adaptive_law_action()``, is read once
    at ``train`` and then held (and saved), so the agent acts without the env.
    """

    name: ClassVar[str] = "adaptive"
    Config: ClassVar[type] = NoConfig
    action_kinds: ClassVar[Tuple[str, ...]] = ("stiffness", "force_gains")

    @classmethod
    def why_not_applicable(cls, env: gym.Env) -> Optional[str]:
        base = env.unwrapped
        if not getattr(base, "supports_adaptive_law", False):
            return "the task's controller has no adaptive law (supports_adaptive_law is False)"
        if not callable(getattr(base, "adaptive_law_action", None)):
            return "the env sets supports_adaptive_law but has no adaptive_law_action()"
        return super().why_not_applicable(env)

    def _on_bind(self, env: gym.Env, binding: EnvBinding) -> None:
        action = np.asarray(env.unwrapped.adaptive_law_action(), dtype=np.float32)
        if action.shape != (binding.action_dim,) or not np.all(np.abs(action) <= 1.0):
            raise ValueError(
                f"adaptive_law_action() returned {action.tolist()}, expected {binding.action_dim} values in [-1, 1]"
            )
        self._action = action

    def _arrays(self) -> Dict[str, np.ndarray]:
        return {"action": self._action}

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        self._action = self._saved_action(arrays, "action", np.float32)
