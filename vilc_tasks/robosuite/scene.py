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
from vilc_tasks.controllers.vic import action_to_stiffness, cross3, orientation_error
from vilc_tasks.specs.base import CostWeights, TaskSpec, check_kwargs, impedance_cost

TABLE_TOP = 0.8  # m, height of the table surface in every task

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


def level_orientation(R: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation with the tool z axis pointing straight down, heading of ``R`` turned by ``yaw`` (rad)."""
    z = np.array([0.0, 0.0, -1.0])
    x = R[:, 0] - np.dot(R[:, 0], z) * z
    x /= np.linalg.norm(x)
    c, s = np.cos(yaw), np.sin(yaw)
    x = c * x + s * np.cross([0.0, 0.0, 1.0], x)
    return np.column_stack([x, np.cross(z, x), z])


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


class TaskCore:
    """State and helpers shared by the task environments.

    Args:
        env: the robosuite environment that owns this core.
        spec: the task's backend-neutral spec.
        alpha_Q, alpha_R: cost scale factors (None keeps the spec's defaults).
        controller: controller config name for the arm: "vic" (stiffness tasks; the spec's
            adapted axes and bounds are passed on), "vic_force" or "hfmc" (force-tracking tasks;
            the spec's action bounds become the controller's gain bounds).
        controller_overrides: extra config fields for the arm controller.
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
        self.env = env
        self.spec = spec
        self.weights: CostWeights = spec.cost_weights(alpha_Q, alpha_R)
        overrides: Dict[str, Any] = dict(reference="task")
        if controller == "vic":
            overrides.update(adapted_dofs=spec.adapted_dofs, stiffness_min=spec.k_min,
                             stiffness_max=spec.k_max, stiffness=spec.fixed_stiffness)
        elif controller == "vic_force":
            overrides.update(stiffness=spec.fixed_stiffness, gamma_p_bounds=spec.action_bounds[0],
                             gamma_d_bounds=spec.action_bounds[1])
        elif controller == "hfmc":
            overrides.update(k_lambda_bounds=spec.action_bounds[0], d_lambda_bounds=spec.action_bounds[1])
        overrides.update(controller_overrides or {})
        self.controller_config = load_config(controller, robot=robot, **overrides)
        self.rng = np.random.default_rng()
        self.push = np.zeros(3)
        self.goal_pos = np.zeros(3)
        self.home_pos = np.zeros(3)
        self._last_action = np.zeros(spec.n_adapted)
        self.reset_stats()

    # --- simulator access -----------------------------------------------------------------
    @property
    def arm(self) -> Any:
        return self.env.robots[0].part_controllers["right"]

    def seed(self, seed: Optional[int]) -> None:
        self.rng = np.random.default_rng(seed)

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
        arm.set_reference(arm.state.pos)
        self.home_pos = arm.state.pos.copy()
        self.goal_pos = self.home_pos.copy()
        self.reset_stats()

    def apply_push(self, force: np.ndarray) -> None:
        """Apply ``force`` (N, world) as a pure force at the end-effector point (no torque about it)."""
        st = self.arm.state
        d = st.d
        body = st.ft_body
        d.xfrc_applied[body, :3] = force
        d.xfrc_applied[body, 3:] = cross3(st.pos - d.xipos[body], force)
        self.push = np.asarray(force, dtype=float).copy()

    # --- observation / reward --------------------------------------------------------------
    def set_action(self, action: np.ndarray) -> None:
        self._last_action = np.asarray(action, dtype=float)

    def observation(self, extras: Optional[Dict[str, np.ndarray]] = None,
                    action_values: Optional[np.ndarray] = None) -> np.ndarray:
        """Flat observation in the spec's layout; ``action_values`` fills the action entry
        (default: the applied stiffness of the adapted axes)."""
        arm = self.arm
        st = arm.state
        if action_values is None:
            action_values = arm.applied_stiffness[arm.adapted]
        parts = [st.pos, st.twist()[:3], arm.last_wrench[:3], self.goal_pos, action_values]
        for name, n in self.spec.extras:
            parts.append(np.asarray(extras[name], dtype=float).reshape(n))
        return np.concatenate(parts).astype(np.float32)

    def cost(self) -> float:
        arm = self.arm
        st = arm.state
        K = action_to_stiffness(self._last_action, self.spec.k_min, self.spec.k_max)
        return float(impedance_cost(self.goal_pos - st.pos, -st.twist()[:3], K, self.weights))

    def gripper_action(self, value: float) -> np.ndarray:
        """Constant command for the gripper part (empty for the cup)."""
        return np.full(self.env.robots[0].gripper["right"].dof, value)

    def reset_stats(self) -> None:
        self._stats = {"n": 0, "dev_sum": 0.0, "dev_max": 0.0, "k_sum": 0.0, "f_max": 0.0}

    def record(self, info: Dict[str, Any]) -> Dict[str, Any]:
        """Accumulate episode statistics from one step's info; returns the info."""
        s = self._stats
        s["n"] += 1
        s["dev_sum"] += info["deviation"]
        s["dev_max"] = max(s["dev_max"], info["deviation"])
        s["k_sum"] += float(np.mean(info["stiffness"][list(self.spec.adapted_index)]))
        s["f_max"] = max(s["f_max"], float(np.linalg.norm(info["f_ext_peak"])))
        return info

    def episode_metrics(self) -> Dict[str, float]:
        s, n = self._stats, max(self._stats["n"], 1)
        return {
            "mean_deviation_m": s["dev_sum"] / n,
            "max_deviation_m": s["dev_max"],
            "mean_stiffness": s["k_sum"] / n,
            "max_force_n": s["f_max"],
        }

    def step_info(self) -> Dict[str, Any]:
        arm = self.arm
        st = arm.state
        return {
            "stiffness": np.array(arm.applied_stiffness),
            "f_ext": arm.last_wrench[:3].copy(),
            "f_ext_peak": arm.peak_wrench[:3].copy(),
            "eef_pos": st.pos,
            "goal_pos": self.goal_pos.copy(),
            "deviation": float(np.linalg.norm(self.goal_pos - st.pos)),
            "push": self.push.copy(),
            "orientation_error": float(np.linalg.norm(orientation_error(arm.goal_ori, st.rot))),
        }
