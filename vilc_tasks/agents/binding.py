"""What an agent knows of the env it was trained on: :class:`EnvBinding`, saved with the agent.

``train`` is where an agent meets its env: it records an :class:`EnvBinding` (dimensions,
observation layout, stiffness bounds, action map) read off the vilc env contract, so a
loaded agent acts without an env and refuses an env of other dimensions.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.contract import action_bounds
from vilc_tasks.specs.base import ACTION_KINDS, ACTION_MAPS, F_EXT_TIMINGS, action_to_values, values_to_action

TRANSLATIONAL_AXES: Tuple[str, ...] = ("x", "y", "z")


@dataclass(frozen=True)
class EnvBinding:
    """What an agent knows about the env it was trained on; saved with the agent.

    Attributes:
        obs_dim: length of the flat observation vector.
        action_dim: number n of adapted DoFs (= action length).
        adapted_dofs: names of the adapted DoFs, e.g. ``("z",)`` or ``("x", "y")``.
        action_low: (n,) value at action -1 of each action entry: stiffness (N/m), or a
            force gain in its own unit (``action_kind == "force_gains"``).
        action_high: (n,) value at action +1 of each action entry.
        obs_layout: observation part name -> ``(start, stop)`` index range.
        control_dt: agent decision period (s).
        supports_adaptive_law: whether the task's controller has its own adaptive law.
        task_id: registered gymnasium id of the env, if it has one (informative only:
            an agent may be used on another task of the same dimensions).
        action_kind: ``"stiffness"`` (the action sets K of ``adapted_dofs``) or ``"force_gains"``
            (it sets force-controller gains named by ``adapted_dofs``; the bounds are theirs).
        action_map: ``"linear"`` or ``"log"``: how [-1, 1] maps onto the bounds.
        f_ext_timing: ``"ended"`` (``f_ext`` and ``goal_pos`` of an observation are those of the
            step that just ended, as sensed) or ``"ahead"`` (those of the coming step).
    """

    obs_dim: int
    action_dim: int
    adapted_dofs: Tuple[str, ...]
    action_low: Tuple[float, ...]
    action_high: Tuple[float, ...]
    obs_layout: Mapping[str, Tuple[int, int]]
    control_dt: float
    supports_adaptive_law: bool = False
    task_id: Optional[str] = None
    action_kind: str = "stiffness"
    action_map: str = "linear"
    f_ext_timing: str = "ended"

    def __post_init__(self) -> None:
        n = self.action_dim
        problems = []
        if self.action_kind not in ACTION_KINDS:
            problems.append(f"action_kind {self.action_kind!r} is not one of {ACTION_KINDS}")
        if self.action_map not in ACTION_MAPS:
            problems.append(f"action_map {self.action_map!r} is not one of {ACTION_MAPS}")
        if self.f_ext_timing not in F_EXT_TIMINGS:
            problems.append(f"f_ext_timing {self.f_ext_timing!r} is not one of {F_EXT_TIMINGS}")
        if self.action_map == "log" and not all(lo > 0 for lo in self.action_low):
            problems.append(f"a log action map needs positive lower bounds, got {self.action_low}")
        if self.obs_dim <= 0 or n <= 0:
            problems.append(f"obs_dim={self.obs_dim} and action_dim={n} must be positive")
        if len(self.adapted_dofs) != n:
            problems.append(f"{len(self.adapted_dofs)} adapted_dofs {self.adapted_dofs} for action_dim={n}")
        if len(self.action_low) != n or len(self.action_high) != n:
            problems.append(
                f"action bounds of lengths {len(self.action_low)}/{len(self.action_high)} "
                f"for action_dim={n}"
            )
        elif not all(0.0 <= lo < hi and math.isfinite(hi) for lo, hi in zip(self.action_low, self.action_high)):
            problems.append(
                f"action bounds must satisfy 0 <= low < high < inf, got "
                f"low={self.action_low}, high={self.action_high}"
            )
        for key, (start, stop) in self.obs_layout.items():
            if not 0 <= start < stop <= self.obs_dim:
                problems.append(f"obs_layout[{key!r}] = [{start}, {stop}) lies outside obs_dim={self.obs_dim}")
        if not (math.isfinite(self.control_dt) and self.control_dt > 0):
            problems.append(f"control_dt must be a positive number of seconds, got {self.control_dt}")
        if problems:
            raise ValueError("inconsistent env binding: " + "; ".join(problems))

    @classmethod
    def from_env(cls, env: gym.Env) -> "EnvBinding":
        """Read the binding from an env that follows the vilc env contract.

        Raises:
            ValueError: naming the first contract attribute the env lacks or breaks.
        """
        base = env.unwrapped
        bounds = action_bounds(base)
        missing = [
            attr
            for attr in ("obs_layout", "adapted_dofs", "stiffness_to_action", "action_to_stiffness")
            if not hasattr(base, attr)
        ] + ([] if bounds is not None else ["action_low", "action_high"])
        if missing:
            raise ValueError(f"{type(base).__name__} lacks {missing} required by the vilc env contract")
        obs_space, act_space = env.observation_space, env.action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"observation space must be a 1-D Box, got {obs_space}")
        if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
            raise ValueError(f"action space must be a 1-D Box, got {act_space}")
        layout = {}
        for key, part in base.obs_layout.items():
            start, stop, step = part.indices(obs_space.shape[0])
            if step != 1:
                raise ValueError(f"obs_layout[{key!r}] must be a contiguous slice, got {part}")
            layout[str(key)] = (int(start), int(stop))
        spec = getattr(env, "spec", None)
        binding = cls(
            obs_dim=int(obs_space.shape[0]),
            action_dim=int(act_space.shape[0]),
            adapted_dofs=tuple(str(d) for d in base.adapted_dofs),
            action_low=tuple(float(k) for k in np.ravel(bounds[0])),
            action_high=tuple(float(k) for k in np.ravel(bounds[1])),
            obs_layout=layout,
            control_dt=float(getattr(base, "control_dt", 0.1)),
            supports_adaptive_law=bool(getattr(base, "supports_adaptive_law", False)),
            task_id=spec.id if spec is not None else None,
            action_kind=str(getattr(base, "action_kind", "stiffness")),
            action_map=str(getattr(base, "action_map", "linear")),
            f_ext_timing=str(getattr(base, "f_ext_timing", "ended")),
        )
        binding._check_action_map(base)
        return binding

    def _check_action_map(self, base: Any) -> None:
        """Agents replicate the env's stiffness <-> action map to act without an env;
        make sure that map is the (linear or log) one the binding records."""
        k_min, k_max = np.asarray(self.action_low), np.asarray(self.action_high)
        mid = np.sqrt(k_min * k_max) if self.action_map == "log" else 0.5 * (k_min + k_max)
        for k, a in ((k_min, -1.0), (k_max, 1.0), (mid, 0.0)):
            got = np.asarray(base.stiffness_to_action(k), dtype=float)
            if got.shape != k.shape or not np.allclose(got, a, atol=1e-5):
                raise ValueError(
                    f"env.stiffness_to_action({k.tolist()}) = {got.tolist()}, expected {a}: "
                    f"the stiffness map is not the {self.action_map} [-1, 1] -> [K_min, K_max] map of the contract"
                )

    def to_dict(self) -> Dict[str, Any]:
        data = dataclasses.asdict(self)
        data["obs_layout"] = {k: list(v) for k, v in self.obs_layout.items()}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "EnvBinding":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        missing = sorted(f.name for f in dataclasses.fields(cls)
                         if f.default is dataclasses.MISSING and f.name not in data)
        if unknown or missing:
            raise ValueError(f"env binding: unknown keys {unknown}, missing keys {missing}")
        return cls(
            obs_dim=int(data["obs_dim"]),
            action_dim=int(data["action_dim"]),
            adapted_dofs=tuple(data["adapted_dofs"]),
            action_low=tuple(float(k) for k in data["action_low"]),
            action_high=tuple(float(k) for k in data["action_high"]),
            obs_layout={str(k): (int(v[0]), int(v[1])) for k, v in data["obs_layout"].items()},
            control_dt=float(data["control_dt"]),
            supports_adaptive_law=bool(data.get("supports_adaptive_law", False)),
            task_id=data.get("task_id"),
            action_kind=str(data.get("action_kind", "stiffness")),
            action_map=str(data.get("action_map", "linear")),
            f_ext_timing=str(data.get("f_ext_timing", "ended")),
        )

    def differences(self, other: "EnvBinding") -> list:
        """Human-readable list of the ways ``other`` is incompatible with this binding."""
        diffs = []
        for name in ("obs_dim", "action_dim", "adapted_dofs", "action_kind", "action_map", "f_ext_timing"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if mine != theirs:
                diffs.append(f"{name} {mine} vs {theirs}")
        what, unit = ("stiffness", " N/m") if self.action_kind == "stiffness" else ("gain", "")
        if len(self.action_low) == len(other.action_low) and not (
            np.allclose(self.action_low, other.action_low)
            and np.allclose(self.action_high, other.action_high)
        ):
            diffs.append(
                f"{what} range [{list(self.action_low)}, {list(self.action_high)}] vs "
                f"[{list(other.action_low)}, {list(other.action_high)}]{unit}"
            )
        if dict(self.obs_layout) != dict(other.obs_layout):
            diffs.append(f"obs_layout {dict(self.obs_layout)} vs {dict(other.obs_layout)}")
        return diffs

    def obs_part(self, obs: np.ndarray, key: str) -> np.ndarray:
        """The named part of a flat observation (e.g. ``"f_ext"``, N, world frame)."""
        start, stop = self.obs_layout[key]
        return obs[start:stop]

    def non_translational_dofs(self) -> Tuple[str, ...]:
        """The adapted DoFs that are not world axes (e.g. rotations or force gains), in order."""
        return tuple(d for d in self.adapted_dofs if d not in TRANSLATIONAL_AXES)

    def axis_indices(self) -> Tuple[int, ...]:
        """World-axis index (x=0, y=1, z=2) of each adapted DoF.

        Raises:
            ValueError: if an adapted DoF is not translational (see :meth:`non_translational_dofs`).
        """
        other = self.non_translational_dofs()
        if other:
            raise ValueError(f"adapted DoFs {list(other)} are not translational")
        return tuple(TRANSLATIONAL_AXES.index(d) for d in self.adapted_dofs)

    def stiffness_to_action(self, stiffness: np.ndarray) -> np.ndarray:
        """Map stiffness (n,) in N/m (or gains) to the normalised action in [-1, 1] (clipped)."""
        return values_to_action(stiffness, np.asarray(self.action_low), np.asarray(self.action_high),
                                self.action_map).astype(np.float32)

    def action_to_stiffness(self, action: np.ndarray) -> np.ndarray:
        """Map a normalised action (n,) to stiffness in N/m (or gains)."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return action_to_values(a, np.asarray(self.action_low), np.asarray(self.action_high), self.action_map)


def env_name(env: gym.Env) -> str:
    """The env's registered id, or its class name if it has none (for messages)."""
    spec = getattr(env, "spec", None)
    return spec.id if spec is not None else type(env.unwrapped).__name__


__all__ = ["TRANSLATIONAL_AXES", "EnvBinding", "env_name"]
