"""FallingObject on ManiSkill: catch balls dropped into a cup held compliantly."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import sapien
import torch

from vilc_tasks.maniskill.base import ManiSkillTask, register_task
from vilc_tasks.maniskill.robots import PandaCup
from vilc_tasks.specs.falling_object import BALL_RADIUS, FallingObjectMixin, FallingObjectParams

BALL_FRICTION = 0.8


@register_task(FallingObjectParams)
class FallingObject(FallingObjectMixin, ManiSkillTask):
    """**Task card - FallingObject** (thesis ch. 10 task a, ch. 11 task b; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.FallingObject`): the Panda
    carries the cup (agent ``vilc_panda_cup``, control mode ``"vic"``) and is compliant at rest.
    Balls (radius 3 cm, friction 0.8, no restitution) are dropped into the cup; the arm should
    hold its pose, stiffening only as much as the impact and the extra weight demand.

    **Adapted stiffness**: K_z in [20, 2000] N/m; K_x = K_y = 1000 N/m, orientation fixed.

    **Variants**:
      - ``"single"``: one 0.5 kg ball dropped at t = 0.5 s from U(0.5, 1.0) m above the cup,
        removed 1 s after it lands (30 steps);
      - ``"sequence"``: four balls of 0.25, 0.5, 0.75, 1.0 kg dropped every 2 s from
        U(0.5, 1.0) m; they stay in the cup (90 steps: pass ``max_episode_steps=90`` to
        ``gym.make("VILC-FallingObject-v1", variant="sequence", ...)``, whose registered
        limit is the single variant's 30).

    **Randomisation**: drop heights and a +-1 cm horizontal offset of each drop (the core's
    generator). Balls not in play wait on the ground far from the robot.

    **Physics**: the scene's PhysX ``contact_offset`` is ``contact_offset``, 5 mm by default
    (ManiSkill's default is 2 cm; small objects want less). A ball's impact shows in
    ``f_ext_peak``, a fraction of m v / dt. Resting in the cup, it adds its weight to ``f_ext``,
    and the static sag is about m g / K_z.

    **Unlike robosuite**, the impact moves the cup a lot. robosuite gives every Panda joint an
    armature of 5 / (i + 1) kg m^2, and ManiSkill's Panda has none, so the cup (0.2 m out on its
    bracket) has a far smaller effective mass at the TCP. On impact the wrist torques (12 N m)
    saturate: even at K_z = 2000 N/m the cup drops by centimetres and tilts, where robosuite's
    moves by millimetres. Then the ball bounces, or rolls, for a while. In the sequence the stiff
    arm's rebound throws balls out of the cup; a compliant one keeps all four.

    **Metrics**: max/mean z deviation (m), peak sensed force (N), balls held in the cup at the end,
    ``balls_caught`` (in the cup when their hold ended; "sequence": at the end) and ``success``
    (every dropped ball caught).

    **Measured figures**: docs/measurements.md (FallingObject).
    """

    AGENT = PandaCup
    CONTACT_OFFSET = 0.005  # m
    TASK_STATE = ("drop_times", "remove_times", "drop_heights", "drop_offsets", "_dropped", "_removed", "_caught")
    balls: Sequence[Any] = ()

    # --- scene ----------------------------------------------------------------------------------
    def _load_objects(self, options: dict) -> None:
        material = sapien.pysapien.physx.PhysxMaterial(BALL_FRICTION, BALL_FRICTION, 0.0)
        volume = 4.0 / 3.0 * np.pi * BALL_RADIUS**3
        self.balls = []
        for i, mass in enumerate(self.masses):
            b = self.scene.create_actor_builder()
            b.add_sphere_collision(radius=BALL_RADIUS, material=material, density=mass / volume)
            color = [0.2 + 0.2 * (i % 4), 0.3, 0.8 - 0.15 * (i % 4), 1.0]
            b.add_sphere_visual(radius=BALL_RADIUS, material=sapien.render.RenderMaterial(base_color=color))
            b.initial_pose = sapien.Pose(p=self._park_pos(i))
            self.balls.append(b.build(name=f"ball{i}"))

    @staticmethod
    def _park_pos(i: int) -> list:
        return [2.0 + 0.2 * i, 2.0, BALL_RADIUS]

    def _place(self, i: int, p: Sequence[float]) -> None:
        ball = self.balls[i]
        ball.set_pose(sapien.Pose(p=[float(v) for v in p]))
        ball.set_linear_velocity(torch.zeros(1, 3))
        ball.set_angular_velocity(torch.zeros(1, 3))

    def _park(self, i: int) -> None:
        self._place(i, self._park_pos(i))

    def _init_objects(self, options: dict) -> None:
        for i in range(len(self.balls)):
            self._park(i)

    # --- readings -------------------------------------------------------------------------------
    def ball_pos(self, i: int) -> np.ndarray:
        """Centre of ball ``i`` (m, world)."""
        return self.balls[i].pose.p[0].cpu().numpy().astype(float)

    def ball_masses(self) -> np.ndarray:
        """The simulated ball masses (kg)."""
        return np.array([float(b.get_mass()[0]) for b in self.balls])
