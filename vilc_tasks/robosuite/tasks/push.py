"""Push: push a cube over a surface with friction to a target 10 cm away in x and y."""
from __future__ import annotations

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.objects import BoxObject

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.specs.base import TABLE_TOP
from vilc_tasks.specs.push import (
    CUBE_HALF,
    CUBE_START,
    PushParams,
    PushTaskMixin,
    push_heading,
)

PARK = (0.6, 0.6, TABLE_TOP + CUBE_HALF)  # m, world: the cube waits here while the gripper moves into place


@register_task(PushParams)
class Push(PushTaskMixin, RobosuiteTask, ManipulationEnv):
    """**Task card - Push** (thesis ch. 10 task b, ch. 11 task c)

    **Overview**: the closed Panda gripper rests against a 5 cm cube (turned 45 deg so
    one face is normal to the push direction) on a table with friction. At
    ``t_command`` the end-effector reference moves ``offset`` = (0.10, 0.10) m over
    ``ramp_time`` s; the cube's target is its start plus the same offset. Stiffness in
    x and y must rise to overcome the cube's inertia and friction, then fall.

    **Adapted stiffness**: K_x, K_y in [20, 2000] N/m; K_z fixed at 1000 N/m.

    **Parameters**: :class:`~vilc_tasks.specs.push.PushParams` (``mass_range``, ``offset``,
    ``t_command``, ``ramp_time``, ``table_friction``), by keyword.

    **Randomisation**: cube mass ~ U(``mass_range``) kg (default 0.5-3.0, thesis ch. 11;
    ch. 10 used 0.5-1.0).

    **Success**: the cube's centre ends within 1 cm of its target. **Metrics**: cube
    distance to target (m), success, deviation of the end-effector from its reference.

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    GRIPPER_COMMAND = 1.0
    TCP_STANDOFF = 0.012  # m, see PushTaskMixin.contact_point
    TCP_HEIGHT = 0.025  # m, the cube's mid-height

    # --- scene --------------------------------------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self._base_mass = None  # read from this model in _setup_references
        self.cube = BoxObject(name="cube", size=[CUBE_HALF] * 3, rgba=[0.8, 0.2, 0.2, 1], density=1000.0,
                              friction=[self.table_friction, 5e-3, 1e-4])
        self.model = table_model(self, [self.cube], friction=self.table_friction)

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.cube_body = m.body_name2id(self.cube.root_body)
        self.cube_qpos = m.get_joint_qpos_addr(self.cube.joints[0])[0]
        self.cube_qvel = m.get_joint_qvel_addr(self.cube.joints[0])[0]
        # robosuite calls this at every reset, soft ones too, when the cube has the mass the last
        # reset drew: the base mass and inertia are the compiled model's, read once, so that a
        # reset's inertia does not depend (in its last bits) on the mass drawn before it.
        if self._base_mass is None:
            self._base_mass = float(m.body_mass[self.cube_body])
            self._base_inertia = m.body_inertia[self.cube_body].copy()

    def _place_cube(self, p: np.ndarray, yaw: float = 0.0) -> None:
        d = self.sim.data
        a, v = self.cube_qpos, self.cube_qvel
        d.qpos[a : a + 7] = [*p, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qvel[v : v + 6] = 0.0

    def _init_objects(self, options: dict) -> None:
        m = self.sim.model
        mass = self.core.rng.uniform(*self.mass_range)
        m.body_mass[self.cube_body] = mass
        m.body_inertia[self.cube_body] = self._base_inertia * mass / self._base_mass
        self.cube_mass = mass
        self._place_cube(PARK)
        self.close_gripper()

    # --- episode ------------------------------------------------------------------------------
    def _settle(self) -> None:
        # above the contact point, the hand turned to face the push
        above = self.contact_point() + [0, 0, 0.1]
        self.core.arm.set_reference(above)
        self.core.settle(0.8, target=above, yaw=push_heading(self.offset))

    def _episode_start(self) -> None:
        core = self.core
        core.settle(0.6, target=self.contact_point())
        self._place_cube(np.array(CUBE_START), yaw=push_heading(self.offset))
        self.sim.forward()
        self.cube_target = np.array(CUBE_START) + self.offset
        self.start_pos = core.home_pos.copy()

    def cube_pos(self) -> np.ndarray:
        return self.sim.data.xpos[self.cube_body].copy()

