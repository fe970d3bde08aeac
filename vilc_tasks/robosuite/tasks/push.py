"""Push: push a cube over a surface with friction to a target 10 cm away in x and y."""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.objects import BoxObject

from vilc_tasks.robosuite.scene import TABLE_TOP, VilcTask, setup_task, table_model
from vilc_tasks.specs.push import SUCCESS_RADIUS, PushTaskMixin  # noqa: F401 (SUCCESS_RADIUS re-exported)
from vilc_tasks.specs.tasks import PUSH

CUBE_HALF = 0.025  # m


class Push(PushTaskMixin, VilcTask, ManipulationEnv):
    """**Task card - Push** (thesis ch. 10 task b, ch. 11 task c)

    **Overview**: the closed Panda gripper rests against a 5 cm cube (turned 45 deg so
    one face is normal to the push direction) on a table with friction. At
    ``t_command`` the end-effector reference moves ``offset`` = (0.10, 0.10) m over
    ``ramp_time`` s; the cube's target is its start plus the same offset. Stiffness in
    x and y must rise to overcome the cube's inertia and friction, then fall.

    **Adapted stiffness**: K_x, K_y in [20, 2000] N/m; K_z fixed at 1000 N/m.

    **Randomisation**: cube mass ~ U(``mass_range``) kg (default 0.5-3.0, thesis ch. 11;
    ch. 10 used 0.5-1.0).

    **Success**: the cube's centre ends within 1 cm of its target. **Metrics**: cube
    distance to target (m), success, deviation of the end-effector from its reference.

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.scene.VilcTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    SPEC = PUSH
    GRIPPER_COMMAND = 1.0

    def __init__(
        self,
        robots: Any = "Panda",
        mass_range: Sequence[float] = (0.5, 3.0),
        offset: Sequence[float] = (0.1, 0.1),
        t_command: float = 0.5,
        ramp_time: float = 1.0,
        table_friction: float = 0.4,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        lo, hi = (float(m) for m in mass_range)
        if not 0 < lo <= hi:
            raise ValueError(f"mass_range must satisfy 0 < low <= high (kg), got {mass_range}")
        self.mass_range = (lo, hi)
        self.offset = np.array([*offset, 0.0], dtype=float)
        if self.offset.shape != (3,):
            raise ValueError(f"offset must be (dx, dy) in m, got {offset}")
        self.t_command, self.ramp_time = float(t_command), max(float(ramp_time), 1e-6)
        self.table_friction = float(table_friction)
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=controller_overrides, controller_configs=controller_configs,
            control_freq=control_freq, horizon=horizon, gripper_types="default",
        ))

    def _load_model(self) -> None:
        super()._load_model()
        self.cube = BoxObject(name="cube", size=[CUBE_HALF] * 3, rgba=[0.8, 0.2, 0.2, 1], density=1000.0,
                              friction=[self.table_friction, 5e-3, 1e-4])
        self.model = table_model(self, [self.cube], friction=self.table_friction)

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.cube_body = m.body_name2id(self.cube.root_body)
        self.cube_qpos = m.get_joint_qpos_addr(self.cube.joints[0])[0]
        self.cube_qvel = m.get_joint_qvel_addr(self.cube.joints[0])[0]
        self._base_mass = float(m.body_mass[self.cube_body])
        self._base_inertia = m.body_inertia[self.cube_body].copy()

    def _reset_internal(self) -> None:
        super()._reset_internal()
        core = self.core
        m, d = self.sim.model, self.sim.data
        mass = core.rng.uniform(*self.mass_range)
        m.body_mass[self.cube_body] = mass
        m.body_inertia[self.cube_body] = self._base_inertia * mass / self._base_mass
        self.cube_mass = mass
        # park the cube while the gripper moves into place behind it
        a, v = self.cube_qpos, self.cube_qvel
        d.qpos[a : a + 7] = [0.6, 0.6, TABLE_TOP + CUBE_HALF, 1, 0, 0, 0]
        d.qvel[v : v + 6] = 0.0
        gripper = self.robots[0].gripper["right"]
        self.robots[0].part_controllers["right_gripper"].set_goal(gripper.format_action(np.ones(gripper.dof)))
        arm = core.arm
        u = self.offset / np.linalg.norm(self.offset)
        cube_start = np.array([0.0, -0.05, TABLE_TOP + CUBE_HALF])
        contact = cube_start - (CUBE_HALF + 0.012) * u
        contact[2] = TABLE_TOP + 0.025
        arm.set_reference(contact + [0, 0, 0.1])
        core.settle(0.8, target=contact + [0, 0, 0.1], yaw=0.785)
        core.settle(0.6, target=contact)
        yaw = np.arctan2(u[1], u[0])
        d.qpos[a : a + 7] = [*cube_start, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qvel[v : v + 6] = 0.0
        self.sim.forward()
        self.cube_target = cube_start + self.offset
        self.start_pos = core.home_pos.copy()
        self._t = 0.0

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        core = self.core
        if policy_step:
            core.set_action(action[: self.SPEC.n_adapted])
        s = np.clip((self._t - self.t_command) / self.ramp_time, 0.0, 1.0)
        core.goal_pos = self.start_pos + s * self.offset
        core.arm.set_reference(core.goal_pos)
        super()._pre_action(action, policy_step)
        self._t += self.model_timestep

    def cube_pos(self) -> np.ndarray:
        return self.sim.data.xpos[self.cube_body].copy()

