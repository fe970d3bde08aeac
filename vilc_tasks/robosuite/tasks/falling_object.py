"""FallingObject: catch objects dropped into a cup held compliantly."""
from __future__ import annotations

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.objects import BallObject

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.specs.falling_object import (
    BALL_RADIUS,
    FallingObjectMixin,
    FallingObjectParams,
)


@register_task(FallingObjectParams)
class FallingObject(FallingObjectMixin, RobosuiteTask, ManipulationEnv):
    """**Task card - FallingObject** (thesis ch. 10 task a, ch. 11 task b)

    **Overview**: the arm carries a cup (``CupGripper``) and is compliant at rest
    (K_z at its minimum). Balls are dropped into the cup; the arm should hold its
    pose, stiffening only as much as the impact and the extra weight demand.

    **Adapted stiffness**: K_z in [20, 2000] N/m; K_x = K_y = 1000 N/m, orientation fixed.

    **Variants**:
      - ``"single"``: one 0.5 kg ball dropped at t = 0.5 s from U(0.5, 1.0) m above the cup,
        removed 1 s after it lands (30 steps);
      - ``"sequence"``: four balls of 0.25, 0.5, 0.75, 1.0 kg dropped every 2 s from
        U(0.5, 1.0) m, they stay in the cup (90 steps).

    **Parameters**: :class:`~vilc_tasks.specs.falling_object.FallingObjectParams` (``variant``,
    ``masses``, ``height_range``, ``drop_period``, ``first_drop``, ``hold_time``), by keyword.

    **Randomisation**: drop heights and a +-1 cm horizontal offset of each drop.

    **Metrics**: max/mean z deviation (m), peak sensed force (N), balls held in the cup at the end,
    ``balls_caught`` (in the cup when their hold ended; "sequence": at the end) and ``success``
    (every dropped ball caught).

    **Measured figures**: docs/measurements.md (FallingObject).

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    GRIPPER_TYPES = "CupGripper"

    # --- scene --------------------------------------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self.balls = [
            BallObject(name=f"ball{i}", size=[BALL_RADIUS], rgba=[0.2 + 0.2 * i, 0.3, 0.8 - 0.15 * i, 1],
                       solref=[0.004, 1.0], friction=[0.8, 0.005, 0.0001], density=1000.0)
            for i in range(len(self.masses))
        ]
        self.model = table_model(self, self.balls)

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.ball_body = [m.body_name2id(b.root_body) for b in self.balls]
        self.ball_qpos = [self.sim.model.get_joint_qpos_addr(b.joints[0])[0] for b in self.balls]
        self.ball_qvel = [self.sim.model.get_joint_qvel_addr(b.joints[0])[0] for b in self.balls]
        for body, mass in zip(self.ball_body, self.masses):
            scale = mass / m.body_mass[body]
            m.body_mass[body] = mass
            m.body_inertia[body] *= scale

    def _place(self, i: int, p: np.ndarray) -> None:
        d = self.sim.data
        a, v = self.ball_qpos[i], self.ball_qvel[i]
        d.qpos[a : a + 7] = [*p, 1, 0, 0, 0]
        d.qvel[v : v + 6] = 0.0

    def _park(self, i: int) -> None:
        d = self.sim.data
        a, v = self.ball_qpos[i], self.ball_qvel[i]
        d.qpos[a : a + 7] = [2.0 + 0.2 * i, 2.0, BALL_RADIUS, 1, 0, 0, 0]
        d.qvel[v : v + 6] = 0.0

    def _init_objects(self, options: dict) -> None:
        for i in range(len(self.balls)):
            self._park(i)

    def ball_pos(self, i: int) -> np.ndarray:
        """Centre of ball ``i`` (m, world)."""
        return self.sim.data.xpos[self.ball_body[i]].copy()
