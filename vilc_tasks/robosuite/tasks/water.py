"""WaterFilling and WaterPouring: particle water poured into, and out of, a cup held compliantly.

Water is a set of small rigid spheres (:class:`ParticleWater`), so impacts, sloshing and
outflow are physical and the wrist senses the water's weight through contacts. The solver
settings are those measured to keep a pile of spheres stable at a usable speed: CG,
30 iterations, 10 line-search iterations, impratio 1, tolerance 1e-6, elliptic cones,
condim 3, timestep 0.002 s.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any, Optional, Sequence

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import find_elements

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.specs import water as spec

#: MuJoCo options for a stable sphere pile (values as ``<option>`` attributes)
SOLVER_OPTIONS = {
    "solver": "CG", "iterations": "30", "ls_iterations": "10", "impratio": "1",
    "tolerance": "1e-6", "cone": "elliptic", "timestep": "0.002",
}
CUP_GEOMS = ("cup_bottom", "cup_wall_px", "cup_wall_nx", "cup_wall_py", "cup_wall_ny")


class ParticleWater(spec.ParticleWaterBase):
    """Water as ``n_particles`` free spheres of radius ``radius`` (m) and density ``density`` (kg/m^3).

    :meth:`build` adds the spheres to a task model and sets the solver options; :meth:`bind`
    attaches them to the compiled simulation. Unreleased particles are *parked*: at rest far
    from the scene, gravity-compensated and without collisions, so they cost almost nothing.
    Mass is conserved by construction (bodies are never added or removed after compilation);
    :meth:`n_lost` counts particles that left the world (non-finite or below the floor).

    Args:
        n_particles: number of spheres.
        radius: sphere radius (m).
        density: water density (kg/m^3).
        friction: sliding friction coefficient of the spheres.
    """

    # --- model building ----------------------------------------------------------------------
    def build(self, model: ManipulationTask, wet_geoms: Sequence[str]) -> None:
        """Add the spheres to ``model``'s worldbody, give the geoms named ``wet_geoms`` the water's
        collision bit and set the solver options."""
        option = find_elements(root=model.root, tags="option", return_first=True)
        for key, value in SOLVER_OPTIONS.items():
            option.set(key, value)
        wet = set(wet_geoms)
        for geom in model.root.iter("geom"):
            if geom.get("name") in wet:
                wet.discard(geom.get("name"))
                geom.set("conaffinity", str(int(geom.get("conaffinity", "1")) | spec.WATER_BIT))
        if wet:
            raise ValueError(f"geoms {sorted(wet)} not found in the model")
        r = f"{self.radius:.6g}"
        for i in range(self.n):
            body = ET.SubElement(model.worldbody, "body", name=f"water{i}", pos=" ".join(map(str, self._park_pos(i))),
                                 gravcomp="1")
            ET.SubElement(body, "freejoint", name=f"water{i}_joint")
            ET.SubElement(body, "geom", name=f"water{i}_geom", type="sphere", size=r, mass=f"{self.mass:.8g}",
                          contype=str(spec.WATER_BIT), conaffinity=str(spec.WATER_BIT), condim="3",
                          friction=f"{self.friction} 0.005 0.0001", rgba="0.2 0.45 0.9 1", group="0")
            ET.SubElement(body, "geom", type="sphere", size=r, contype="0", conaffinity="0", mass="0",
                          rgba="0.2 0.45 0.9 1", group="1")

    # --- simulation ----------------------------------------------------------------------------
    def bind(self, sim: Any) -> None:
        """Look up the spheres in the compiled ``sim``."""
        m = sim.model._model
        self.m, self.d = m, sim.data._data
        self.body = np.array([m.body(f"water{i}").id for i in range(self.n)])
        self.geom = np.array([m.geom(f"water{i}_geom").id for i in range(self.n)])
        joints = m.body_jntadr[self.body]
        self.qpos_idx = m.jnt_qposadr[joints][:, None] + np.arange(7)
        self.qvel_idx = m.jnt_dofadr[joints][:, None] + np.arange(6)
        self.released = np.zeros(self.n, dtype=bool)

    def park_all(self) -> None:
        """Move every particle to its parking place, at rest, without gravity or collisions."""
        m, d = self.m, self.d
        m.body_gravcomp[self.body] = 1.0
        m.geom_contype[self.geom] = 0
        m.geom_conaffinity[self.geom] = 0
        for i in range(self.n):
            d.qpos[self.qpos_idx[i]] = [*self._park_pos(i), 1.0, 0.0, 0.0, 0.0]
        d.qvel[self.qvel_idx] = 0.0
        self.released[:] = False

    def release(self, idx: np.ndarray, pos: np.ndarray, vel: Optional[np.ndarray] = None) -> None:
        """Put particles ``idx`` at ``pos`` (k, 3; m, world) with linear velocity ``vel`` (k, 3; m/s)
        and switch on their gravity and collisions."""
        idx = np.atleast_1d(idx)
        m, d = self.m, self.d
        m.body_gravcomp[self.body[idx]] = 0.0
        m.geom_contype[self.geom[idx]] = spec.WATER_BIT
        m.geom_conaffinity[self.geom[idx]] = spec.WATER_BIT
        q = np.zeros((len(idx), 7))
        q[:, :3] = pos
        q[:, 3] = 1.0
        d.qpos[self.qpos_idx[idx]] = q
        qd = np.zeros((len(idx), 6))
        if vel is not None:
            qd[:, :3] = vel
        d.qvel[self.qvel_idx[idx]] = qd
        self.released[idx] = True

    def positions(self) -> np.ndarray:
        """Particle centres (n, 3; m, world)."""
        return self.d.qpos[self.qpos_idx[:, :3]]



class HeldCup(spec.CupGeometry):
    """Inner volume of the ``CupGripper`` cup, read from the compiled model.

    ``grip_site`` is the centre of the floor; the cup opens towards -z of that frame.
    """

    PREFIX = "gripper0_right_"

    def __init__(self, sim: Any) -> None:
        m = sim.model._model
        site_id = m.site(self.PREFIX + "grip_site").id
        floor, wall = m.geom(self.PREFIX + "cup_bottom"), m.geom(self.PREFIX + "cup_wall_px")
        site_z = m.site_pos[site_id][2] + m.body_pos[m.site_bodyid[site_id]][2]
        super().__init__(*spec.cup_dimensions(floor.pos, floor.size, wall.pos, wall.size, site_z))


class HeldWaterScene:
    """What both robosuite water tasks share: the cup gripper, the particles in the table scene
    (``_load_task_objects`` adds a task's own) and the held cup's geometry; put it before ``RobosuiteTask``."""

    GRIPPER_TYPES = "CupGripper"
    PARTICLES = ParticleWater

    def _load_model(self) -> None:
        super()._load_model()
        self.model = table_model(self)
        self._load_task_objects()
        wet = [HeldCup.PREFIX + g for g in CUP_GEOMS] + ["table_collision", "floor"]
        self.water.build(self.model, wet)

    def _load_task_objects(self) -> None:
        """Extra objects of the task's model (hook)."""

    def _setup_references(self) -> None:
        super()._setup_references()
        self.water.bind(self.sim)
        self.cup = HeldCup(self.sim)

    def _init_objects(self, options: dict) -> None:
        self.water.park_all()


@register_task(spec.WaterFillingParams)
class WaterFilling(spec.WaterFillingMixin, HeldWaterScene, RobosuiteTask, ManipulationEnv):
    """**Task card - WaterFilling** (thesis ch. 10 task c)

    **Overview**: the arm holds an empty cup (``CupGripper``, inner 0.118 m square, rim 0.079 m
    above the floor) compliantly, K_z at its minimum at rest. Water (``n_particles`` spheres)
    runs from a spout ``spout_height`` above the cup at ``flow_rate`` particles/s from
    ``pour_start``. The agent raises K_z just enough to hold the initial pose under the growing
    weight (the thesis's real robot held it within 3 mm).

    **Adapted stiffness**: K_z in [20, 2000] N/m (starts at 20); K_x = K_y = 1000 N/m,
    orientation fixed.

    **Parameters**: ``n_particles`` (100), ``particle_radius`` (0.005 m; 1000 kg/m^3, 0.52 g
    each, 52 g in all), ``flow_rate`` (25 particles/s = 13 g/s), ``pour_start`` (0.5 s),
    ``spout_height`` above the cup floor (0.15 m), ``spout_speed`` downward exit speed (1 m/s),
    ``spout_jitter`` (0.01 m, half-width of the horizontal release offset).

    **Randomisation**: the horizontal release offset of every particle, from the reset seed.

    **Episode**: 6 s at 10 Hz (60 steps); with the defaults the flow lasts 0.5-4.5 s.

    **Metrics** (info and ``episode_metrics()``): ``water_mass`` held (kg), ``n_in_cup``,
    ``n_spilled``, ``n_airborne``, ``n_unreleased``; pose deviation ``mean_deviation_mm`` /
    ``max_deviation_mm`` (mm) besides the common metrics.

    **Speed**: the spheres set the cost (``benchmarks/particles.py`` measures it against the
    particle count); measured figures: docs/measurements.md (WaterFilling and WaterPouring).

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    def _setup_references(self) -> None:
        super()._setup_references()
        spec.check_spout_height(self.spout_height, self.cup.depth, self.water.radius)
        self.accounting = spec.WaterAccounting(self.water, self.cup)


def target_cup_body(name: str, center: np.ndarray, inner: Sequence[float]) -> ET.Element:
    """Static open box on the table: inner size ``inner`` = (x, y, height) (m), floor centre at
    ``center`` (m, world), walls ``WALL`` thick, floor ``FLOOR_DEPTH`` thick; it touches the water
    and the robot."""
    body = ET.Element("body", name=name, pos=" ".join(f"{v:.6g}" for v in center))
    bits = str(1 | spec.WATER_BIT)
    for part, (pos, size) in spec.target_cup_parts(inner).items():
        ET.SubElement(body, "geom", name=f"{name}_{part}", type="box", pos=" ".join(f"{v:.6g}" for v in pos),
                      size=" ".join(f"{v:.6g}" for v in size), contype=bits, conaffinity=bits,
                      rgba="0.85 0.55 0.3 0.7", group="1")
    return body


@register_task(spec.WaterPouringParams)
class WaterPouring(spec.WaterPouringMixin, HeldWaterScene, RobosuiteTask, ManipulationEnv):
    """**Task card - WaterPouring** (thesis ch. 10 task d)

    **Overview**: the arm holds a cup (``CupGripper``) full of water (``n_particles`` spheres,
    settled in the cup before t = 0) with its floor ``pour_height`` above the table. From
    ``tilt_start`` the orientation reference turns smoothly (cosine blend over ``tilt_duration``)
    by ``tilt_angle`` about the world x axis, pouring towards -y into a wide static cup on the
    table whose centre is ``target_offset`` along the pour direction; the position reference
    stays at the start pose. The held mass falls as the water leaves: the agent should lower
    K_z with it while holding the pose.

    **Adapted stiffness**: K_z in [20, 2000] N/m (starts at 300); K_x = K_y = 1000 N/m;
    orientation stiffness fixed (``ori_stiffness`` 100 N m/rad unless overridden).

    **Parameters**: ``n_particles`` (100), ``particle_radius`` (0.005 m; 1000 kg/m^3, 0.52 g
    each), ``tilt_angle`` (2.09 rad = 120 deg), ``tilt_start`` (0.5 s), ``tilt_duration``
    (3.5 s), ``pour_height`` (0.2 m, cup floor above the table), ``target_offset`` (0.1 m),
    ``target_size`` (inner x, y along the pour, height: 0.12, 0.14, 0.06 m),
    ``settle_time`` (1 s of settling the water before t = 0).

    **Randomisation**: a jitter of up to 0.4 mm of each particle's start position in the
    initial lattice, from the reset seed (the settled pile and the outflow differ).

    **Episode**: 6 s at 10 Hz (60 steps). **Metrics** (info and ``episode_metrics()``):
    ``fraction_in_target`` (success measure; ``is_success`` when >= 0.8), ``n_in_target``,
    ``n_in_cup``, ``n_spilled``, ``n_airborne``, ``water_mass`` held (kg), ``tilt`` (rad,
    measured), deviation ``mean_deviation_mm`` / ``max_deviation_mm`` (mm).

    **Speed**: the full pile is the costly part, and ``reset`` lets the water settle for
    ``settle_time`` (``benchmarks/particles.py`` measures both against the particle count);
    measured figures: docs/measurements.md (WaterFilling and WaterPouring).

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    def _load_task_objects(self) -> None:
        self.model.worldbody.append(target_cup_body("target_cup", self._target_center(), self.target_size))

    def _setup_references(self) -> None:
        super()._setup_references()
        self.lattice = self._lattice()
        box = spec.target_inner_box(self._target_center(), self.target_size)
        self.accounting = spec.WaterAccounting(self.water, self.cup, box)

    def _settle(self) -> None:
        """No level settle: the episode start moves the cup to the pouring pose and fills it (``_fill_cup``)."""
