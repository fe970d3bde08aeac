"""Backend-neutral logic of WaterFilling and WaterPouring: cup geometry, water accounting,
the spout schedule, the tilt profile, parameters and metrics.

The backends (:mod:`vilc_tasks.robosuite.tasks.water`, :mod:`vilc_tasks.maniskill.tasks.water`)
keep the simulator parts: the particles' bodies (a subclass of :class:`ParticleWaterBase`
providing ``positions()`` and ``release()``), reading the cup's geometry (a subclass of
:class:`CupGeometry`) and the scene. Their task classes mix in :class:`WaterFillingMixin` /
:class:`WaterPouringMixin`. No simulator is imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from vilc_tasks.specs.base import TABLE_TOP, CostWeights, TaskSpec
from vilc_tasks.specs.registry import TaskParams

WATER_FILLING = TaskSpec(name="WaterFilling", adapted_dofs=("z",), fixed_stiffness=(1000.0, 1000.0, 20.0), horizon=60,
                         extras=(("water_mass", 1),), cost=CostWeights(alpha_R=0.1))

WATER_POURING = TaskSpec(name="WaterPouring", adapted_dofs=("z",), fixed_stiffness=(1000.0, 1000.0, 300.0),
                         horizon=60, extras=(("water_mass", 1), ("tilt", 1)), cost=CostWeights(alpha_R=0.1))

#: collision bit of the water: spheres touch each other and the surfaces given this bit, never robot links
WATER_BIT = 2
SUCCESS_FRACTION = 0.8  # fraction of the water in the target cup counted as a successful pour
PARK_ORIGIN = np.array([3.0, 3.0, 1.0])  # m, world: where unreleased particles wait
WALL = 0.008  # m, wall thickness of the target cup
MOVE_TIME = 1.0  # s, stiff move to the pouring start pose during reset
#: the target cup's floor reaches this far into the table, so fast particles cannot pass through it
FLOOR_DEPTH = 0.03  # m
#: a spilled sphere that hits the ground from table height (4 m/s) can sink 2 cm into it for one
#: physics step before the contact pushes it back; deeper than this it has fallen through (lost)
FLOOR_MARGIN = 0.05  # m
POUR_XY = (0.09, 0.0)  # m, world: held cup floor centre during the pour (in front of the default Panda)
POUR_ORI_STIFFNESS = 100.0  # N m/rad, WaterPouring's orientation stiffness unless overridden
LATTICE_GAP = 0.001  # m, gap between the particles of the pouring start lattice and to the cup
START_JITTER = 0.0004  # m, half-width of the horizontal jitter of the lattice positions

Box = Tuple[np.ndarray, np.ndarray]


def tilt_rotation(theta: float) -> np.ndarray:
    """Rotation by ``theta`` (rad) about the world x axis: turns an upward opening towards -y."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def smooth_ramp(t: float, start: float, duration: float) -> float:
    """0 before ``start``, 1 after ``start + duration`` (s), a cosine blend in between."""
    s = min(max((t - start) / duration, 0.0), 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def in_box(points: np.ndarray, origin: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mask of ``points`` (n, 3; m, world) inside the box ``lo <= p <= hi`` of the frame (``origin``, ``R``)."""
    local = (points - origin) @ R
    return np.all((local >= lo) & (local <= hi), axis=1)


def park_position(i: int, n: int, radius: float) -> np.ndarray:
    """Parking place (m, world) of particle ``i`` of ``n`` of radius ``radius`` (m): a square
    lattice of pitch 3 r at ``PARK_ORIGIN``."""
    side = int(np.ceil(np.sqrt(n)))
    return PARK_ORIGIN + 3 * radius * np.array([i % side, i // side, 0.0])


def check_particles(n_particles: int, radius: float, density: float = 1000.0) -> None:
    """Raise ValueError unless ``n_particles`` is a positive integer, ``radius`` in [0.001, 0.02] m
    and ``density`` > 0 kg/m^3."""
    if int(n_particles) != n_particles or n_particles < 1:
        raise ValueError(f"n_particles must be a positive integer, got {n_particles}")
    if not 0.001 <= radius <= 0.02:
        raise ValueError(f"particle_radius must be in [0.001, 0.02] m, got {radius}")
    if not density > 0:
        raise ValueError(f"density must be > 0 kg/m^3, got {density}")


class ParticleWaterBase:
    """Water as ``n_particles`` free spheres of radius ``radius`` (m) and density ``density`` (kg/m^3);
    the simulator part (bodies, ``positions()``, ``release()``, ``park_all()``) is the backend's.

    Args:
        n_particles: number of spheres.
        radius: sphere radius (m), in [0.001, 0.02].
        density: water density (kg/m^3).
        friction: friction coefficient of the spheres.

    Raises:
        ValueError: on a non-positive or non-integer count, a radius out of range or a bad density.
    """

    def __init__(self, n_particles: int, radius: float, density: float = 1000.0, friction: float = 0.3) -> None:
        check_particles(n_particles, radius, density)
        self.n = int(n_particles)
        self.radius = float(radius)
        self.density = float(density)
        self.mass = float(density * 4.0 / 3.0 * np.pi * radius**3)  # kg per particle
        self.friction = float(friction)
        self.released = np.zeros(self.n, dtype=bool)

    @property
    def total_mass(self) -> float:
        """Mass of all the water (kg)."""
        return self.n * self.mass

    def _park_pos(self, i: int) -> np.ndarray:
        return park_position(i, self.n, self.radius)

    def positions(self) -> np.ndarray:
        """Particle centres (n, 3; m, world); read from the simulator by the backend."""
        raise NotImplementedError

    def release(self, idx: Any, pos: np.ndarray, vel: Optional[np.ndarray] = None) -> None:
        """Put particles ``idx`` at ``pos`` (k, 3; m, world) with velocity ``vel`` (k, 3; m/s),
        under gravity; the backend's."""
        raise NotImplementedError

    def n_lost(self) -> int:
        """Particles with a non-finite position or fallen through the floor (more than
        ``FLOOR_MARGIN`` below it): must always be 0."""
        p = self.positions()
        return int(np.sum(~np.all(np.isfinite(p), axis=1) | (p[:, 2] < -FLOOR_MARGIN)))


def cup_dimensions(floor_pos: np.ndarray, floor_size: np.ndarray, wall_pos: np.ndarray, wall_size: np.ndarray,
                   site_z: float) -> Tuple[float, float, float]:
    """Inner dimensions of the ``CupGripper`` cup from its ``cup_bottom`` and ``cup_wall_px`` box
    geoms (centre, half sizes; m, hand frame) and the height ``site_z`` (m) of the cup frame
    (robosuite's ``grip_site``, ManiSkill's TCP) in the same frame; the cup opens towards -z.

    Returns:
        (half_width, depth, floor_offset) (m): inner half width, floor to rim, floor surface
        above the cup frame.
    """
    floor_top = floor_pos[2] - floor_size[2]  # the cup opens towards -z of the hand frame
    half_width = float(abs(wall_pos[0] - floor_pos[0]) - wall_size[0])
    depth = float(floor_top - (wall_pos[2] - wall_size[2]))
    floor_offset = float(site_z - floor_top)
    return half_width, depth, floor_offset


class CupGeometry:
    """Inner volume of the held cup: the cup frame is the centre of the floor, the cup opens
    towards -z of that frame.

    Args:
        half_width: inner half width (m).
        depth: floor to rim (m).
        floor_offset: floor surface above the cup frame (m).
    """

    def __init__(self, half_width: float, depth: float, floor_offset: float) -> None:
        self.half_width, self.depth, self.floor_offset = float(half_width), float(depth), float(floor_offset)

    def contains(self, points: np.ndarray, pos: np.ndarray, R: np.ndarray, radius: float) -> np.ndarray:
        """Mask of sphere centres ``points`` (n, 3; m, world) of radius ``radius`` (m) inside the
        cup at ``pos``, ``R`` (cup frame pose, world)."""
        w, floor = self.half_width, -self.floor_offset  # local z grows downwards, out of the floor
        return in_box(points, pos, R, np.array([-w, -w, floor - self.depth]), np.array([w, w, floor + radius]))


def water_counts(points: np.ndarray, released: np.ndarray, radius: float, cup: CupGeometry, cup_pos: np.ndarray,
                 cup_rot: np.ndarray, target: Optional[Box] = None) -> Dict[str, int]:
    """Particle counts per place; see :class:`WaterAccounting`.

    Args:
        points: particle centres (n, 3; m, world).
        released: mask of released particles (n,).
        radius: particle radius (m).
        cup: the held cup's geometry, at ``cup_pos``, ``cup_rot`` (cup frame pose, world).
        target: world box (lo, hi; m) of the target cup, if any.

    Returns:
        ``n_in_cup``, ``n_in_target``, ``n_spilled``, ``n_airborne``, ``n_unreleased`` (sum n).
    """
    p, live = points, released
    n = len(released)
    held = live & cup.contains(p, cup_pos, cup_rot, radius)
    in_target = np.zeros(n, dtype=bool)
    if target is not None:
        in_target = live & ~held & in_box(p, np.zeros(3), np.eye(3), *target)
    rest = live & ~held & ~in_target
    spilled = rest & (p[:, 2] < TABLE_TOP + 3 * radius)
    return {
        "n_in_cup": int(held.sum()), "n_in_target": int(in_target.sum()), "n_spilled": int(spilled.sum()),
        "n_airborne": int((rest & ~spilled).sum()), "n_unreleased": int((~live).sum()),
    }


class WaterAccounting:
    """Where the water is: in the held cup, in a target cup, unreleased, spilled or airborne.

    A particle is *spilled* when it is released, in no cup and lies on the table or the
    floor (centre below ``TABLE_TOP + 3 r``); *airborne* particles are the rest (falling).
    The five counts always sum to N.

    Args:
        water: the particles (``positions()``, ``released``, ``radius``, ``n``).
        cup: the held cup's geometry.
        target: world box (lo, hi; m) of the target cup, if any.
    """

    def __init__(self, water: Any, cup: CupGeometry, target: Optional[Box] = None) -> None:
        self.water, self.cup, self.target = water, cup, target  # target: world box (lo, hi), m

    def counts(self, cup_pos: np.ndarray, cup_rot: np.ndarray) -> Dict[str, int]:
        """Particle counts for the held cup at ``cup_pos``, ``cup_rot`` (cup frame pose, world)."""
        w = self.water
        return water_counts(w.positions(), w.released, w.radius, self.cup, cup_pos, cup_rot, self.target)


def held_water_metrics(counts: Dict[str, int], particle_mass: float) -> Dict[str, float]:
    """The particle counts plus the held water mass ``water_mass`` (kg) for particles of
    ``particle_mass`` (kg)."""
    out: Dict[str, float] = dict(counts)
    out["water_mass"] = out["n_in_cup"] * particle_mass
    return out


def water_episode_metrics(core_metrics: Dict[str, float], water_metrics: Dict[str, float]) -> Dict[str, float]:
    """The core's episode metrics plus the pose deviation in mm and the final water metrics."""
    out = core_metrics
    out["mean_deviation_mm"] = 1000.0 * out["mean_deviation_m"]
    out["max_deviation_mm"] = 1000.0 * out["max_deviation_m"]
    out.update({k: float(v) for k, v in water_metrics.items()})
    return out


def kept_water(counts: Dict[str, float]) -> Dict[str, float]:
    """WaterFilling's outcome from the particle counts (:class:`WaterAccounting`):
    ``fraction_kept``, the share of the water that has landed (in the cup, a target cup or
    spilled) that is in the held cup, and ``success`` (1 when it is at least
    :data:`SUCCESS_FRACTION`, 0 when less or when nothing has landed)."""
    landed = counts["n_in_cup"] + counts["n_in_target"] + counts["n_spilled"]
    kept = float(counts["n_in_cup"]) / landed if landed else 0.0
    return {"fraction_kept": kept, "success": float(landed > 0 and kept >= SUCCESS_FRACTION)}


def target_cup_parts(inner: Sequence[float]) -> Dict[str, Tuple[Tuple[float, ...], Tuple[float, ...]]]:
    """Boxes of the static target cup of inner size ``inner`` = (x, y, height) (m): part name ->
    (centre offset from the floor centre, half size), m; walls ``WALL`` thick, floor ``FLOOR_DEPTH``
    thick."""
    ix, iy, h = inner[0] / 2, inner[1] / 2, inner[2]
    return {
        "floor": ((0, 0, -FLOOR_DEPTH / 2), (ix + WALL, iy + WALL, FLOOR_DEPTH / 2)),
        "wall_px": ((ix + WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
        "wall_nx": ((-ix - WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
        "wall_py": ((0, iy + WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
        "wall_ny": ((0, -iy - WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
    }


def target_inner_box(center: np.ndarray, inner: Sequence[float]) -> Box:
    """The target cup's inner volume (lo, hi; m, world) for its floor centre ``center`` (m, world)."""
    sx, sy, h = inner
    return center - [sx / 2, sy / 2, 0.0], center + [sx / 2, sy / 2, h]


def check_spout_height(spout_height: float, cup_depth: float, radius: float) -> None:
    """Raise ValueError unless the spout (m above the cup floor) clears the rim (``cup_depth``, m)
    by a particle diameter (``radius`` in m)."""
    if spout_height < cup_depth + 2 * radius:
        raise ValueError(f"spout_height must clear the cup rim ({cup_depth:.3f} m above the floor) "
                         f"by a particle diameter, got {spout_height} m")


@dataclass(frozen=True)
class WaterParams(TaskParams):
    """What both water tasks' parameters share: the particles."""

    n_particles: int = 100
    """number of water spheres."""
    particle_radius: float = 0.005
    """sphere radius (m), in [0.001, 0.02]; 1000 kg/m^3."""

    def __post_init__(self) -> None:
        check_particles(self.n_particles, self.particle_radius)


@dataclass(frozen=True)
class WaterFillingParams(WaterParams):
    """Parameters of WaterFilling (see the task cards)."""

    SPEC = WATER_FILLING

    flow_rate: float = 25.0
    """particles per second from the spout, > 0."""
    pour_start: float = 0.5
    """when the flow starts (s), >= 0."""
    spout_height: float = 0.15
    """spout above the cup floor (m); must clear the rim by a particle diameter."""
    spout_speed: float = 1.0
    """downward exit speed (m/s), > 0; spout_speed / flow_rate >= 2.5 particle radii."""
    spout_jitter: float = 0.01
    """half-width of the horizontal release offset (m), in [0, 0.04]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        numbers = self._numbers(positive=("flow_rate", "spout_speed"), non_negative=("pour_start",))
        if numbers["spout_speed"] / numbers["flow_rate"] < 2.5 * self.particle_radius:
            raise ValueError(f"flow_rate {self.flow_rate} particles/s is too high for spout_speed "
                             f"{self.spout_speed} m/s: consecutive particles would overlap "
                             f"(need spout_speed / flow_rate >= 5 r)")
        if not 0 <= self.spout_jitter <= 0.04:
            raise ValueError(f"spout_jitter must be in [0, 0.04] m, got {self.spout_jitter}")
        self._normalise(**numbers, spout_height=float(self.spout_height), spout_jitter=float(self.spout_jitter))


@dataclass(frozen=True)
class WaterPouringParams(WaterParams):
    """Parameters of WaterPouring (see the task cards)."""

    SPEC = WATER_POURING

    tilt_angle: float = float(np.radians(120.0))
    """final tilt about world x (rad), in (0, pi]."""
    tilt_start: float = 0.5
    """when the tilt starts (s), >= 0."""
    tilt_duration: float = 3.5
    """duration of the cosine-blended tilt (s), > 0."""
    pour_height: float = 0.2
    """cup floor above the table (m), in (target height + 0.02, 0.5)."""
    target_offset: float = 0.1
    """target cup's centre along the pour (-y) from ``POUR_XY`` (m)."""
    target_size: Tuple[float, float, float] = (0.12, 0.14, 0.06)
    """target cup's inner x, y, height (m), positive."""
    settle_time: float = 1.0
    """settling of the water in the cup before t = 0 (s), >= 0."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.tilt_angle <= np.pi:
            raise ValueError(f"tilt_angle must be in (0, pi] rad, got {self.tilt_angle}")
        numbers = self._numbers(positive=("tilt_duration",), non_negative=("tilt_start", "settle_time"))
        size = tuple(float(v) for v in self.target_size)
        if len(size) != 3 or min(size) <= 0:
            raise ValueError(f"target_size must be 3 positive lengths (m), got {self.target_size}")
        if not size[2] + 0.02 < self.pour_height < 0.5:
            raise ValueError(f"pour_height must be in (target height + 0.02, 0.5) m, got {self.pour_height}")
        self._normalise(**numbers, tilt_angle=float(self.tilt_angle), pour_height=float(self.pour_height),
                        target_offset=float(self.target_offset), target_size=size)

    def controller_defaults(self) -> Dict[str, Any]:
        """The orientation stiffness ``POUR_ORI_STIFFNESS`` (N m/rad)."""
        return {"ori_stiffness": POUR_ORI_STIFFNESS}


class WaterTaskMixin:
    """What both water tasks share over ``water`` (a :class:`ParticleWaterBase`), ``accounting``
    (:class:`WaterAccounting`) and ``core`` (the backend's task core); put it first in the bases."""

    water: ParticleWaterBase
    accounting: WaterAccounting
    core: Any
    #: the backend's particle class (a :class:`ParticleWaterBase`)
    PARTICLES: type

    def _configure(self) -> None:
        super()._configure()
        self.water = self.PARTICLES(self.n_particles, self.particle_radius)

    def water_metrics(self) -> Dict[str, float]:
        """Particle counts per place (see :class:`WaterAccounting`) and the held water mass (kg)."""
        st = self.core.arm.state
        return held_water_metrics(self.accounting.counts(st.pos, st.rot), self.water.mass)

    def task_info(self) -> Dict[str, Any]:
        """The base per-step info plus :meth:`water_metrics`."""
        return {**super().task_info(), **self.water_metrics()}

    def episode_metrics(self) -> Dict[str, float]:
        """Common episode metrics plus the deviation in mm and the final water metrics."""
        return water_episode_metrics(self.core.episode_metrics(), self.water_metrics())


class WaterFillingMixin(WaterTaskMixin):
    """WaterFilling's parameters, spout schedule and observation; the task provides ``water``,
    ``cup`` (:class:`CupGeometry`), ``accounting``, ``core`` and the episode time ``_t`` (s)."""

    cup: CupGeometry
    _t: float

    def _episode_start(self) -> None:
        self._start_flow()

    def episode_metrics(self) -> Dict[str, float]:
        """The water task's episode metrics plus :func:`kept_water`'s ``fraction_kept`` and
        ``success`` (the water kept in the cup)."""
        out = super().episode_metrics()
        out.update(kept_water(out))
        return out

    def _substep_hook(self) -> None:
        self._release_due()

    def _start_flow(self) -> None:
        """Episode start: release times (s) and horizontal offsets (m) of every particle, from the core's rng."""
        n = self.water.n
        self.release_times = self.pour_start + np.arange(n) / self.flow_rate
        self.release_offsets = self.core.rng.uniform(-self.spout_jitter, self.spout_jitter, (n, 2))
        self._next = 0

    def _release_due(self) -> None:
        """Release the particles whose release time has come by ``_t``, at the spout above the
        home pose, moving down at ``spout_speed``."""
        first = self._next
        while self._next < self.water.n and self._t >= self.release_times[self._next]:
            self._next += 1
        if self._next > first:
            idx = np.arange(first, self._next)
            spout = self.core.home_pos + np.array([0.0, 0.0, self.spout_height - self.cup.floor_offset])
            pos = spout + np.column_stack([self.release_offsets[idx], np.zeros(len(idx))])
            self.water.release(idx, pos, np.tile([0.0, 0.0, -self.spout_speed], (len(idx), 1)))

    def vilc_observation(self) -> np.ndarray:
        """The core's observation with the held ``water_mass`` (kg)."""
        return self.core.observation({"water_mass": [self.water_metrics()["water_mass"]]})


class WaterPouringMixin(WaterTaskMixin):
    """WaterPouring's parameters, start lattice, tilt profile, success, observation and metrics;
    the task provides ``water``, ``cup`` (:class:`CupGeometry`), ``accounting``, ``core`` and
    the episode time ``_t`` (s)."""

    POUR_XY = POUR_XY
    cup: CupGeometry
    _t: float
    start_ori: np.ndarray

    def _episode_start(self) -> None:
        self._fill_cup()

    def _substep_hook(self) -> None:
        self._set_tilt_reference()

    def _target_center(self) -> np.ndarray:
        """Floor centre of the target cup (m, world): ``target_offset`` along -y from ``POUR_XY``."""
        x, y = self.POUR_XY
        return np.array([x, y - self.target_offset, TABLE_TOP + WALL])

    def _lattice(self) -> np.ndarray:
        """Start positions of the particles in the cup frame (n, 3; m): square layers on the floor.

        Raises:
            ValueError: when the particles do not fit in the cup.
        """
        r = self.water.radius
        gap = LATTICE_GAP
        pitch = 2 * r + gap
        per_row = int((2 * (self.cup.half_width - r - gap)) // pitch) + 1
        idx = np.arange(self.water.n)
        layer, row, col = idx // per_row**2, (idx % per_row**2) // per_row, idx % per_row
        height = r + gap + layer * pitch  # above the floor
        if height.max() > self.cup.depth - r:
            raise ValueError(f"{self.water.n} particles of radius {r} m do not fit in the cup "
                             f"({per_row**2} per layer, {self.cup.depth:.3f} m deep)")
        offset = (per_row - 1) * pitch / 2
        return np.column_stack([col * pitch - offset, row * pitch - offset, -self.cup.floor_offset - height])

    def _fill_cup(self) -> None:
        """Episode start: a stiff ``MOVE_TIME`` move to the pouring pose, the water released on the
        jittered ``lattice`` in the cup, ``settle_time`` of settling; sets ``start_ori``."""
        core = self.core
        arm = core.arm
        start = np.array([*self.POUR_XY, TABLE_TOP + self.pour_height - self.cup.floor_offset])
        core.settle(MOVE_TIME, target=start)
        jitter = core.rng.uniform(-START_JITTER, START_JITTER, self.lattice.shape) * [1.0, 1.0, 0.0]
        st = arm.state
        self.water.release(np.arange(self.water.n), st.pos + (self.lattice + jitter) @ st.rot.T)
        core.settle(self.settle_time)
        self.start_ori = arm.goal_ori.copy()

    def reference_tilt(self, t: float) -> float:
        """Commanded tilt (rad) at episode time ``t`` (s)."""
        return self.tilt_angle * smooth_ramp(t, self.tilt_start, self.tilt_duration)

    def _set_tilt_reference(self) -> None:
        """Reference of time ``_t``: the home position, the start orientation tilted by :meth:`reference_tilt`."""
        self.core.arm.set_reference(self.core.home_pos, tilt_rotation(self.reference_tilt(self._t)) @ self.start_ori)

    def tilt(self) -> float:
        """Measured tilt of the cup (rad): angle between its opening and the vertical."""
        return float(np.arccos(np.clip(-self.core.arm.state.rot[2, 2], -1.0, 1.0)))

    def water_metrics(self) -> Dict[str, float]:
        """Counts, held water mass (kg), fraction of the water in the target cup and tilt (rad)."""
        out = super().water_metrics()
        out["fraction_in_target"] = out["n_in_target"] / self.water.n
        out["tilt"] = self.tilt()
        return out

    def task_info(self) -> Dict[str, Any]:
        """The water task's info plus ``is_success`` (fraction in target >= ``SUCCESS_FRACTION``)."""
        info = super().task_info()
        info["is_success"] = info["fraction_in_target"] >= SUCCESS_FRACTION
        return info

    def _check_success(self) -> bool:
        return self.water_metrics()["fraction_in_target"] >= SUCCESS_FRACTION

    def vilc_observation(self) -> np.ndarray:
        """The core's observation with the held ``water_mass`` (kg) and the measured ``tilt`` (rad)."""
        m = self.water_metrics()
        return self.core.observation({"water_mass": [m["water_mass"]], "tilt": [m["tilt"]]})

    def episode_metrics(self) -> Dict[str, float]:
        """The water task's episode metrics plus ``success`` (0 / 1)."""
        out = super().episode_metrics()
        out["success"] = float(self._check_success())
        return out
