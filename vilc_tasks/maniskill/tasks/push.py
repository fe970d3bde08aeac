"""Push on ManiSkill: push a cube over a table with friction to a target 10 cm away in x and y."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import sapien
import torch

from vilc_tasks.maniskill.base import ManiSkillTask, build_box, register_task
from vilc_tasks.maniskill.robots import Panda
from vilc_tasks.specs.push import (
    CUBE_HALF,
    CUBE_START,
    PushParams,
    PushTaskMixin,
    push_heading,
)

#: Where the closed fingers start, behind the cube face they push (m). ManiSkill's Panda fingers
#: (``panda_v2.urdf``) are flat in front from 9.5 mm below the TCP to 28.6 mm above it and
#: 8.8 mm deep along the push, and 11 mm deep from 24 mm above the TCP. With the TCP at
#: robosuite's 25 mm (the cube's mid-height) that deeper part would catch the cube's top edge
#: (1 mm of overlap), tip the cube and let it slip off. At 27 mm only the flat front touches,
#: the whole face from 17.5 mm up; a 9.5 mm standoff leaves 0.7 mm to the face at t = 0.
TCP_HEIGHT = 0.027  # TCP above the table
TCP_STANDOFF = 0.0095  # TCP behind the cube face, along the push
PARK = (0.6, 0.6, CUBE_HALF)  # m: on the ground beside the table while the gripper moves into place


@register_task(PushParams)
class Push(PushTaskMixin, ManiSkillTask):
    """**Task card - Push** (thesis ch. 10 task b, ch. 11 task c; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.Push`): ManiSkill's Panda
    with its fingers closed (agent ``panda``, control mode ``"vic"``, action ``[K_x, K_y
    normalised, gripper]``, the gripper part held closed by the vilc interface) rests against
    a 5 cm cube turned 45 deg so that one face is normal to the push direction, on a table with
    friction. At ``t_command`` the end-effector reference moves ``offset`` = (0.10, 0.10) m over
    ``ramp_time`` s; the cube's target is its start plus the same offset. Stiffness in x and y
    must rise to overcome the cube's inertia and friction, then fall.

    **Adapted stiffness**: K_x, K_y in [20, 2000] N/m; K_z fixed at 1000 N/m.

    **Randomisation**: cube mass ~ U(``mass_range``) kg (default 0.5-3.0, thesis ch. 11), drawn
    from the core's generator; the inertia scales with it.

    **Friction**: cube and table both ``table_friction`` (static = dynamic; PhysX averages the
    two materials, so the cube slides at ``table_friction``, as with MuJoCo's max rule on robosuite).

    **Success**: the cube's centre ends within 1 cm of its target (``info["is_success"]``,
    ManiSkill's ``evaluate()["is_success"]``; it does not end the episode). **Metrics**: cube
    distance to target (m), success, cube mass (kg), deviation of the end-effector from its
    reference.
    """

    AGENT = Panda
    GRIPPER_COMMAND = 1.0  # closed
    CONTACT_OFFSET = 0.005  # m
    TCP_HEIGHT = TCP_HEIGHT
    TCP_STANDOFF = TCP_STANDOFF
    TASK_STATE = ("cube_mass", "cube_target", "start_pos")

    # --- scene ----------------------------------------------------------------------------------
    def _material(self) -> Any:
        f = self.table_friction
        return sapien.pysapien.physx.PhysxMaterial(f, f, 0.0)

    def _load_objects(self, options: dict) -> None:
        for body in self.table._bodies:
            for shape in body.get_collision_shapes():
                shape.set_physical_material(self._material())
        self.cube = build_box(self.scene, "cube", (CUBE_HALF,) * 3, PARK, (0.8, 0.2, 0.2, 1), kind="dynamic",
                              density=1000.0, friction=self.table_friction)
        body = self.cube._bodies[0]
        self._base_mass = float(body.mass)
        self._base_inertia = np.asarray(body.inertia, dtype=float).copy()

    def _place_cube(self, p: Sequence[float], yaw: float = 0.0) -> None:
        self.cube.set_pose(sapien.Pose(p=[float(v) for v in p], q=[np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))
        self.cube.set_linear_velocity(torch.zeros(1, 3))
        self.cube.set_angular_velocity(torch.zeros(1, 3))

    def _init_objects(self, options: dict) -> None:
        self._place_cube(PARK)  # out of the way while the gripper moves into place

    def _set_cube_mass(self, mass: float) -> None:
        """The cube's mass (kg); the inertia scales with it."""
        body = self.cube._bodies[0]
        body.set_mass(mass)
        body.set_inertia((self._base_inertia * mass / self._base_mass).astype(np.float32))
        self.cube_mass = mass

    def _restore_task_objects(self) -> None:
        self._set_cube_mass(self.cube_mass)

    def _episode_start(self) -> None:
        core = self.core
        self._set_cube_mass(float(core.rng.uniform(*self.mass_range)))
        # fingers closed (the base's reset set the gripper target): move above the contact point,
        # the hand turned to face the push (the settle before left it heading along world x), then down to it
        heading = push_heading(self.offset)
        contact = self.contact_point()
        core.settle(0.8, target=contact + [0.0, 0.0, 0.1], yaw=heading)
        core.settle(0.6, target=contact)
        self._place_cube(CUBE_START, yaw=heading)
        self.cube_target = np.array(CUBE_START) + self.offset
        self.start_pos = core.home_pos.copy()

    # --- readings -------------------------------------------------------------------------------
    def cube_pos(self) -> np.ndarray:
        """Centre of the cube (m, world)."""
        return self.cube.pose.p[0].cpu().numpy().astype(float)

