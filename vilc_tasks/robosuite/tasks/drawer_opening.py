"""DrawerOpening: pull a drawer open 15 cm along -x."""
from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv

from vilc_tasks.robosuite.models import DrawerObject
from vilc_tasks.robosuite.scene import TABLE_TOP, VilcTask, setup_task, table_model
from vilc_tasks.specs.drawer import APPROACH_OFFSET, CABINET_X, INSIDE_OFFSET, DrawerTaskMixin, drawer_params
from vilc_tasks.specs.tasks import DRAWER_OPENING


class DrawerOpening(DrawerTaskMixin, VilcTask, ManipulationEnv):
    """**Task card - DrawerOpening** (thesis ch. 11 task e, real robot only in the thesis)

    **Overview**: the closed Panda fingers hang inside a U-shaped drawer handle. At
    ``t_command`` the end-effector reference moves ``distance`` (0.15 m) towards the
    robot over ``ramp_time`` s. The drawer (2 kg, slide damping 10 N s/m, dry friction
    8 N) only follows if K_x is high enough to overcome its inertia and friction;
    once it is open the stiffness can fall again.

    **Adapted stiffness**: K_x in [20, 2000] N/m; K_y = K_z = 1000 N/m.

    **Randomisation**: slide friction ~ U(``friction_range``) N.

    **Success**: the drawer ends at least 0.14 m open. **Metrics**: opening (m), success.

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.scene.VilcTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    SPEC = DRAWER_OPENING
    GRIPPER_COMMAND = 1.0

    def __init__(
        self,
        robots: Any = "Panda",
        distance: float = 0.15,
        t_command: float = 0.5,
        ramp_time: float = 1.5,
        friction_range: tuple = (6.0, 10.0),
        damping: float = 10.0,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        self.distance, self.t_command, self.ramp_time, self.friction_range = drawer_params(
            distance, t_command, ramp_time, friction_range)
        self.damping = float(damping)
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=controller_overrides, controller_configs=controller_configs,
            control_freq=control_freq, horizon=horizon, gripper_types="default",
        ))

    def _load_model(self) -> None:
        super()._load_model()
        self.drawer = DrawerObject("drawer", damping=self.damping, friction=self.friction_range[0])
        body = self.drawer.get_obj()
        body.set("pos", f"{CABINET_X} 0 {TABLE_TOP}")
        self.model = table_model(self, [self.drawer])

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.slide = m.joint_name2id("drawer_slide")
        self.slide_qpos = m.get_joint_qpos_addr("drawer_slide")
        self.slide_qvel = m.get_joint_qvel_addr("drawer_slide")
        self.handle_site = m.site_name2id("drawer_handle_site")

    def _reset_internal(self) -> None:
        super()._reset_internal()
        core = self.core
        m, d = self.sim.model, self.sim.data
        m.dof_frictionloss[self.slide_qvel] = core.rng.uniform(*self.friction_range)
        gripper = self.robots[0].gripper["right"]
        self.robots[0].part_controllers["right_gripper"].set_goal(gripper.format_action(np.ones(gripper.dof)))
        d.qpos[self.slide_qpos] = 0.0
        self.sim.forward()
        handle = d.site_xpos[self.handle_site].copy()
        # fingertips between the handle bar and the drawer front, at the bar's height
        inside = handle + INSIDE_OFFSET
        core.settle(0.8, target=inside + APPROACH_OFFSET)
        core.settle(0.6, target=inside)
        d.qpos[self.slide_qpos] = 0.0
        d.qvel[self.slide_qvel] = 0.0
        self.sim.forward()
        self.start_pos = core.home_pos.copy()
        self._t = 0.0

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        core = self.core
        if policy_step:
            core.set_action(action[: self.SPEC.n_adapted])
        self._set_pull_reference(self._t)
        super()._pre_action(action, policy_step)
        self._t += self.model_timestep

    def opening(self) -> float:
        """How far the drawer is open (m)."""
        return float(self.sim.data.qpos[self.slide_qpos])
