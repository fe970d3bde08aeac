"""Shared pieces of the robosuite tasks, used by composition (each task subclasses
robosuite's ``ManipulationEnv`` directly, one level deep).

:class:`TaskCore` owns the task's spec, cost weights and random generator and
knows how to read the VIC state, apply external pushes at the end-effector and
assemble the flat observation.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask

from vilc_tasks.controllers import load_config
from vilc_tasks.controllers.vic import cross3
from vilc_tasks.core import TABLE_TOP, TaskCoreBase, law_overrides, level_orientation  # noqa: F401 (TABLE_TOP re-exported)
from vilc_tasks.specs.base import TaskSpec, check_kwargs


#: robosuite keyword arguments every task accepts and forwards unchanged
ROBOSUITE_KWARGS = (
    "env_configuration", "base_types", "initialization_noise", "use_camera_obs", "use_object_obs",
    "reward_scale", "reward_shaping", "has_renderer", "has_offscreen_renderer", "render_camera",
    "render_collision_mesh", "render_visual_mesh", "render_gpu_device_id", "lite_physics", "ignore_done",
    "hard_reset", "camera_names", "camera_heights", "camera_widths", "camera_depths", "camera_segmentations",
    "renderer", "renderer_config", "seed",
)


#: accepted for compatibility with robosuite's env conventions; the reward is always the dense -C
_TASK_LEVEL_KWARGS = ("reward_scale", "reward_shaping", "use_object_obs")


def robosuite_defaults(kwargs: Dict[str, Any]) -> Dict[str, Any]:
    """Our defaults for robosuite's keyword arguments (no cameras, no noise), overridable."""
    kwargs = {k: v for k, v in kwargs.items() if k not in _TASK_LEVEL_KWARGS}
    out = dict(
        initialization_noise=None, use_camera_obs=False, has_renderer=False, has_offscreen_renderer=False,
    )
    out.update(kwargs)
    return out


def setup_task(
    env: Any,
    spec: TaskSpec,
    robots: Any,
    kwargs: Dict[str, Any],
    *,
    alpha_Q: Optional[float],
    alpha_R: Optional[float],
    controller_overrides: Optional[Dict[str, Any]],
    controller_configs: Optional[dict],
    control_freq: float,
    horizon: Optional[int],
    gripper_types: Any = "default",
    controller: str = "vic",
) -> Dict[str, Any]:
    """Validate a task's extra keyword arguments, attach its :class:`TaskCore` as ``env.core``
    and return the keyword arguments for ``ManipulationEnv.__init__``."""
    check_kwargs(type(env).__name__, kwargs, ROBOSUITE_KWARGS)
    robot = robots if isinstance(robots, str) else robots[0]
    env.core = TaskCore(env, spec, alpha_Q, alpha_R, controller=controller,
                        controller_overrides=controller_overrides, robot=robot)
    return dict(
        robots=robots, controller_configs=controller_configs or env.core.controller_config,
        gripper_types=gripper_types, control_freq=control_freq, horizon=horizon or spec.horizon,
        **robosuite_defaults(kwargs),
    )


def table_model(env: Any, objects: Sequence[Any] = (), friction: float = 1.0) -> ManipulationTask:
    """Robot placed at a 0.8 x 0.8 m table (top at ``TABLE_TOP``) with ``objects``; call after
    ``ManipulationEnv._load_model``."""
    robot_model = env.robots[0].robot_model
    robot_model.set_base_xpos(robot_model.base_xpos_offset["table"](0.8))
    arena = TableArena(table_full_size=(0.8, 0.8, 0.05), table_friction=(friction, 5e-3, 1e-4),
                       table_offset=(0, 0, TABLE_TOP))
    arena.set_origin([0, 0, 0])
    return ManipulationTask(mujoco_arena=arena, mujoco_robots=[r.robot_model for r in env.robots],
                            mujoco_objects=list(objects))


class VilcTask:
    """The robosuite-side task interface every task shares; mixed in before ``ManipulationEnv``
    (``class Push(VilcTask, ManipulationEnv)``). A task sets ``GRIPPER_COMMAND`` and extends
    :meth:`task_info`; it defines ``vilc_observation`` and ``episode_metrics`` itself."""

    GRIPPER_COMMAND = 0.0  # constant command of the gripper part (-1 open, 1 closed; none for the cup)

    def reward(self, action: Optional[np.ndarray] = None) -> float:
        return -self.core.cost()

    def _post_action(self, action: np.ndarray):
        reward, done, info = super()._post_action(action)
        info.update(self.task_info())
        return reward, done, info

    def task_info(self) -> Dict[str, Any]:
        """Per-step info: the core's step info (recorded into the episode statistics)."""
        return self.core.record(self.core.step_info())

    def _check_success(self) -> bool:
        return False

    def gripper_action(self) -> np.ndarray:
        return self.core.gripper_action(self.GRIPPER_COMMAND)

    def terminated(self) -> bool:
        return False

    def vilc_reset(self, seed: int) -> Dict[str, Any]:
        """Reset with our core seeded by ``seed``; returns the step info at t = 0."""
        self.core.seed(int(seed))
        self.reset()
        return self.core.step_info()

    def vilc_step(self, action: np.ndarray) -> tuple[bool, Dict[str, Any]]:
        """One env step with the law's action ``action`` (gripper part added); returns
        (horizon reached, per-step info)."""
        _, _, done, info = self.step(np.concatenate([action, self.gripper_action()]))
        return bool(done), info

    def render_frame(self) -> np.ndarray:
        """An RGB frame (H, W, 3) of the front camera."""
        return self.sim.render(camera_name="frontview", width=480, height=360)[::-1]


class TaskCore(TaskCoreBase):
    """:class:`~vilc_tasks.core.TaskCoreBase` on robosuite: the arm part, the pre-episode
    settle, pushes through ``xfrc_applied`` and the gripper command.

    Args:
        env: the robosuite environment that owns this core.
        spec, alpha_Q, alpha_R, controller, controller_overrides: see :class:`TaskCoreBase`.
        robot: robosuite robot name.
    """

    def __init__(
        self,
        env: Any,
        spec: TaskSpec,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller: str = "vic",
        controller_overrides: Optional[Dict[str, Any]] = None,
        robot: str = "Panda",
    ) -> None:
        super().__init__(spec, alpha_Q, alpha_R)
        self.env = env
        self.controller_config = load_config(controller, robot=robot,
                                             **law_overrides(spec, controller, controller_overrides))

    # --- simulator access -----------------------------------------------------------------
    @property
    def arm(self) -> Any:
        return self.env.robots[0].part_controllers["right"]

    def settle(self, seconds: float = 0.6, target: Optional[np.ndarray] = None, yaw: float = 0.0) -> None:
        """Level the tool, move it stiffly towards ``target`` (m, world; default: stay) for
        ``seconds`` and take the pose reached as home; ``yaw`` (rad) turns the tool about the
        vertical. Runs before t = 0 of the episode."""
        arm = self.arm
        start = arm.state.pos
        end = start if target is None else np.asarray(target, dtype=float)
        arm.set_reference(start, level_orientation(arm.state.rot, yaw))
        saved = arm.stiffness.copy()
        arm.set_stiffness(arm.k_max)
        env = self.env
        robot = env.robots[0]
        hold = np.zeros(robot.action_dim)  # stiffness action ignored: set_goal is not called here
        n = int(round(seconds / env.model_timestep))
        for i in range(n):
            arm.set_reference(start + min(1.0, 2.0 * i / n) * (end - start))
            env.sim.step1()
            robot.control(hold, policy_step=False)
            env.sim.step2()
        arm.set_stiffness(saved)
        self.take_home()

    def apply_push(self, force: np.ndarray) -> None:
        """Apply ``force`` (N, world) as a pure force at the end-effector point (no torque about it)."""
        st = self.arm.state
        d = st.d
        body = st.ft_body
        d.xfrc_applied[body, :3] = force
        d.xfrc_applied[body, 3:] = cross3(st.pos - d.xipos[body], force)
        self.push = np.asarray(force, dtype=float).copy()

    def gripper_action(self, value: float) -> np.ndarray:
        """Constant command for the gripper part (empty for the cup)."""
        return np.full(self.env.robots[0].gripper["right"].dof, value)
