"""Shared pieces of the robosuite tasks, used by composition (each task subclasses
robosuite's ``ManipulationEnv`` directly, one level deep).

:class:`RobosuiteTaskCore` owns the task's spec, cost weights and random generator and
knows how to read the VIC state, apply external forces at the end-effector and
assemble the flat observation; :class:`RobosuiteTask` is the task side every task mixes in.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.observables import Observable, sensor

from vilc_tasks.controllers import SINGLE_ARM_ROBOTS, check_robot, load_config
from vilc_tasks.core import TaskCoreBase, TaskHooks, law_overrides, scale_weights
from vilc_tasks.robosuite.controllers import HeldSubstep, apply_point_force
from vilc_tasks.specs.base import TABLE_TOP, TaskSpec, check_kwargs
from vilc_tasks.specs.registry import SpecOf, register_task  # noqa: F401 (register_task for the task files)

#: robosuite keyword arguments every task accepts and forwards unchanged
ROBOSUITE_KWARGS = (
    "env_configuration", "base_types", "initialization_noise", "use_camera_obs", "use_object_obs",
    "reward_scale", "reward_shaping", "has_renderer", "has_offscreen_renderer", "render_camera",
    "render_collision_mesh", "render_visual_mesh", "render_gpu_device_id", "lite_physics", "ignore_done",
    "hard_reset", "camera_names", "camera_heights", "camera_widths", "camera_depths", "camera_segmentations",
    "renderer", "renderer_config", "seed",
)


def robosuite_defaults(kwargs: Dict[str, Any]) -> Dict[str, Any]:
    """Our defaults for robosuite's keyword arguments (no cameras, no noise), overridable; the
    task-level ones (``reward_scale``, ``reward_shaping``, ``use_object_obs``) are left out:
    :func:`setup_task` stores them on the env."""
    kwargs = {k: v for k, v in kwargs.items() if k not in TASK_LEVEL_DEFAULTS}
    out = dict(
        initialization_noise=None, use_camera_obs=False, has_renderer=False, has_offscreen_renderer=False,
    )
    out.update(kwargs)
    return out


#: robosuite's task-level keyword arguments and our defaults (robosuite's tasks store them on the env;
#: its ``GymWrapper`` reads ``reward_scale`` and ``use_object_obs``):
#:  - ``reward_scale``: None keeps the reward -C; a number s > 0 makes it s * (-C) (every cost weight
#:    is scaled, so the pure reward function and the gymnasium adapter see the same reward);
#:  - ``reward_shaping``: the tasks define only a dense reward, so only True is accepted;
#:  - ``use_object_obs``: True adds the observable ``task_obs`` (modality "object", so robosuite's
#:    dict holds it as ``object-state`` too): the task's flat observation (``spec.obs_layout``).
TASK_LEVEL_DEFAULTS = {"reward_scale": None, "reward_shaping": True, "use_object_obs": True}

#: our own task-level keyword arguments every task accepts (not robosuite's):
#:  - ``q_mode``: the cost's tracking weight Q, "constant" (default) or "linear" in the deviation
#:    (:data:`vilc_tasks.specs.base.Q_MODES`, slope :data:`~vilc_tasks.specs.base.LINEAR_Q_SLOPE`)
VILC_TASK_KWARGS = {"q_mode": None}


def check_robots(robots: Any) -> str:
    """The robot name of a task's ``robots`` argument (a name or a one-element list of one); a
    robot the tasks do not support, or several robots, raise ``ValueError`` naming the supported ones."""
    if isinstance(robots, (list, tuple)):
        if len(robots) != 1:
            raise ValueError(f"the tasks take one robot, got {list(robots)!r}; supported robots are "
                             f"{list(SINGLE_ARM_ROBOTS)}")
        robots = robots[0]
    return check_robot(robots)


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
    task_kwargs: Sequence[str] = (),
) -> Dict[str, Any]:
    """Validate a task's extra keyword arguments and robot, store robosuite's task-level settings
    (:data:`TASK_LEVEL_DEFAULTS`) on ``env``, attach its :class:`RobosuiteTaskCore` as ``env.core`` and
    return the keyword arguments for ``ManipulationEnv.__init__``. ``task_kwargs`` (the task's
    own keyword arguments, already taken) are named among the valid ones in the error."""
    own = {k: kwargs.pop(k, v) for k, v in VILC_TASK_KWARGS.items()}
    check_kwargs(type(env).__name__, kwargs, ROBOSUITE_KWARGS + tuple(VILC_TASK_KWARGS) + tuple(task_kwargs))
    robot = check_robots(robots)
    settings = {k: kwargs.get(k, v) for k, v in TASK_LEVEL_DEFAULTS.items()}
    if not settings["reward_shaping"]:
        raise ValueError(f"{type(env).__name__} defines only a dense reward (-C): reward_shaping must be True, "
                         f"got {settings['reward_shaping']!r}")
    env.reward_scale = settings["reward_scale"]
    env.reward_shaping = True
    env.use_object_obs = bool(settings["use_object_obs"])
    env.core = RobosuiteTaskCore(env, spec, alpha_Q, alpha_R, q_mode=own["q_mode"], controller=controller,
                                 controller_overrides=controller_overrides, robot=robot, reward_scale=env.reward_scale)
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


class RobosuiteTask(TaskHooks):
    """The robosuite-side task every task shares; mixed in before ``ManipulationEnv``
    (``@register_task(PushParams) class Push(PushTaskMixin, RobosuiteTask, ManipulationEnv)``).

    A task sets ``GRIPPER_TYPES`` and ``GRIPPER_COMMAND``, builds its scene (``_load_model``,
    ``_setup_references``) and fills in the hooks of :class:`~vilc_tasks.core.TaskHooks`; this
    class takes the task's parameters (its ``PARAMS`` fields, by keyword) and robosuite's keyword
    arguments, and does the bookkeeping: the core's action, the task clock, the episode start.

    robosuite's conventions, as its own tasks follow them:
      - ``robots``: one of :data:`~vilc_tasks.controllers.SINGLE_ARM_ROBOTS` (Panda, Sawyer, UR5e,
        IIWA, Kinova3, Jaco, each with its default gripper unless the task mounts a tool); any
        other robot, or several, raise ``ValueError`` naming the supported ones;
      - ``seed``: robosuite's ``MujocoEnv`` keeps ``self.rng = default_rng(seed)``; the task's own
        generator is spawned from it, so two envs built with one seed give the same model XML,
        resets and steps (the gymnasium adapter reseeds both at each ``reset(seed=...)``);
      - ``reward_scale``: None (default) keeps the reward -C; s > 0 makes it s * (-C);
      - ``reward_shaping``: the reward is always dense; only True (the default) is accepted;
      - ``q_mode`` (ours): the cost's Q "constant" (default) or "linear" in the deviation;
      - ``use_object_obs`` (default True): adds the observable ``task_obs``, the task's flat
        observation (``core.spec.obs_layout``), modality "object", so it is also the dict's
        ``object-state`` and ``robosuite.wrappers.GymWrapper`` puts it before
        ``robot0_proprio-state``.
    """

    BACKEND = "robosuite"
    SPEC = SpecOf()
    GRIPPER_COMMAND = 0.0  # constant command of the gripper part (-1 open, 1 closed; none for the cup)
    #: the gripper the task mounts; a task whose ``GRIPPER_CHOICE`` is True also takes ``gripper_types``
    GRIPPER_TYPES: Any = "default"
    GRIPPER_CHOICE = False
    #: whether robosuite's ``set_goal`` takes the law's part of the action on a policy step (a task
    #: that applies its action itself sets False)
    ROBOT_SETS_GOAL = True

    def __init__(
        self,
        robots: Any = "Panda",
        *,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        gripper_types = kwargs.pop("gripper_types", self.GRIPPER_TYPES) if self.GRIPPER_CHOICE else self.GRIPPER_TYPES
        params = self._take_params(kwargs)
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=self._controller_overrides(controller_overrides),
            controller_configs=controller_configs, control_freq=control_freq,
            horizon=horizon or params.default_horizon(control_freq), gripper_types=gripper_types,
            controller=params.control_law, task_kwargs=params.field_names(),
        ))

    def reward(self, action: Optional[np.ndarray] = None) -> float:
        """-C, times ``reward_scale`` when that is set (the core's cost weights carry the scale)."""
        return -self.core.cost()

    # --- robosuite hooks ----------------------------------------------------------------------
    def _load_model(self) -> None:
        # robosuite's MujocoEnv sets ``self.rng`` (from ``seed=``) just before its first _load_model
        self.core.follow_env_rng()
        super()._load_model()

    def _reset_internal(self) -> None:
        super()._reset_internal()
        # robosuite resets the gripper part's goal to its joint velocities, which have more entries than
        # the gripper has actuators on every gripper but the Panda's: start from the zero command
        # (robosuite's own default for a gripper part without a goal) until the task sets one
        robot = self.robots[0]
        grip = robot.part_controllers.get("right_gripper")
        if grip is not None and robot.gripper["right"].dof > 0:
            grip.set_goal(np.zeros(grip.control_dim))
        self._init_objects({})
        self._begin_task_episode()
        # robosuite builds the robot's controllers anew at every reset
        self._held_substep = HeldSubstep.build(self.robots[0])

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        if policy_step:
            law = self._law_action(action)
            self.core.set_action(law[: self.SPEC.n_adapted])
            self._pre_step(law)
        self._substep_hook()
        held = None if policy_step else getattr(self, "_held_substep", None)
        if held is None:
            super()._pre_action(action, policy_step and self.ROBOT_SETS_GOAL)
        else:
            held()
        self._t += self.model_timestep
        self._post_control_hook()

    def _post_control_hook(self) -> None:
        """Task logic after the controller's update of a physics substep, the clock advanced (hook)."""

    def close_gripper(self) -> None:
        """Command the gripper part closed (the fingers close over the next substeps)."""
        gripper = self.robots[0].gripper["right"]
        self.robots[0].part_controllers["right_gripper"].set_goal(gripper.format_action(np.ones(gripper.dof)))

    def _setup_observables(self):
        observables = super()._setup_observables()
        if self.use_object_obs:
            @sensor(modality="object")
            def task_obs(obs_cache):
                return self.vilc_observation()

            observables["task_obs"] = Observable(name="task_obs", sensor=task_obs, sampling_rate=self.control_freq)
        return observables

    def _post_action(self, action: np.ndarray):
        reward, done, info = super()._post_action(action)
        info.update(self.task_info())
        return reward, done, info

    def gripper_action(self) -> np.ndarray:
        return self.core.gripper_action(self.GRIPPER_COMMAND)

    def vilc_reset(self, seed: int) -> Dict[str, Any]:
        """Reset with our core seeded by ``seed`` (and robosuite's own generator, which draws the
        robot's ``initialization_noise``, from it); returns the step info at t = 0."""
        self.core.seed(int(seed))
        self.rng = np.random.default_rng([int(seed), 1])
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


class RobosuiteTaskCore(TaskCoreBase):
    """:class:`~vilc_tasks.core.TaskCoreBase` on robosuite: the arm part, the physics substep
    of the pre-episode settle, external forces through ``xfrc_applied`` and the gripper command.

    Args:
        env: the robosuite environment that owns this core.
        spec, alpha_Q, alpha_R, q_mode, controller, controller_overrides: see :class:`TaskCoreBase`.
        robot: robosuite robot name.
        reward_scale: None, or s > 0: every cost weight times s (the reward becomes s * (-C)).

    The core's generator follows robosuite's seeding: it is spawned from the env's ``rng``
    (``MujocoEnv(seed=...)``), so two envs built with one seed draw the same models, resets and
    steps; :meth:`seed` (the gymnasium adapter's reset seed) replaces it.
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
        reward_scale: Optional[float] = None,
        q_mode: Optional[str] = None,
    ) -> None:
        super().__init__(spec, alpha_Q, alpha_R, q_mode)
        self.weights = scale_weights(self.weights, reward_scale)
        self.env = env
        self._rng_parent: Optional[np.random.Generator] = None
        self.controller_config = load_config(controller, robot=robot,
                                             **law_overrides(spec, controller, controller_overrides))

    def follow_env_rng(self) -> None:
        """Spawn the core's generator from the env's ``rng`` the first time the env has one (in
        ``MujocoEnv.__init__``, before the first model load); spawning leaves the env's own stream
        untouched. Later model loads (hard resets) keep the core's generator."""
        parent = getattr(self.env, "rng", None)
        if self._rng_parent is None and parent is not None:
            self._rng_parent = parent
            self.rng = parent.spawn(1)[0]

    # --- simulator access -----------------------------------------------------------------
    @property
    def arm(self) -> Any:
        return self.env.robots[0].part_controllers["right"]

    def substeps_in(self, seconds: float) -> int:
        """The number of MuJoCo steps (``model_timestep``) lasting ``seconds``."""
        return int(round(seconds / self.env.model_timestep))

    def substep(self) -> None:
        """One MuJoCo step outside an env step: the robot's controllers run on a held action (the
        law keeps its reference and gains: ``set_goal`` is not called), the applied force acts."""
        env = self.env
        robot = env.robots[0]
        env.sim.step1()
        robot.control(np.zeros(robot.action_dim), policy_step=False)
        env.sim.step2()

    def apply_external_force(self, force: np.ndarray) -> None:
        """Apply ``force`` (N, world) as a pure force at the end-effector point (no torque about it)."""
        st = self.arm.state
        d = st.d
        self.external_force = np.array(force, dtype=float)
        apply_point_force(d.xfrc_applied, d.xipos, d.site_xpos, st.ft_body, st.site_id, self.external_force)

    def gripper_action(self, value: float) -> np.ndarray:
        """Constant command for the gripper part (empty for the cup)."""
        return np.full(self.env.robots[0].gripper["right"].dof, value)
