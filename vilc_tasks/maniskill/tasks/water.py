"""WaterFilling and WaterPouring on ManiSkill: particle water poured into, and out of, a cup held compliantly.

The twins of :mod:`vilc_tasks.robosuite.tasks.water`. Water is a set of small rigid spheres
(:class:`ParticleWater`, SAPIEN dynamic actors), so impacts, sloshing and outflow are
physical and the wrist senses the water's weight through contacts with the cup link
``vilc_cup`` of :class:`~vilc_tasks.maniskill.robots.PandaCup`.

PhysX settings (chosen from measurements, see the task cards and docs/measurements.md,
WaterFilling and WaterPouring): physics at ``SIM_FREQ_WATER`` = 200 Hz
(the law's 100 Hz control rate divides it, as robosuite's 500 Hz),
``contact_offset`` 0.002 m (ManiSkill's 0.02 m makes every sphere pair a contact),
4 solver position iterations; sphere-sphere collisions stay on. The held cup's shapes and
the target cup get a larger contact offset (``WET_CONTACT_OFFSET``) so that fast particles
(about 2 m/s, 10 mm per 200 Hz step) are caught by a contact before they reach a wall instead
of passing through it. Water collides only with shapes carrying ``WATER_BIT`` (the cup link,
the table, the ground, the target cup), never with the other robot links.

PhysX keeps history across resets (contact caches, pair order), so a reset in a used scene
does not repeat an episode bit for bit; the water tasks therefore rebuild the scene at every
reset (ManiSkill ``reconfiguration_freq=1``, at some cost in reset time), which makes the same
seed give the same episode.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import sapien
from mani_skill.utils.structs.types import SceneConfig

from vilc_tasks.maniskill.base import ManiSkillTask, register_task
from vilc_tasks.maniskill.robots import PandaCup
from vilc_tasks.specs.water import (
    WATER_BIT,
    CupGeometry,
    ParticleWaterBase,
    WaterAccounting,
    WaterFillingMixin,
    WaterFillingParams,
    WaterPouringMixin,
    WaterPouringParams,
    WaterTaskMixin,
    check_spout_height,
    cup_dimensions,
    target_cup_parts,
    target_inner_box,
)

#: physics rate of the water tasks (Hz); the cup's sag under the water matches W / K at it
SIM_FREQ_WATER = 200
#: PhysX scene settings of the water tasks
CONTACT_OFFSET = 0.002  # m
SOLVER_POSITION_ITERATIONS = 4
ENHANCED_DETERMINISM = False
#: contact offset (m) of the surfaces water falls onto fast (held cup, target cup)
WET_CONTACT_OFFSET = 0.01
WATER_COLOR = (0.2, 0.45, 0.9, 1.0)
CUP_XML = Path(__file__).resolve().parents[2] / "assets" / "grippers" / "cup_gripper.xml"


def add_water_bit(actor_or_link: Any, contact_offset: Optional[float] = None) -> None:
    """Let the water collide with every collision shape of a ManiSkill actor or link (and set
    their contact offset, m, when given)."""
    for body in actor_or_link._bodies:
        for shape in body.get_collision_shapes():
            g = list(shape.get_collision_groups())
            shape.set_collision_groups([g[0] | WATER_BIT, g[1] | WATER_BIT, g[2], g[3]])
            if contact_offset is not None:
                shape.set_contact_offset(contact_offset)


class ParticleWater(ParticleWaterBase):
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

    def set_released(self, released: np.ndarray) -> None:
        """Make particles ``released`` dynamic and the others parked (kinematic, held at their
        parking place), without moving the dynamic ones (the state restore sets their poses)."""
        released = np.asarray(released, dtype=bool)
        for i, (body, ent) in enumerate(zip(self.bodies, self.entities)):
            if released[i]:
                if body.kinematic:
                    body.kinematic = False
            elif not body.kinematic:
                body.set_linear_velocity([0.0, 0.0, 0.0])
                body.set_angular_velocity([0.0, 0.0, 0.0])
                body.kinematic = True
            if not released[i]:
                ent.set_pose(sapien.Pose(p=self._park_pos(i)))
                body.kinematic_target = sapien.Pose(p=self._park_pos(i))
        self.released = released.copy()

    def positions(self) -> np.ndarray:
        """Particle centres (n, 3; m, world)."""
        return np.array([e.pose.p for e in self.entities], dtype=float)



class HeldCup(CupGeometry):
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
        super().__init__(*cup_dimensions(floor_pos, floor_size, wall_pos, wall_size, site_z))


class _WaterTask(WaterTaskMixin, ManiSkillTask):
    """What both water tasks share: the cup agent, the PhysX settings, the water and its metrics."""

    AGENT = PandaCup
    SIM_FREQ = SIM_FREQ_WATER
    PARTICLES = ParticleWater
    # PhysX keeps history across resets (contact caches, pair order): the same seed gives the
    # same episode only in a fresh scene, so the scene is rebuilt at every reset (~0.2-0.4 s)
    RECONFIGURATION_FREQ = 1

    water: ParticleWater
    accounting: WaterAccounting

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

    def _restore_task_objects(self) -> None:
        self.water.set_released(self.water.released)


@register_task(WaterFillingParams)
class WaterFilling(WaterFillingMixin, _WaterTask):
    """**Task card - WaterFilling** (thesis ch. 10 task c; ManiSkill / SAPIEN)

    The twin of :class:`vilc_tasks.robosuite.tasks.water.WaterFilling`.

    **Overview**: the arm (:class:`~vilc_tasks.maniskill.robots.PandaCup`, control mode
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
    the 52 g of water equals W / K_z and the settled weight reading rises by the held weight.
    While the water runs, single readings carry particle impacts (PhysX contacts are rigid)
    and spread more than on robosuite, at 500 Hz as at 200 Hz; their mean is the held weight.
    100 Hz is faster still but reads too much while the water runs and leaves little margin
    against particles passing through the cup floor. 200 Hz runs faster than 500 Hz and
    faster than the robosuite twin.

    **Measured figures**: docs/measurements.md (WaterFilling and WaterPouring): sag and
    weight readings beside robosuite's, the spread of the readings, the speed at 100, 200
    and 500 Hz, the reset time.
    """

    TASK_STATE = ("_next", "release_times", "release_offsets", "water.released")

    def _configure(self) -> None:
        super()._configure()
        water = self.water
        self.cup = HeldCup()
        check_spout_height(self.spout_height, self.cup.depth, water.radius)
        self.accounting = WaterAccounting(water, self.cup)
        self.release_times = self.pour_start + np.arange(water.n) / self.flow_rate
        self.release_offsets = np.zeros((water.n, 2))
        self._next = 0


class TargetCup:
    """Static open box on the table: inner size ``inner`` = (x, y, height) (m), floor centre at
    ``center`` (m, world), walls ``WALL`` thick, floor ``FLOOR_DEPTH`` thick; it touches the water
    and the robot."""

    def __init__(self, center: np.ndarray, inner: Sequence[float]) -> None:
        self.center = np.asarray(center, dtype=float)
        self.inner = tuple(float(v) for v in inner)

    def boxes(self) -> Dict[str, Tuple[Tuple[float, ...], Tuple[float, ...]]]:
        """Part name -> (centre offset, half size), m."""
        return target_cup_parts(self.inner)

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
        return target_inner_box(self.center, self.inner)


@register_task(WaterPouringParams)
class WaterPouring(WaterPouringMixin, _WaterTask):
    """**Task card - WaterPouring** (thesis ch. 10 task d; ManiSkill / SAPIEN)

    The twin of :class:`vilc_tasks.robosuite.tasks.water.WaterPouring`.

    **Overview**: the arm (:class:`~vilc_tasks.maniskill.robots.PandaCup`, control mode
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
    robosuite.

    **Measured figures**: docs/measurements.md (WaterFilling and WaterPouring): the share of
    the water the scripted pour puts in the target beside robosuite's, the pose deviation,
    the speed, the reset time.
    """

    TASK_STATE = ("start_ori", "water.released")

    def _configure(self) -> None:
        super()._configure()
        self.cup = HeldCup()
        self.lattice = self._lattice()
        self.target = TargetCup(self._target_center(), self.target_size)
        self.accounting = WaterAccounting(self.water, self.cup, self.target.inner_box())
        self.start_ori = np.eye(3)

    def _load_task_objects(self) -> None:
        self.target_cup = self.target.build(self.scene)
