"""WaterFilling and WaterPouring on ManiSkill: particle water poured into, and out of, a cup held compliantly.

The twins of :mod:`vilc_tasks.robosuite.tasks.water`. Water is a set of small rigid spheres
(:class:`ParticleWater`, SAPIEN dynamic actors), so impacts, sloshing and outflow are
physical and the wrist senses the water's weight through contacts with the cup link
``vilc_cup`` of :class:`~vilc_tasks.maniskill.agents.PandaCup`.

PhysX settings (measured, see the task cards): physics at ``SIM_FREQ_WATER`` = 200 Hz
(the law's 100 Hz control rate divides it, as robosuite's 500 Hz),
``contact_offset`` 0.002 m (ManiSkill's 0.02 m makes every sphere pair a contact),
4 solver position iterations; sphere-sphere collisions stay on. The held cup's shapes and
the target cup get a larger contact offset (``WET_CONTACT_OFFSET``) so that fast particles
(about 2 m/s, 10 mm per 200 Hz step) are caught by a contact before they reach a wall instead
of passing through it. Water collides only with shapes carrying ``WATER_BIT`` (the cup link,
the table, the ground, the target cup), never with the other robot links.

PhysX keeps history across resets (contact caches, pair order), so a reset in a used scene
does not repeat an episode bit for bit; the water tasks therefore rebuild the scene at every
reset (ManiSkill ``reconfiguration_freq=1``, about 0.2 s), which makes the same seed give the
same episode.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import sapien
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.types import SceneConfig

from vilc_tasks.core import TABLE_TOP
from vilc_tasks.maniskill.agents import PandaCup
from vilc_tasks.maniskill.scene import VilcManiSkillEnv
from vilc_tasks.specs.tasks import WATER_FILLING, WATER_POURING

#: physics rate of the water tasks (Hz); the cup's sag under the water matches W / K at it
SIM_FREQ_WATER = 200
#: PhysX scene settings of the water tasks
CONTACT_OFFSET = 0.002  # m
SOLVER_POSITION_ITERATIONS = 4
ENHANCED_DETERMINISM = False
#: contact offset (m) of the surfaces water falls onto fast (held cup, target cup)
WET_CONTACT_OFFSET = 0.01
#: collision bit of the water: spheres touch each other and the surfaces given this bit, never robot links
WATER_BIT = 2
SUCCESS_FRACTION = 0.8  # fraction of the water in the target cup counted as a successful pour
PARK_ORIGIN = np.array([3.0, 3.0, 1.0])  # m, world: where unreleased particles wait
WALL = 0.008  # m, wall thickness of the target cup
MOVE_TIME = 1.0  # s, stiff move to the pouring start pose during reset
#: the target cup's floor reaches this far into the table, so fast particles cannot pass through it
FLOOR_DEPTH = 0.03  # m
WATER_COLOR = (0.2, 0.45, 0.9, 1.0)
CUP_XML = Path(__file__).resolve().parents[2] / "assets" / "grippers" / "cup_gripper.xml"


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


def add_water_bit(actor_or_link: Any, contact_offset: Optional[float] = None) -> None:
    """Let the water collide with every collision shape of a ManiSkill actor or link (and set
    their contact offset, m, when given)."""
    for body in actor_or_link._bodies:
        for shape in body.get_collision_shapes():
            g = list(shape.get_collision_groups())
            shape.set_collision_groups([g[0] | WATER_BIT, g[1] | WATER_BIT, g[2], g[3]])
            if contact_offset is not None:
                shape.set_contact_offset(contact_offset)


class ParticleWater:
    """Water as ``n_particles`` free spheres of radius ``radius`` (m) and density ``density`` (kg/m^3).

    :meth:`build` adds the spheres to a ManiSkill scene. Unreleased particles are *parked*:
    kinematic, at rest far from the scene on a lattice of pitch 3 r, so they cost almost
    nothing and touch nothing. Mass is conserved by construction (actors are never added or
    removed after the scene is built); :meth:`n_lost` counts particles that left the world
    (non-finite or below the floor).

    Args:
        n_particles: number of spheres.
        radius: sphere radius (m).
        density: water density (kg/m^3).
        friction: static and dynamic friction coefficient of the spheres.
    """

    def __init__(self, n_particles: int, radius: float, density: float = 1000.0, friction: float = 0.3) -> None:
        if int(n_particles) != n_particles or n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {n_particles}")
        if not 0.001 <= radius <= 0.02:
            raise ValueError(f"particle_radius must be in [0.001, 0.02] m, got {radius}")
        if not density > 0:
            raise ValueError(f"density must be > 0 kg/m^3, got {density}")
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

    # --- scene building ----------------------------------------------------------------------
    def build(self, scene: Any) -> None:
        """Add the spheres to the ManiSkill ``scene`` (parked) and bind them."""
        material = sapien.pysapien.physx.PhysxMaterial(self.friction, self.friction, 0.0)
        visual = sapien.render.RenderMaterial(base_color=list(WATER_COLOR))
        self.actors: List[Any] = []
        for i in range(self.n):
            b = scene.create_actor_builder()
            b.add_sphere_collision(radius=self.radius, material=material, density=self.density)
            b.add_sphere_visual(radius=self.radius, material=visual)
            b.initial_pose = sapien.Pose(p=list(self._park_pos(i)))
            self.actors.append(b.build(name=f"water{i}"))
        self.bodies = [a._bodies[0] for a in self.actors]
        self.entities = [a._objs[0] for a in self.actors]
        for body in self.bodies:
            body.set_mass(self.mass)  # exactly the robosuite particle mass
            for shape in body.get_collision_shapes():
                shape.set_collision_groups([WATER_BIT, WATER_BIT, 0, 0])
                shape.set_contact_offset(CONTACT_OFFSET)
        self.released = np.zeros(self.n, dtype=bool)

    def _park_pos(self, i: int) -> np.ndarray:
        side = int(np.ceil(np.sqrt(self.n)))
        return PARK_ORIGIN + 3 * self.radius * np.array([i % side, i // side, 0.0])

    # --- simulation ----------------------------------------------------------------------------
    def park_all(self) -> None:
        """Move every particle to its parking place, at rest and kinematic."""
        for i, (body, ent) in enumerate(zip(self.bodies, self.entities)):
            if not body.kinematic:
                body.set_linear_velocity([0.0, 0.0, 0.0])
                body.set_angular_velocity([0.0, 0.0, 0.0])
                body.kinematic = True
            ent.set_pose(sapien.Pose(p=self._park_pos(i)))
            body.kinematic_target = sapien.Pose(p=self._park_pos(i))
        self.released[:] = False

    def release(self, idx: Any, pos: np.ndarray, vel: Optional[np.ndarray] = None) -> None:
        """Put particles ``idx`` at ``pos`` (k, 3; m, world) with linear velocity ``vel`` (k, 3; m/s),
        dynamic under gravity."""
        idx = np.atleast_1d(idx)
        pos = np.asarray(pos, dtype=float).reshape(len(idx), 3)
        vel = np.zeros((len(idx), 3)) if vel is None else np.asarray(vel, dtype=float).reshape(len(idx), 3)
        for i, p, v in zip(idx, pos, vel):
            body = self.bodies[i]
            body.kinematic = False
            self.entities[i].set_pose(sapien.Pose(p=p))
            body.set_linear_velocity(v)
            body.set_angular_velocity([0.0, 0.0, 0.0])
            body.wake_up()
        self.released[idx] = True

    def positions(self) -> np.ndarray:
        """Particle centres (n, 3; m, world)."""
        return np.array([e.pose.p for e in self.entities], dtype=float)

    def n_lost(self) -> int:
        """Particles with a non-finite position or below the floor: must always be 0."""
        p = self.positions()
        return int(np.sum(~np.all(np.isfinite(p), axis=1) | (p[:, 2] < -self.radius)))


class HeldCup:
    """Inner volume of the ``vilc_cup`` cup, read from the gripper XML the URDF is made from.

    The TCP (``panda_hand_tcp``, robosuite's ``grip_site``) is the centre of the floor; the cup
    opens towards -z of that frame.
    """

    def __init__(self, xml: Path = CUP_XML) -> None:
        root = ET.parse(xml).getroot()

        def geom(name: str) -> Tuple[np.ndarray, np.ndarray]:
            g = root.find(f".//geom[@name='{name}']")
            return np.array(g.get("pos").split(), float), np.array(g.get("size").split(), float)

        (floor_pos, floor_size), (wall_pos, wall_size) = geom("cup_bottom"), geom("cup_wall_px")
        site_z = float(root.find(".//body[@name='eef']").get("pos").split()[2])
        floor_top = floor_pos[2] - floor_size[2]  # the cup opens towards -z of the hand frame
        self.half_width = float(abs(wall_pos[0] - floor_pos[0]) - wall_size[0])  # m
        self.depth = float(floor_top - (wall_pos[2] - wall_size[2]))  # m, floor to rim
        self.floor_offset = float(site_z - floor_top)  # m, floor surface above the TCP (cup level)

    def contains(self, points: np.ndarray, pos: np.ndarray, R: np.ndarray, radius: float) -> np.ndarray:
        """Mask of sphere centres ``points`` inside the cup at ``pos``, ``R`` (TCP pose)."""
        w, floor = self.half_width, -self.floor_offset  # local z grows downwards, out of the floor
        return in_box(points, pos, R, np.array([-w, -w, floor - self.depth]), np.array([w, w, floor + radius]))


class WaterAccounting:
    """Where the water is: in the held cup, in a target cup, unreleased, spilled or airborne.

    A particle is *spilled* when it is released, in no cup and lies on the table or the
    floor (centre below ``TABLE_TOP + 3 r``); *airborne* particles are the rest (falling).
    The five counts always sum to N.
    """

    def __init__(self, water: ParticleWater, cup: HeldCup,
                 target: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> None:
        self.water, self.cup, self.target = water, cup, target  # target: world box (lo, hi), m

    def counts(self, cup_pos: np.ndarray, cup_rot: np.ndarray) -> Dict[str, int]:
        """Particle counts for the held cup at ``cup_pos``, ``cup_rot`` (TCP pose, world)."""
        w = self.water
        p = w.positions()
        live = w.released
        held = live & self.cup.contains(p, cup_pos, cup_rot, w.radius)
        target = np.zeros(w.n, dtype=bool)
        if self.target is not None:
            target = live & ~held & in_box(p, np.zeros(3), np.eye(3), *self.target)
        rest = live & ~held & ~target
        spilled = rest & (p[:, 2] < TABLE_TOP + 3 * w.radius)
        return {
            "n_in_cup": int(held.sum()), "n_in_target": int(target.sum()), "n_spilled": int(spilled.sum()),
            "n_airborne": int((rest & ~spilled).sum()), "n_unreleased": int((~live).sum()),
        }


class _WaterEnv(VilcManiSkillEnv):
    """What both water tasks share: the cup agent, the PhysX settings, the water and its metrics."""

    AGENT = PandaCup
    CONTROLLER = "vic"

    water: ParticleWater
    accounting: WaterAccounting

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # PhysX keeps history across resets (contact caches, pair order): the same seed gives the
        # same episode only in a fresh scene, so the scene is rebuilt at every reset (~0.2-0.4 s)
        kwargs.setdefault("reconfiguration_freq", 1)
        super().__init__(*args, **kwargs)

    def _scene_config(self) -> SceneConfig:
        return SceneConfig(contact_offset=CONTACT_OFFSET, solver_position_iterations=SOLVER_POSITION_ITERATIONS,
                           enable_enhanced_determinism=ENHANCED_DETERMINISM)

    def _load_objects(self, options: dict) -> None:
        add_water_bit(self.agent.robot.links_map["vilc_cup"], WET_CONTACT_OFFSET)
        add_water_bit(self.table)
        add_water_bit(self.ground)
        self._load_task_objects()
        self.water.build(self.scene)

    def _load_task_objects(self) -> None:
        """Extra static objects (hook)."""

    def _init_objects(self, options: dict) -> None:
        self.water.park_all()

    def water_metrics(self) -> Dict[str, float]:
        """Particle counts per place (see :class:`WaterAccounting`) and the held water mass (kg)."""
        st = self.core.arm.state
        out: Dict[str, float] = dict(self.accounting.counts(st.pos, st.rot))
        out["water_mass"] = out["n_in_cup"] * self.water.mass
        return out

    def task_info(self) -> Dict[str, Any]:
        return {**super().task_info(), **self.water_metrics()}

    def episode_metrics(self) -> Dict[str, float]:
        """Common episode metrics plus the deviation in mm and the final water metrics."""
        out = self.core.episode_metrics()
        out["mean_deviation_mm"] = 1000.0 * out["mean_deviation_m"]
        out["max_deviation_mm"] = 1000.0 * out["max_deviation_m"]
        out.update({k: float(v) for k, v in self.water_metrics().items()})
        return out


@register_env("VILC-WaterFilling-v1", max_episode_steps=WATER_FILLING.horizon)
class WaterFillingEnv(_WaterEnv):
    """**Task card - WaterFilling** (thesis ch. 10 task c; ManiSkill / SAPIEN)

    The twin of :class:`vilc_tasks.robosuite.tasks.water.WaterFilling`.

    **Overview**: the arm (:class:`~vilc_tasks.maniskill.agents.PandaCup`, control mode
    ``"vic"``) holds an empty cup (link ``vilc_cup``, inner 0.118 m square, rim 0.079 m above
    the floor; TCP ``panda_hand_tcp`` at the floor centre) compliantly, K_z at its minimum at
    rest. Water (``n_particles`` spheres) runs from a spout ``spout_height`` above the cup at
    ``flow_rate`` particles/s from ``pour_start``. The agent raises K_z just enough to hold
    the initial pose under the growing weight.

    **Adapted stiffness**: K_z in [20, 2000] N/m (starts at 20); K_x = K_y = 1000 N/m,
    orientation fixed.

    **Parameters**: ``n_particles`` (100), ``particle_radius`` (0.005 m; 1000 kg/m^3, 0.52 g
    each, 52 g in all), ``flow_rate`` (25 particles/s = 13 g/s), ``pour_start`` (0.5 s),
    ``spout_height`` above the cup floor (0.15 m), ``spout_speed`` downward exit speed (1 m/s),
    ``spout_jitter`` (0.01 m, half-width of the horizontal release offset); ``sim_freq``
    (200 Hz here).

    **Randomisation**: the horizontal release offset of every particle, from the reset seed.

    **Episode**: 6 s at 10 Hz (60 steps); with the defaults the flow lasts 0.5-4.5 s.

    **Metrics** (info and ``episode_metrics()``): ``water_mass`` held (kg), ``n_in_cup``,
    ``n_in_target`` (always 0), ``n_spilled``, ``n_airborne``, ``n_unreleased``; pose
    deviation ``mean_deviation_mm`` / ``max_deviation_mm`` (mm) besides the common metrics.

    **Physics**: 200 Hz (robosuite: 500 Hz), PhysX contact offset 0.002 m (0.01 m on the
    cup), 4 position iterations, scene rebuilt at every reset. At 200 Hz the settled sag under
    the 52 g of water equals W / K_z (K_z = 20 N/m: 25.9 mm vs 25.7 mm; robosuite 26.8 mm) and
    the settled weight reading rises by the held weight (0.514 N vs 0.514 N). While the water
    runs, single readings carry particle impacts (PhysX contacts are rigid): spread about
    0.03-0.14 W (500 Hz alike) against robosuite's 0.025 W; their mean is the held weight.
    100 Hz is faster still but reads 17 % too much while the water runs and leaves little
    margin against particles passing through the cup floor.

    **Speed** (2-core machine under load, 100 particles, best of 2 episodes): 75-100 env
    steps/s, 7.5-10 simulated s per wall s (500 Hz: 53; 100 Hz: 154; the robosuite twin 37 in
    the same run); reset about 0.25 s.
    """

    SPEC = WATER_FILLING

    def __init__(self, *args: Any, n_particles: int = 100, particle_radius: float = 0.005,
                 flow_rate: float = 25.0, pour_start: float = 0.5, spout_height: float = 0.15,
                 spout_speed: float = 1.0, spout_jitter: float = 0.01, sim_freq: int = SIM_FREQ_WATER,
                 **kwargs: Any) -> None:
        self.water = water = ParticleWater(n_particles, particle_radius)
        if not flow_rate > 0:
            raise ValueError(f"flow_rate must be > 0 particles/s, got {flow_rate}")
        if not spout_speed > 0:
            raise ValueError(f"spout_speed must be > 0 m/s, got {spout_speed}")
        if spout_speed / flow_rate < 2.5 * water.radius:
            raise ValueError(f"flow_rate {flow_rate} particles/s is too high for spout_speed {spout_speed} m/s: "
                             f"consecutive particles would overlap (need spout_speed / flow_rate >= 5 r)")
        if pour_start < 0:
            raise ValueError(f"pour_start must be >= 0 s, got {pour_start}")
        if not 0 <= spout_jitter <= 0.04:
            raise ValueError(f"spout_jitter must be in [0, 0.04] m, got {spout_jitter}")
        self.cup = HeldCup()
        if spout_height < self.cup.depth + 2 * water.radius:
            raise ValueError(f"spout_height must clear the cup rim ({self.cup.depth:.3f} m above the floor) "
                             f"by a particle diameter, got {spout_height} m")
        self.flow_rate, self.pour_start = float(flow_rate), float(pour_start)
        self.spout_height, self.spout_speed, self.spout_jitter = float(spout_height), float(spout_speed), float(spout_jitter)
        self.accounting = WaterAccounting(water, self.cup)
        self.release_times = self.pour_start + np.arange(water.n) / self.flow_rate
        self.release_offsets = np.zeros((water.n, 2))
        self._next = 0
        super().__init__(*args, sim_freq=sim_freq, **kwargs)

    def _episode_start(self) -> None:
        n = self.water.n
        self.release_times = self.pour_start + np.arange(n) / self.flow_rate
        self.release_offsets = self.core.rng.uniform(-self.spout_jitter, self.spout_jitter, (n, 2))
        self._next = 0

    def _substep_hook(self) -> None:
        first = self._next
        n = self.water.n
        while self._next < n and self._t >= self.release_times[self._next]:
            self._next += 1
        if self._next > first:
            idx = np.arange(first, self._next)
            spout = self.core.home_pos + np.array([0.0, 0.0, self.spout_height - self.cup.floor_offset])
            pos = spout + np.column_stack([self.release_offsets[idx], np.zeros(len(idx))])
            self.water.release(idx, pos, np.tile([0.0, 0.0, -self.spout_speed], (len(idx), 1)))

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation({"water_mass": [self.water_metrics()["water_mass"]]})


class TargetCup:
    """Static open box on the table: inner size ``inner`` = (x, y, height) (m), floor centre at
    ``center`` (m, world), walls ``WALL`` thick, floor ``FLOOR_DEPTH`` thick; it touches the water
    and the robot."""

    def __init__(self, center: np.ndarray, inner: Sequence[float]) -> None:
        self.center = np.asarray(center, dtype=float)
        self.inner = tuple(float(v) for v in inner)

    def boxes(self) -> Dict[str, Tuple[Tuple[float, ...], Tuple[float, ...]]]:
        """Part name -> (centre offset, half size), m."""
        ix, iy, h = self.inner[0] / 2, self.inner[1] / 2, self.inner[2]
        return {
            "floor": ((0, 0, -FLOOR_DEPTH / 2), (ix + WALL, iy + WALL, FLOOR_DEPTH / 2)),
            "wall_px": ((ix + WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
            "wall_nx": ((-ix - WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
            "wall_py": ((0, iy + WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
            "wall_ny": ((0, -iy - WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
        }

    def build(self, scene: Any, name: str = "target_cup") -> Any:
        b = scene.create_actor_builder()
        color = sapien.render.RenderMaterial(base_color=[0.85, 0.55, 0.3, 0.7])
        for pos, half in self.boxes().values():
            pose = sapien.Pose(p=list(pos))
            b.add_box_collision(pose=pose, half_size=list(half))
            b.add_box_visual(pose=pose, half_size=list(half), material=color)
        b.initial_pose = sapien.Pose(p=list(self.center))
        actor = b.build_static(name=name)
        add_water_bit(actor, WET_CONTACT_OFFSET)
        return actor

    def inner_box(self) -> Tuple[np.ndarray, np.ndarray]:
        """The inner volume (lo, hi; m, world) counted as in the target."""
        sx, sy, h = self.inner
        return self.center - [sx / 2, sy / 2, 0.0], self.center + [sx / 2, sy / 2, h]


@register_env("VILC-WaterPouring-v1", max_episode_steps=WATER_POURING.horizon)
class WaterPouringEnv(_WaterEnv):
    """**Task card - WaterPouring** (thesis ch. 10 task d; ManiSkill / SAPIEN)

    The twin of :class:`vilc_tasks.robosuite.tasks.water.WaterPouring`.

    **Overview**: the arm (:class:`~vilc_tasks.maniskill.agents.PandaCup`, control mode
    ``"vic"``) holds a cup full of water (``n_particles`` spheres, settled in the cup before
    t = 0) with its floor ``pour_height`` above the table. From ``tilt_start`` the orientation
    reference turns smoothly (cosine blend over ``tilt_duration``) by ``tilt_angle`` about the
    world x axis, pouring towards -y into a wide static cup on the table whose centre is
    ``target_offset`` along the pour direction; the position reference stays at the start
    pose. The held mass falls as the water leaves: the agent should lower K_z with it while
    holding the pose.

    **Adapted stiffness**: K_z in [20, 2000] N/m (starts at 300); K_x = K_y = 1000 N/m;
    orientation stiffness fixed (``ori_stiffness`` 100 N m/rad unless overridden).

    **Parameters**: ``n_particles`` (100), ``particle_radius`` (0.005 m; 1000 kg/m^3, 0.52 g
    each), ``tilt_angle`` (2.09 rad = 120 deg), ``tilt_start`` (0.5 s), ``tilt_duration``
    (3.5 s), ``pour_height`` (0.2 m, cup floor above the table), ``target_offset`` (0.1 m),
    ``target_size`` (inner x, y along the pour, height: 0.12, 0.14, 0.06 m),
    ``settle_time`` (1 s of settling the water before t = 0); ``sim_freq`` (200 Hz here).

    **Randomisation**: a jitter of up to 0.4 mm of each particle's start position in the
    initial lattice, from the reset seed (the settled pile and the outflow differ).

    **Episode**: 6 s at 10 Hz (60 steps). **Metrics** (info and ``episode_metrics()``):
    ``fraction_in_target`` (success measure; ``is_success`` when >= 0.8), ``n_in_target``,
    ``n_in_cup``, ``n_spilled``, ``n_airborne``, ``n_unreleased``, ``water_mass`` held (kg),
    ``tilt`` (rad, measured), deviation ``mean_deviation_mm`` / ``max_deviation_mm`` (mm),
    ``success``.

    **Physics**: as WaterFilling (200 Hz, contact offset 0.002 m, 0.01 m on both cups,
    4 position iterations, scene rebuilt at every reset). Reset: ManiSkill's 0.6 s settle, then
    the 1 s stiff move to the start pose and ``settle_time`` with the water in the cup, as on
    robosuite. With the defaults and K_z = 1000 N/m the scripted pour puts 98-100 % of the
    water in the target (robosuite: 100 %), the pose deviation stays under 0.6 mm.

    **Speed** (2-core machine under load, 100 particles, best of 2): about 70 env steps/s,
    7 simulated s per wall s (500 Hz: 36; the robosuite twin 28 in the same run); reset about
    0.4-0.5 s.
    """

    SPEC = WATER_POURING
    POUR_XY = (0.09, 0.0)  # m, world: held cup floor centre during the pour (in front of the Panda)

    def __init__(self, *args: Any, n_particles: int = 100, particle_radius: float = 0.005,
                 tilt_angle: float = np.radians(120.0), tilt_start: float = 0.5, tilt_duration: float = 3.5,
                 pour_height: float = 0.2, target_offset: float = 0.1,
                 target_size: Sequence[float] = (0.12, 0.14, 0.06), settle_time: float = 1.0,
                 controller_overrides: Optional[Dict[str, Any]] = None, sim_freq: int = SIM_FREQ_WATER,
                 **kwargs: Any) -> None:
        self.water = ParticleWater(n_particles, particle_radius)
        if not 0 < tilt_angle <= np.pi:
            raise ValueError(f"tilt_angle must be in (0, pi] rad, got {tilt_angle}")
        if tilt_start < 0 or not tilt_duration > 0:
            raise ValueError(f"need tilt_start >= 0 s and tilt_duration > 0 s, got {tilt_start}, {tilt_duration}")
        size = tuple(float(v) for v in target_size)
        if len(size) != 3 or min(size) <= 0:
            raise ValueError(f"target_size must be 3 positive lengths (m), got {target_size}")
        if not size[2] + 0.02 < pour_height < 0.5:
            raise ValueError(f"pour_height must be in (target height + 0.02, 0.5) m, got {pour_height}")
        if settle_time < 0:
            raise ValueError(f"settle_time must be >= 0 s, got {settle_time}")
        self.tilt_angle, self.tilt_start, self.tilt_duration = float(tilt_angle), float(tilt_start), float(tilt_duration)
        self.pour_height, self.target_offset, self.target_size = float(pour_height), float(target_offset), size
        self.settle_time = float(settle_time)
        self.cup = HeldCup()
        self.lattice = self._lattice()
        x, y = self.POUR_XY
        self.target = TargetCup(np.array([x, y - self.target_offset, TABLE_TOP + WALL]), size)
        self.accounting = WaterAccounting(self.water, self.cup, self.target.inner_box())
        self.start_ori = np.eye(3)
        super().__init__(*args, controller_overrides={"ori_stiffness": 100.0, **(controller_overrides or {})},
                         sim_freq=sim_freq, **kwargs)

    def _load_task_objects(self) -> None:
        self.target_cup = self.target.build(self.scene)

    def _lattice(self) -> np.ndarray:
        """Start positions of the particles in the TCP frame (n, 3; m): square layers on the floor."""
        r = self.water.radius
        gap = 0.001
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

    def _episode_start(self) -> None:
        core = self.core
        arm = core.arm
        start = np.array([*self.POUR_XY, TABLE_TOP + self.pour_height - self.cup.floor_offset])
        core.settle(MOVE_TIME, target=start)
        jitter = core.rng.uniform(-0.0004, 0.0004, self.lattice.shape) * [1.0, 1.0, 0.0]
        st = arm.state
        self.water.release(np.arange(self.water.n), st.pos + (self.lattice + jitter) @ st.rot.T)
        core.settle(self.settle_time)
        self.start_ori = arm.goal_ori.copy()

    def reference_tilt(self, t: float) -> float:
        """Commanded tilt (rad) at episode time ``t`` (s)."""
        return self.tilt_angle * smooth_ramp(t, self.tilt_start, self.tilt_duration)

    def _substep_hook(self) -> None:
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
        info = super().task_info()
        info["is_success"] = info["fraction_in_target"] >= SUCCESS_FRACTION
        return info

    def _check_success(self) -> bool:
        return self.water_metrics()["fraction_in_target"] >= SUCCESS_FRACTION

    def vilc_observation(self) -> np.ndarray:
        m = self.water_metrics()
        return self.core.observation({"water_mass": [m["water_mass"]], "tilt": [m["tilt"]]})

    def episode_metrics(self) -> Dict[str, float]:
        out = super().episode_metrics()
        out["success"] = float(self._check_success())
        return out
