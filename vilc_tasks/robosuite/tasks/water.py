"""WaterFilling and WaterPouring: particle water poured into, and out of, a cup held compliantly.

Water is a set of small rigid spheres (:class:`ParticleWater`), so impacts, sloshing and
outflow are physical and the wrist senses the water's weight through contacts. The solver
settings are those measured to keep a pile of spheres stable at a usable speed: CG,
30 iterations, 10 line-search iterations, impratio 1, tolerance 1e-6, elliptic cones,
condim 3, timestep 0.002 s.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import find_elements

from vilc_tasks.robosuite.scene import TABLE_TOP, VilcTask, setup_task, table_model
from vilc_tasks.specs.tasks import WATER_FILLING, WATER_POURING

#: MuJoCo options for a stable sphere pile (values as ``<option>`` attributes)
SOLVER_OPTIONS = {
    "solver": "CG", "iterations": "30", "ls_iterations": "10", "impratio": "1",
    "tolerance": "1e-6", "cone": "elliptic", "timestep": "0.002",
}
#: collision bit of the water: spheres touch each other and the surfaces given this bit, never robot links
WATER_BIT = 2
CUP_GEOMS = ("cup_bottom", "cup_wall_px", "cup_wall_nx", "cup_wall_py", "cup_wall_ny")
SUCCESS_FRACTION = 0.8  # fraction of the water in the target cup counted as a successful pour
PARK_ORIGIN = np.array([3.0, 3.0, 1.0])  # m, world: where unreleased particles wait
WALL = 0.008  # m, wall thickness of the target cup
MOVE_TIME = 1.0  # s, stiff move to the pouring start pose during reset
#: the target cup's floor reaches this far into the table, so fast particles cannot pass through it
FLOOR_DEPTH = 0.03  # m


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


class ParticleWater:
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

    def __init__(self, n_particles: int, radius: float, density: float = 1000.0, friction: float = 0.3) -> None:
        if int(n_particles) != n_particles or n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {n_particles}")
        if not 0.001 <= radius <= 0.02:
            raise ValueError(f"particle_radius must be in [0.001, 0.02] m, got {radius}")
        if not density > 0:
            raise ValueError(f"density must be > 0 kg/m^3, got {density}")
        self.n = int(n_particles)
        self.radius = float(radius)
        self.mass = float(density * 4.0 / 3.0 * np.pi * radius**3)  # kg per particle
        self.friction = float(friction)

    @property
    def total_mass(self) -> float:
        """Mass of all the water (kg)."""
        return self.n * self.mass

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
                geom.set("conaffinity", str(int(geom.get("conaffinity", "1")) | WATER_BIT))
        if wet:
            raise ValueError(f"geoms {sorted(wet)} not found in the model")
        r = f"{self.radius:.6g}"
        for i in range(self.n):
            body = ET.SubElement(model.worldbody, "body", name=f"water{i}", pos=" ".join(map(str, self._park_pos(i))),
                                 gravcomp="1")
            ET.SubElement(body, "freejoint", name=f"water{i}_joint")
            ET.SubElement(body, "geom", name=f"water{i}_geom", type="sphere", size=r, mass=f"{self.mass:.8g}",
                          contype=str(WATER_BIT), conaffinity=str(WATER_BIT), condim="3",
                          friction=f"{self.friction} 0.005 0.0001", rgba="0.2 0.45 0.9 1", group="0")
            ET.SubElement(body, "geom", type="sphere", size=r, contype="0", conaffinity="0", mass="0",
                          rgba="0.2 0.45 0.9 1", group="1")

    def _park_pos(self, i: int) -> np.ndarray:
        side = int(np.ceil(np.sqrt(self.n)))
        return PARK_ORIGIN + 3 * self.radius * np.array([i % side, i // side, 0.0])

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
        m.geom_contype[self.geom[idx]] = WATER_BIT
        m.geom_conaffinity[self.geom[idx]] = WATER_BIT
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

    def n_lost(self) -> int:
        """Particles with a non-finite position or below the floor: must always be 0."""
        p = self.positions()
        return int(np.sum(~np.all(np.isfinite(p), axis=1) | (p[:, 2] < -self.radius)))


class HeldCup:
    """Inner volume of the ``CupGripper`` cup, read from the compiled model.

    ``grip_site`` is the centre of the floor; the cup opens towards -z of that frame.
    """

    PREFIX = "gripper0_right_"

    def __init__(self, sim: Any) -> None:
        m = sim.model._model
        site_id = m.site(self.PREFIX + "grip_site").id
        floor, wall = m.geom(self.PREFIX + "cup_bottom"), m.geom(self.PREFIX + "cup_wall_px")
        site_z = m.site_pos[site_id][2] + m.body_pos[m.site_bodyid[site_id]][2]
        floor_top = floor.pos[2] - floor.size[2]  # the cup opens towards -z of the gripper frame
        self.half_width = float(abs(wall.pos[0] - floor.pos[0]) - wall.size[0])  # m
        self.depth = float(floor_top - (wall.pos[2] - wall.size[2]))  # m, floor to rim
        self.floor_offset = float(site_z - floor_top)  # m, floor surface above grip_site (cup level)

    def contains(self, points: np.ndarray, pos: np.ndarray, R: np.ndarray, radius: float) -> np.ndarray:
        """Mask of sphere centres ``points`` inside the cup at ``pos``, ``R`` (grip_site pose)."""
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
        """Particle counts for the held cup at ``cup_pos``, ``cup_rot`` (grip_site pose, world)."""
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


def _water_metrics(env: Any) -> Dict[str, float]:
    """Particle counts for the env's held cup pose and the held water mass (kg)."""
    st = env.core.arm.state
    out: Dict[str, float] = dict(env.accounting.counts(st.pos, st.rot))
    out["water_mass"] = out["n_in_cup"] * env.water.mass
    return out


def _episode_metrics(env: Any) -> Dict[str, float]:
    """Common episode metrics plus the deviation in mm and the final water metrics."""
    out = env.core.episode_metrics()
    out["mean_deviation_mm"] = 1000.0 * out["mean_deviation_m"]
    out["max_deviation_mm"] = 1000.0 * out["max_deviation_m"]
    out.update({k: float(v) for k, v in env.water_metrics().items()})
    return out


class WaterFilling(VilcTask, ManipulationEnv):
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

    **Speed** (``benchmarks/particles.py``, quiet 2-core machine, 100 particles): about 45 env
    steps/s, 4.5 simulated s per wall s (50: 72, 200: 29 env steps/s; no water: 135).
    """

    SPEC = WATER_FILLING

    def __init__(
        self,
        robots: Any = "Panda",
        n_particles: int = 100,
        particle_radius: float = 0.005,
        flow_rate: float = 25.0,
        pour_start: float = 0.5,
        spout_height: float = 0.15,
        spout_speed: float = 1.0,
        spout_jitter: float = 0.01,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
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
        self.flow_rate, self.pour_start = float(flow_rate), float(pour_start)
        self.spout_height, self.spout_speed, self.spout_jitter = float(spout_height), float(spout_speed), float(spout_jitter)
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=controller_overrides, controller_configs=controller_configs,
            control_freq=control_freq, horizon=horizon, gripper_types="CupGripper",
        ))

    def _load_model(self) -> None:
        super()._load_model()
        self.model = table_model(self)
        wet = [HeldCup.PREFIX + g for g in CUP_GEOMS] + ["table_collision", "floor"]
        self.water.build(self.model, wet)

    def _setup_references(self) -> None:
        super()._setup_references()
        self.water.bind(self.sim)
        self.cup = HeldCup(self.sim)
        if self.spout_height < self.cup.depth + 2 * self.water.radius:
            raise ValueError(f"spout_height must clear the cup rim ({self.cup.depth:.3f} m above the floor) "
                             f"by a particle diameter, got {self.spout_height} m")
        self.accounting = WaterAccounting(self.water, self.cup)

    def _reset_internal(self) -> None:
        super()._reset_internal()
        self.water.park_all()
        self.core.settle()
        n = self.water.n
        self.release_times = self.pour_start + np.arange(n) / self.flow_rate
        self.release_offsets = self.core.rng.uniform(-self.spout_jitter, self.spout_jitter, (n, 2))
        self._next = 0
        self._t = 0.0

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        if policy_step:
            self.core.set_action(action[: self.SPEC.n_adapted])
        first = self._next
        while self._next < self.water.n and self._t >= self.release_times[self._next]:
            self._next += 1
        if self._next > first:
            idx = np.arange(first, self._next)
            spout = self.core.home_pos + np.array([0.0, 0.0, self.spout_height - self.cup.floor_offset])
            pos = spout + np.column_stack([self.release_offsets[idx], np.zeros(len(idx))])
            self.water.release(idx, pos, np.tile([0.0, 0.0, -self.spout_speed], (len(idx), 1)))
        super()._pre_action(action, policy_step)
        self._t += self.model_timestep

    def water_metrics(self) -> Dict[str, float]:
        """Particle counts per place (see :class:`WaterAccounting`) and the held water mass (kg)."""
        return _water_metrics(self)

    def task_info(self) -> Dict[str, Any]:
        return {**super().task_info(), **self.water_metrics()}

    def vilc_observation(self) -> np.ndarray:
        return self.core.observation({"water_mass": [self.water_metrics()["water_mass"]]})

    def episode_metrics(self) -> Dict[str, float]:
        return _episode_metrics(self)



def target_cup_body(name: str, center: np.ndarray, inner: Sequence[float]) -> ET.Element:
    """Static open box on the table: inner size ``inner`` = (x, y, height) (m), floor centre at
    ``center`` (m, world), walls ``WALL`` thick, floor ``FLOOR_DEPTH`` thick; it touches the water
    and the robot."""
    ix, iy, h = inner[0] / 2, inner[1] / 2, inner[2]
    body = ET.Element("body", name=name, pos=" ".join(f"{v:.6g}" for v in center))
    bits = str(1 | WATER_BIT)
    boxes = {
        "floor": ((0, 0, -FLOOR_DEPTH / 2), (ix + WALL, iy + WALL, FLOOR_DEPTH / 2)),
        "wall_px": ((ix + WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
        "wall_nx": ((-ix - WALL / 2, 0, h / 2), (WALL / 2, iy + WALL, h / 2)),
        "wall_py": ((0, iy + WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
        "wall_ny": ((0, -iy - WALL / 2, h / 2), (ix, WALL / 2, h / 2)),
    }
    for part, (pos, size) in boxes.items():
        ET.SubElement(body, "geom", name=f"{name}_{part}", type="box", pos=" ".join(f"{v:.6g}" for v in pos),
                      size=" ".join(f"{v:.6g}" for v in size), contype=bits, conaffinity=bits,
                      rgba="0.85 0.55 0.3 0.7", group="1")
    return body


class WaterPouring(VilcTask, ManipulationEnv):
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

    **Speed** (``benchmarks/particles.py``, quiet 2-core machine, 100 particles): about 28 env
    steps/s, 2.8 simulated s per wall s, the full pile being the costly part (50: 53, 200: 12
    env steps/s; no water: 135); ``reset`` takes about 0.5 s (the water settles for ``settle_time``).
    """

    SPEC = WATER_POURING
    POUR_XY = (0.09, 0.0)  # m, world: held cup floor centre during the pour (in front of the default Panda)

    def __init__(
        self,
        robots: Any = "Panda",
        n_particles: int = 100,
        particle_radius: float = 0.005,
        tilt_angle: float = np.radians(120.0),
        tilt_start: float = 0.5,
        tilt_duration: float = 3.5,
        pour_height: float = 0.2,
        target_offset: float = 0.1,
        target_size: Sequence[float] = (0.12, 0.14, 0.06),
        settle_time: float = 1.0,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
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
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides={"ori_stiffness": 100.0, **(controller_overrides or {})},
            controller_configs=controller_configs, control_freq=control_freq, horizon=horizon,
            gripper_types="CupGripper",
        ))

    def _target_center(self) -> np.ndarray:
        x, y = self.POUR_XY
        return np.array([x, y - self.target_offset, TABLE_TOP + WALL])

    def _load_model(self) -> None:
        super()._load_model()
        self.model = table_model(self)
        self.model.worldbody.append(target_cup_body("target_cup", self._target_center(), self.target_size))
        wet = [HeldCup.PREFIX + g for g in CUP_GEOMS] + ["table_collision", "floor"]
        self.water.build(self.model, wet)

    def _setup_references(self) -> None:
        super()._setup_references()
        self.water.bind(self.sim)
        self.cup = HeldCup(self.sim)
        self.lattice = self._lattice()
        c, (sx, sy, h) = self._target_center(), self.target_size
        box = (c - [sx / 2, sy / 2, 0.0], c + [sx / 2, sy / 2, h])
        self.accounting = WaterAccounting(self.water, self.cup, box)

    def _lattice(self) -> np.ndarray:
        """Start positions of the particles in the grip_site frame (n, 3; m): square layers on the floor."""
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

    def _reset_internal(self) -> None:
        super()._reset_internal()
        self.water.park_all()
        core = self.core
        arm = core.arm
        start = np.array([*self.POUR_XY, TABLE_TOP + self.pour_height - self.cup.floor_offset])
        core.settle(MOVE_TIME, target=start)
        jitter = core.rng.uniform(-0.0004, 0.0004, self.lattice.shape) * [1.0, 1.0, 0.0]
        st = arm.state
        self.water.release(np.arange(self.water.n), st.pos + (self.lattice + jitter) @ st.rot.T)
        core.settle(self.settle_time)
        self.start_ori = arm.goal_ori.copy()
        self._t = 0.0

    def reference_tilt(self, t: float) -> float:
        """Commanded tilt (rad) at episode time ``t`` (s)."""
        return self.tilt_angle * smooth_ramp(t, self.tilt_start, self.tilt_duration)

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        if policy_step:
            self.core.set_action(action[: self.SPEC.n_adapted])
        self.core.arm.set_reference(self.core.home_pos, tilt_rotation(self.reference_tilt(self._t)) @ self.start_ori)
        super()._pre_action(action, policy_step)
        self._t += self.model_timestep

    def tilt(self) -> float:
        """Measured tilt of the cup (rad): angle between its opening and the vertical."""
        return float(np.arccos(np.clip(-self.core.arm.state.rot[2, 2], -1.0, 1.0)))

    def water_metrics(self) -> Dict[str, float]:
        """Counts, held water mass (kg), fraction of the water in the target cup and tilt (rad)."""
        out = _water_metrics(self)
        out["fraction_in_target"] = out["n_in_target"] / self.water.n
        out["tilt"] = self.tilt()
        return out

    def task_info(self) -> Dict[str, Any]:
        info = {**super().task_info(), **self.water_metrics()}
        info["is_success"] = info["fraction_in_target"] >= SUCCESS_FRACTION
        return info

    def _check_success(self) -> bool:
        return self.water_metrics()["fraction_in_target"] >= SUCCESS_FRACTION

    def vilc_observation(self) -> np.ndarray:
        m = self.water_metrics()
        return self.core.observation({"water_mass": [m["water_mass"]], "tilt": [m["tilt"]]})

    def episode_metrics(self) -> Dict[str, float]:
        out = _episode_metrics(self)
        out["success"] = float(self._check_success())
        return out
