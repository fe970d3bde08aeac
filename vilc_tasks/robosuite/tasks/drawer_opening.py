"""DrawerOpening: pull a drawer open 15 cm along -x."""
from __future__ import annotations

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.robosuite.mjcf import DrawerObject
from vilc_tasks.specs.base import TABLE_TOP
from vilc_tasks.specs.drawer import APPROACH_OFFSET, CABINET_X, INSIDE_OFFSET, DrawerOpeningParams, DrawerTaskMixin


@register_task(DrawerOpeningParams)
class DrawerOpening(DrawerTaskMixin, RobosuiteTask, ManipulationEnv):
    """**Task card - DrawerOpening** (thesis ch. 11 task e, real robot only in the thesis)

    **Overview**: the closed Panda fingers hang inside a U-shaped drawer handle. At
    ``t_command`` the end-effector reference moves ``distance`` (0.15 m) towards the
    robot over ``ramp_time`` s. The drawer (2 kg, slide damping 10 N s/m, dry friction
    ~ U(6, 10) N, ``friction_range``) only follows if K_x is high enough to overcome its
    inertia and friction; once it is open the stiffness can fall again.

    **Adapted stiffness**: K_x in [20, 2000] N/m; K_y = K_z = 1000 N/m.

    **Parameters**: :class:`~vilc_tasks.specs.drawer.DrawerOpeningParams` (``distance``,
    ``t_command``, ``ramp_time``, ``friction_range``, ``damping``), by keyword.

    **Randomisation**: slide friction ~ U(``friction_range``) N.

    **Success**: the drawer ends at least 0.14 m open. **Metrics**: opening (m), success.

    **Measured figures**: docs/measurements.md (DrawerOpening).

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    GRIPPER_COMMAND = 1.0
    SETTLE_SECONDS = 0.8

    # --- scene --------------------------------------------------------------------------------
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

    def _init_objects(self, options: dict) -> None:
        m, d = self.sim.model, self.sim.data
        m.dof_frictionloss[self.slide_qvel] = self.core.rng.uniform(*self.friction_range)
        self.close_gripper()
        d.qpos[self.slide_qpos] = 0.0
        self.sim.forward()
        # fingertips between the handle bar and the drawer front, at the bar's height
        self._inside = d.site_xpos[self.handle_site].copy() + INSIDE_OFFSET

    def settle_target(self) -> np.ndarray:
        return self._inside + APPROACH_OFFSET

    # --- episode ------------------------------------------------------------------------------
    def _episode_start(self) -> None:
        core = self.core
        d = self.sim.data
        core.settle(0.6, target=self._inside)
        d.qpos[self.slide_qpos] = 0.0
        d.qvel[self.slide_qvel] = 0.0
        self.sim.forward()
        self.start_pos = core.home_pos.copy()

    def _substep_hook(self) -> None:
        self._set_pull_reference(self._t)

    def opening(self) -> float:
        """How far the drawer is open (m)."""
        return float(self.sim.data.qpos[self.slide_qpos])
