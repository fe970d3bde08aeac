"""Controller configurations: strict dataclasses and their shipped JSON files.

Every field carries its unit. ``from_dict`` rejects unknown keys with a message
that names the offending key and the valid ones, so a misspelt setting never
passes silently (robosuite's ``**kwargs`` sink is the anti-pattern avoided here).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple, Type, TypeVar

from vilc_tasks.checks import ConfigError, check_known_keys

CONFIG_DIR = Path(__file__).parent / "configs"
AXES: Tuple[str, ...] = ("x", "y", "z")

T = TypeVar("T", bound="StrictConfig")


def _as_vec3(value: Any, name: str) -> Tuple[float, float, float]:
    if isinstance(value, (int, float)):
        vals = (float(value),) * 3
    else:
        vals = tuple(float(v) for v in value)
    if len(vals) != 3:
        raise ConfigError(f"{name} must be a number or 3 numbers (x, y, z), got {value!r}")
    if not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return vals  # type: ignore[return-value]


def _delta_scale(value: Any) -> Tuple[float, float]:
    vals = tuple(float(v) for v in value)
    if len(vals) != 2 or min(vals) <= 0:
        raise ConfigError(f"delta_scale must be two positive numbers (m, rad), got {value!r}")
    return vals  # type: ignore[return-value]


@dataclass
class StrictConfig:
    """Base for configs: construction from a mapping refuses unknown keys."""

    @classmethod
    def from_dict(cls: Type[T], data: Mapping[str, Any]) -> T:
        check_known_keys(cls.__name__, data, sorted(f.name for f in dataclasses.fields(cls)), what="key")
        return cls(**data)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class LawConfig(StrictConfig):
    """Base of an arm law's config: what its action sets and how a task's spec bounds it.

    A law's action is ``[pose increment (6, "delta" reference only), parameters]``. The
    parameters are the stiffness of the adapted axes (``GAINS`` empty) or the gains named by
    ``GAINS``, each bounded by the field ``<gain>_bounds`` and defaulting to the field ``<gain>``.
    Every subclass has the field ``reference`` ("task" or "delta").
    """

    #: names of the gains the action sets (empty: it sets the adapted axes' stiffness)
    GAINS: ClassVar[Tuple[str, ...]] = ()

    @property
    def pose_dim(self) -> int:
        """Number of leading action entries that command the pose reference."""
        return 0 if self.reference == "task" else 6  # type: ignore[attr-defined]

    def gain_bounds(self) -> Tuple[Tuple[float, float], ...]:
        """(low, high) of each of ``GAINS`` (their own units)."""
        return tuple(tuple(getattr(self, f"{g}_bounds")) for g in self.GAINS)

    def default_gains(self) -> Tuple[float, ...]:
        """The configured value of each of ``GAINS``, used until an action sets them."""
        return tuple(float(getattr(self, g)) for g in self.GAINS)

    @classmethod
    def spec_fields(cls, spec: Any) -> Dict[str, Any]:
        """The config fields a task spec (:class:`~vilc_tasks.specs.base.TaskSpec`) implies: the
        bounds of what its action sets, and the stiffness (N/m) of the axes it does not set."""
        if cls.GAINS:
            out: Dict[str, Any] = {}
        else:
            out = dict(adapted_dofs=list(spec.adapted_dofs), stiffness_min=spec.k_min, stiffness_max=spec.k_max)
        if "stiffness" in {f.name for f in dataclasses.fields(cls)}:
            out["stiffness"] = list(spec.fixed_stiffness)
        out.update({f"{g}_bounds": list(b) for g, b in zip(cls.GAINS, spec.action_bounds)})
        return out


@dataclass
class TankConfig(StrictConfig):
    """Energy tank that pays for stiffness increases (passivity, SPEC 1.4).

    Attributes:
        initial: initial tank energy (J).
        floor: energy the tank may never go below (J).
        ceiling: maximum stored energy (J); dissipated power beyond it is discarded.
    """

    initial: float = 2.0
    floor: float = 0.05
    ceiling: float = 5.0

    def __post_init__(self) -> None:
        for name in ("initial", "floor", "ceiling"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"TankConfig.{name} must be finite and >= 0, got {v}")
        if not self.floor <= self.initial <= self.ceiling:
            raise ConfigError(
                f"TankConfig needs floor <= initial <= ceiling, got {self.floor}, {self.initial}, {self.ceiling}"
            )


@dataclass
class VICConfig(LawConfig):
    """Force-based Cartesian variable impedance control with inertia shaping (SPEC 1.1).

    Attributes:
        adapted_dofs: translational axes whose stiffness the action sets, subset of ("x", "y", "z").
        stiffness_min: lower stiffness bound per axis (N/m).
        stiffness_max: upper stiffness bound per axis (N/m).
        stiffness: stiffness of the axes that are not adapted, and initial value of the adapted ones (N/m).
        mass: desired apparent mass M per axis (kg); damping is D = 2 sqrt(K M).
        ori_stiffness: fixed orientation stiffness (N m / rad).
        ori_inertia: desired rotational inertia (kg m^2); rotational damping is critical.
        fext_feedback: use the sensed wrench (inertia shaping). Without it the stiffness is not in N/m.
        nullspace_kp: joint-space posture gain of the nullspace term (1/s^2).
        control_rate: rate of the low-level control loop (Hz): the impedance law, the Jacobian and
            inertias are evaluated at this rate and the torques are held in between (SPEC: VIC at
            100 Hz, simulation faster). The wrist wrench is still read every simulation step, so
            impact peaks are not missed. A rate at or above the simulation rate updates every step.
        reference: where the pose reference comes from: "task" (set by the environment through
            ``set_reference``; the action is stiffness only) or "delta" (the action starts with a 6-D
            world-frame pose increment [dx, dy, dz, drx, dry, drz] applied to the held reference, then
            the stiffness). The reference is held in the world frame: it never re-anchors to the
            achieved pose, so a constant push gives a constant deflection.
        delta_scale: pose increment per unit action in "delta" mode (m, rad).
        tank: energy-tank settings; None disables the tank.
    """

    adapted_dofs: Tuple[str, ...] = ("x", "y", "z")
    stiffness_min: Any = 20.0
    stiffness_max: Any = 2000.0
    stiffness: Any = 300.0
    mass: Any = 1.0
    ori_stiffness: float = 50.0
    ori_inertia: float = 0.1
    fext_feedback: bool = True
    nullspace_kp: float = 10.0
    control_rate: float = 100.0
    reference: str = "delta"
    delta_scale: Tuple[float, float] = (0.02, 0.1)
    tank: Optional[TankConfig] = None

    def __post_init__(self) -> None:
        self.adapted_dofs = tuple(self.adapted_dofs)
        bad = [d for d in self.adapted_dofs if d not in AXES]
        if bad or len(set(self.adapted_dofs)) != len(self.adapted_dofs):
            raise ConfigError(f"adapted_dofs must be distinct names from {AXES}, got {self.adapted_dofs!r}")
        self.adapted_dofs = tuple(a for a in AXES if a in self.adapted_dofs)
        self.stiffness_min = _as_vec3(self.stiffness_min, "stiffness_min")
        self.stiffness_max = _as_vec3(self.stiffness_max, "stiffness_max")
        self.stiffness = _as_vec3(self.stiffness, "stiffness")
        self.mass = _as_vec3(self.mass, "mass")
        for i, ax in enumerate(AXES):
            lo, hi = self.stiffness_min[i], self.stiffness_max[i]
            if lo < 0:
                raise ConfigError(f"stiffness_min[{ax}] must be >= 0 N/m, got {lo}")
            if lo > hi:
                raise ConfigError(f"stiffness_min[{ax}]={lo} exceeds stiffness_max[{ax}]={hi} (N/m)")
            if not lo <= self.stiffness[i] <= hi:
                raise ConfigError(f"stiffness[{ax}]={self.stiffness[i]} outside [{lo}, {hi}] N/m")
            if self.mass[i] <= 0:
                raise ConfigError(f"mass[{ax}] must be > 0 kg, got {self.mass[i]}")
        for name in ("ori_stiffness", "ori_inertia", "control_rate"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"{name} must be finite and > 0, got {v}")
        if not math.isfinite(self.nullspace_kp) or self.nullspace_kp < 0:
            raise ConfigError(f"nullspace_kp must be >= 0, got {self.nullspace_kp}")
        if self.reference not in ("task", "delta"):
            raise ConfigError(f"reference must be 'task' or 'delta', got {self.reference!r}")
        self.delta_scale = _delta_scale(self.delta_scale)
        if isinstance(self.tank, Mapping):
            self.tank = TankConfig.from_dict(self.tank)

    @property
    def adapted_index(self) -> Tuple[int, ...]:
        """Indices (0=x, 1=y, 2=z) of the adapted axes."""
        return tuple(AXES.index(a) for a in self.adapted_dofs)


@dataclass
class VICForceConfig(VICConfig):
    """VIC in force-tracking mode along z with the adaptive law (SPEC 1.2).

    The action sets (gamma_P, gamma_D), normalised in [-1, 1] and mapped
    log-uniformly to their bounds; stiffness and damping on z then adapt online.

    Attributes:
        desired_force: contact force to track along -z, i.e. pushing down (N).
        gamma_p_bounds: bounds of gamma_P (m^2 s; larger = slower adaptation).
        gamma_d_bounds: bounds of gamma_D (m^2/s).
        gamma_p, gamma_d: values used when the action does not set them.
        damping_bounds: bounds on the adapted z damping (N s/m).
    """

    GAINS: ClassVar[Tuple[str, ...]] = ("gamma_p", "gamma_d")
    adapted_dofs: Tuple[str, ...] = ()
    desired_force: float = 3.0
    gamma_p_bounds: Tuple[float, float] = (1e-5, 1e-1)
    gamma_d_bounds: Tuple[float, float] = (1e-3, 1.0)
    gamma_p: float = 3e-4
    gamma_d: float = 5e-2
    damping_bounds: Tuple[float, float] = (1.0, 200.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("gamma_p_bounds", "gamma_d_bounds", "damping_bounds"):
            lo, hi = (float(v) for v in getattr(self, name))
            if lo <= 0 or lo > hi:
                raise ConfigError(f"{name} must satisfy 0 < low <= high, got {(lo, hi)}")
            setattr(self, name, (lo, hi))
        for name, bounds in (("gamma_p", self.gamma_p_bounds), ("gamma_d", self.gamma_d_bounds)):
            v = getattr(self, name)
            if not bounds[0] <= v <= bounds[1]:
                raise ConfigError(f"{name}={v} outside its bounds {bounds}")


@dataclass
class HFMCConfig(LawConfig):
    """Hybrid force/motion control: force along z, motion on x, y, rx, ry, rz (SPEC 1.3).

    The action sets (K_lambda, D_lambda), normalised in [-1, 1] and mapped
    log-uniformly to their bounds.

    Attributes:
        desired_force: contact force to track, pushing down along -z (N).
        env_stiffness: assumed environment stiffness along z (N/m), C = 1 / env_stiffness.
        k_lambda, d_lambda: force PD gains (1/s^2, 1/s).
        k_lambda_bounds, d_lambda_bounds: bounds when the action sets them.
        k_i: integral gain on the force error (1/s^3); 0 is the thesis's faithful default.
        motion_stiffness: motion PD stiffness on x, y (1/s^2).
        ori_stiffness: motion PD stiffness on rx, ry, rz (1/s^2).
        nullspace_kp: joint-space posture gain (1/s^2).
        control_rate: low-level control rate (Hz), torques held in between (see VICConfig).
        reference: "task" or "delta" (see VICConfig).
        delta_scale: pose increment per unit action in "delta" mode (m, rad).
    """

    GAINS: ClassVar[Tuple[str, ...]] = ("k_lambda", "d_lambda")
    desired_force: float = 3.0
    env_stiffness: float = 5000.0
    k_lambda: float = 100.0
    d_lambda: float = 20.0
    k_lambda_bounds: Tuple[float, float] = (1.0, 2000.0)
    d_lambda_bounds: Tuple[float, float] = (0.5, 200.0)
    k_i: float = 0.0
    motion_stiffness: float = 400.0
    ori_stiffness: float = 400.0
    nullspace_kp: float = 10.0
    control_rate: float = 100.0
    reference: str = "delta"
    delta_scale: Tuple[float, float] = (0.02, 0.1)

    def __post_init__(self) -> None:
        for name in ("env_stiffness", "k_lambda", "d_lambda", "motion_stiffness", "ori_stiffness", "control_rate"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"{name} must be finite and > 0, got {v}")
        if not math.isfinite(self.k_i) or self.k_i < 0:
            raise ConfigError(f"k_i must be >= 0, got {self.k_i}")
        for name in ("k_lambda_bounds", "d_lambda_bounds"):
            lo, hi = (float(v) for v in getattr(self, name))
            if lo <= 0 or lo > hi:
                raise ConfigError(f"{name} must satisfy 0 < low <= high, got {(lo, hi)}")
            setattr(self, name, (lo, hi))
        if self.reference not in ("task", "delta"):
            raise ConfigError(f"reference must be 'task' or 'delta', got {self.reference!r}")
        self.delta_scale = _delta_scale(self.delta_scale)
