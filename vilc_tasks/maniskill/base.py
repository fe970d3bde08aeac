"""Shared pieces of the ManiSkill tasks: the task core on SAPIEN and the base environment.

Every task is a ManiSkill ``BaseEnv`` subclass registered with ``@register_env`` as
``VILC-<Task>-v1`` (ids ManiSkill does not use), CPU backend, one env per process. The
scene is laid out in robosuite's world frame (table top at ``TABLE_TOP`` = 0.8 m, robot base
at (-0.56, 0, 0.912), the same start joints and the same pre-episode settle), so both
backends report the same positions for the same physical situation.

Native ManiSkill use: ``gym.make("VILC-FallingObject-v1")`` gives batched torch
observations (``obs_mode="state"``: the agent's qpos and qvel, then our flat observation
under ``extra/vilc``), ``reward_mode="dense"`` (= -C of :func:`vilc_tasks.specs.reward`) and
the agent's action ``[our law's action, gripper (1, Panda with fingers)]``. The gymnasium
interface of :class:`vilc_tasks.envs.VilcEnv` (``gym.make("vilc/<Task>-v0",
backend="maniskill")``) uses :meth:`ManiSkillTask.vilc_reset` / :meth:`vilc_step`.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils.building.ground import build_ground
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from vilc_tasks.checks import finite_action
from vilc_tasks.controllers.config import ConfigError
from vilc_tasks.controllers.laws import rng_words, set_rng_words
from vilc_tasks.core import TaskCoreBase, TaskHooks, law_overrides
from vilc_tasks.maniskill.robots import Panda, task_agent
from vilc_tasks.maniskill.state import from_tensors, to_tensors, unflatten_state
from vilc_tasks.specs.base import TABLE_TOP, TaskSpec
from vilc_tasks.specs.registry import (  # noqa: F401 (register_task for the task files)
    SpecOf,
    register_task,
    variant_suffixes,
)


def _get(obj: Any, path: str) -> Any:
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def _set(obj: Any, path: str, value: Any) -> None:
    *parents, name = path.split(".")
    for p in parents:
        obj = getattr(obj, p)
    setattr(obj, name, value)


def _like(value: np.ndarray, template: Any) -> Any:
    """``value`` (float64 array) as the type and shape of ``template`` (the live attribute)."""
    if isinstance(template, (bool, np.bool_)):
        return bool(float(value) > 0.5)
    if isinstance(template, (int, np.integer)):
        return type(template)(int(round(float(value))))
    if isinstance(template, (float, np.floating)):
        return type(template)(float(value))
    if isinstance(template, np.ndarray):
        v = np.asarray(value).reshape(template.shape)
        return v > 0.5 if template.dtype == bool else v.astype(template.dtype)
    raise TypeError(f"cannot restore a task attribute of type {type(template).__name__}")


ROBOT_BASE = (-0.56, 0.0, 0.912)  # m, robosuite's Panda base on the table mount
#: robosuite's Panda start joints (rad)
INIT_QPOS = np.array([0.0, np.pi / 16.0, 0.0, -np.pi / 2.0 - np.pi / 3.0, 0.0, np.pi - 0.2, np.pi / 4])
SIM_FREQ = 500  # Hz, as robosuite's 2 ms step
TABLE_SIZE = (0.8, 0.8, 0.05)  # m


def build_box(scene: Any, name: str, half: Sequence[float], pos: Sequence[float], color: Sequence[float],
              kind: str = "static", density: float = 1000.0, friction: Optional[float] = None) -> Any:
    """A box actor (half sizes and position in m) built ``kind`` = "static", "kinematic" or "dynamic"."""
    b = scene.create_actor_builder()
    material = None
    if friction is not None:
        material = sapien.pysapien.physx.PhysxMaterial(friction, friction, 0.0)
    b.add_box_collision(half_size=list(half), material=material, density=density)
    b.add_box_visual(half_size=list(half), material=sapien.render.RenderMaterial(base_color=list(color)))
    b.initial_pose = sapien.Pose(p=list(pos))
    return getattr(b, f"build_{kind}")(name=name)


class ManiSkillTaskCore(TaskCoreBase):
    """:class:`~vilc_tasks.core.TaskCoreBase` on ManiSkill: the arm is our control mode's
    controller; external forces are applied at the end-effector every physics substep."""

    def __init__(self, env: "ManiSkillTask", spec: TaskSpec, alpha_Q: Optional[float],
                 alpha_R: Optional[float], q_mode: Optional[str] = None) -> None:
        super().__init__(spec, alpha_Q, alpha_R, q_mode)
        self.env = env

    @property
    def arm(self) -> Any:
        ctrl = self.env.agent.controller
        return ctrl.controllers["arm"] if hasattr(ctrl, "controllers") else ctrl

    def substeps_in(self, seconds: float) -> int:
        """The number of physics substeps (``sim_freq``) lasting ``seconds``."""
        return int(round(seconds * self.env.sim_freq))

    def substep(self) -> None:
        """Physics substep without an env step (the law runs, the external force acts)."""
        env = self.env
        env.agent.before_simulation_step()
        env.apply_external_force_now()
        env.scene.step()

    def apply_external_force(self, force: np.ndarray) -> None:
        """Set the external force (N, world) acting as a pure force at the end-effector point from now on."""
        self.external_force = np.asarray(force, dtype=float).copy()


class ManiSkillTask(TaskHooks, BaseEnv):
    """Base of our ManiSkill tasks. A task is registered with ``@register_task(<Task>Params)``
    (which registers ``VILC-<Task>-v1`` and its controller variants with ManiSkill), sets
    ``AGENT`` (agent class), builds its scene (``_load_objects``, ``_init_objects``) and fills in
    the hooks of :class:`~vilc_tasks.core.TaskHooks` (``_episode_start`` after the settle,
    ``_pre_step`` per env step, ``_substep_hook`` per physics substep after the controller's
    update, ``vilc_observation``, ``episode_metrics``). The control mode is the parameters'
    ``control_law``.

    Args:
        alpha_Q, alpha_R: cost scale factors (None: the spec's).
        q_mode: the cost's tracking weight Q, "constant" (default) or "linear" in the deviation
            (:data:`vilc_tasks.specs.base.Q_MODES`).
        controller_overrides: extra fields of the control law's config.
        horizon: episode length in agent steps (default: the parameters').
        sim_freq: physics rate (Hz; default ``SIM_FREQ``); the control rate is the spec's 10 Hz.
        contact_offset: PhysX contact offset (m, > 0) of a task whose ``CONTACT_OFFSET`` is set
            (its default).
        The task's parameters (the fields of its ``PARAMS``), by keyword.
        Other keyword arguments are ManiSkill's (``obs_mode``, ``reward_mode``, ``render_mode``, ...).
    """

    BACKEND = "maniskill"
    SUPPORTED_ROBOTS = ["panda", "vilc_panda_cup", "vilc_panda_sweep"]
    SUPPORTED_REWARD_MODES = ("dense", "normalized_dense", "none")
    SPEC = SpecOf()
    AGENT: type = Panda
    GRIPPER_COMMAND = 0.0  # robosuite convention: -1 open, 1 closed
    SIM_FREQ = SIM_FREQ
    #: default PhysX contact offset (m) of a task that takes ``contact_offset``; None: ManiSkill's, fixed
    CONTACT_OFFSET: Optional[float] = None
    #: ManiSkill's ``reconfiguration_freq`` default (None: ManiSkill's)
    RECONFIGURATION_FREQ: Optional[int] = None
    #: the task's attributes (dotted paths from the env: numbers, bools, fixed-shape arrays) that
    #: join the state dict besides the base's (:meth:`task_snapshot`)
    TASK_STATE: Tuple[str, ...] = ()
    _BASE_STATE = ("_t", "_steps", "core.external_force", "core.goal_pos", "core.home_pos", "core._last_action")

    @classmethod
    def _register_backend(cls) -> None:
        """Register ``VILC-<Task>-v1`` (and ``VILC-<Task>-<CONTROLLER>-v1`` per other controller) with ManiSkill."""
        spec = cls.PARAMS.SPEC
        for suffix, kwargs in variant_suffixes(cls.PARAMS).items():
            register_env(f"VILC-{spec.name}{suffix}-v1", max_episode_steps=spec.horizon, **kwargs)(cls)

    def __init__(self, *args: Any, alpha_Q: Optional[float] = None, alpha_R: Optional[float] = None,
                 q_mode: Optional[str] = None, controller_overrides: Optional[Dict[str, Any]] = None,
                 horizon: Optional[int] = None, sim_freq: Optional[int] = None, robot_uids: Any = None,
                 control_mode: Optional[str] = None, sim_config: Any = None, **kwargs: Any) -> None:
        if self.CONTACT_OFFSET is not None:
            contact_offset = kwargs.pop("contact_offset", self.CONTACT_OFFSET)
            if not contact_offset > 0:
                raise ValueError(f"contact_offset must be positive (m), got {contact_offset}")
            self.contact_offset = float(contact_offset)
        params = self._take_params(kwargs)
        spec, law = self.SPEC, params.control_law
        control_mode = control_mode or law
        if control_mode != law:
            raise ValueError(f"{type(self).__name__} runs control mode {law!r}, got {control_mode!r}")
        if robot_uids not in (None, self.AGENT.uid):
            raise ValueError(f"{type(self).__name__} uses robot {self.AGENT.uid!r}, got {robot_uids!r}")
        sim_freq = self.SIM_FREQ if sim_freq is None else sim_freq
        control_freq = int(spec.control_freq)
        if sim_freq % control_freq:
            raise ConfigError(f"sim_freq ({sim_freq} Hz) must be a multiple of the control rate {control_freq} Hz")
        self.core = ManiSkillTaskCore(self, spec, alpha_Q, alpha_R, q_mode)
        self.horizon = int(horizon or params.default_horizon(spec.control_freq))
        self._force_link = None
        self._steps = 0
        overrides = law_overrides(spec, law, self._controller_overrides(controller_overrides))
        agent = task_agent(self.AGENT, {law: overrides})
        self.SUPPORTED_ROBOTS = [agent]
        sim = sim_config or SimConfig(sim_freq=sim_freq, control_freq=control_freq, scene_config=self._scene_config())
        kwargs.setdefault("obs_mode", "state")
        kwargs.setdefault("reward_mode", "dense")
        if self.RECONFIGURATION_FREQ is not None:
            kwargs.setdefault("reconfiguration_freq", self.RECONFIGURATION_FREQ)
        super().__init__(*args, robot_uids=agent, control_mode=control_mode, sim_config=sim, **kwargs)

    # --- configuration hooks --------------------------------------------------------------------
    def task_spec(self) -> TaskSpec:
        return self.SPEC

    def _scene_config(self) -> SceneConfig:
        if self.CONTACT_OFFSET is not None:
            return SceneConfig(contact_offset=self.contact_offset)
        return SceneConfig()

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=SIM_FREQ, control_freq=int(self.task_spec().control_freq))

    @property
    def _default_sensor_configs(self) -> list:
        """One 128 x 128 camera (``base_camera``, as ManiSkill's own tasks name theirs) looking at
        the workspace from the front and above: the sensor of the visual observation modes
        ("rgb", "rgbd", "pointcloud", ...), rendered only in those."""
        from mani_skill.sensors.camera import CameraConfig
        from mani_skill.utils import sapien_utils

        pose = sapien_utils.look_at(eye=[0.35, 0.35, 1.2], target=[-0.25, 0.0, 0.85])
        return [CameraConfig("base_camera", pose=pose, width=128, height=128, fov=np.pi / 2, near=0.01, far=100)]

    @property
    def _default_human_render_camera_configs(self) -> Any:
        from mani_skill.sensors.camera import CameraConfig
        from mani_skill.utils import sapien_utils

        pose = sapien_utils.look_at(eye=[0.9, 0.0, 1.5], target=[-0.1, 0.0, 0.9])
        return CameraConfig("render_camera", pose=pose, width=480, height=360, fov=1.0, near=0.01, far=10)

    # --- scene ----------------------------------------------------------------------------------
    def _load_agent(self, options: dict) -> None:
        super()._load_agent(options, sapien.Pose(p=list(ROBOT_BASE)))

    def _load_scene(self, options: dict) -> None:
        self.ground = build_ground(self.scene)
        hx, hy, hz = (s / 2 for s in TABLE_SIZE)
        self.table = build_box(self.scene, "table", (hx, hy, hz), (0.0, 0.0, TABLE_TOP - hz), (0.7, 0.6, 0.5, 1))
        self._load_objects(options)

    def _load_objects(self, options: dict) -> None:
        """Build the task's objects (hook)."""

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        robot = self.agent.robot
        qpos = torch.full_like(robot.get_qpos(), 0.04)  # fingers (if any) open
        qpos[:, :7] = torch.as_tensor(INIT_QPOS, dtype=qpos.dtype)
        robot.set_qpos(qpos)
        robot.set_qvel(torch.zeros_like(robot.get_qvel()))
        self._init_objects(options)

    def reset(self, seed: Any = None, options: Optional[dict] = None):
        if seed is not None:
            self.core.seed(int(seed if np.isscalar(seed) else seed[0]))
        if options and "reset_to_env_states" in options:
            return self._reset_to_state(seed, options)
        if seed is not None:
            # A seeded reset rebuilds the scene: PhysX keeps contact data of the last episode
            # across a plain reset, and the second episode from one seed then left the first's
            # path at the first contact (Push and DrawerOpening, ~5 N at step 6). About 0.2 s.
            options = {**(options or {}), "reconfigure": True}
        obs, info = super().reset(seed=seed, options=options)
        parts = getattr(self.agent.controller, "controllers", {})
        if "gripper" in parts:  # the gripper's drive target would otherwise persist from the last episode
            parts["gripper"].reset()
            parts["gripper"].set_action(torch.tensor([[-self.GRIPPER_COMMAND]], dtype=torch.float32))
        self._steps = 0
        self._begin_task_episode()
        reconfigured = info.get("reconfigure", False)
        info = self.get_info()
        info["reconfigure"] = reconfigured  # as ManiSkill's reset reports it (RecordEpisode reads it)
        return self.get_obs(info), info

    def _reset_to_state(self, seed: Any, options: dict):
        """ManiSkill's reset to given env states: no settle; ManiSkill resets the controllers
        after setting the state, so their part of the state is set again here."""
        obs, info = super().reset(seed=seed, options=options)
        given = options["reset_to_env_states"]
        state = given["env_states"]
        if not isinstance(state, dict):
            state = unflatten_state(state, self._init_raw_state)
        if "controller" in state:
            self.agent.set_controller_state(state["controller"])
            if given.get("obs") is None:
                obs = self._last_obs = self.get_obs(info)
        return obs, info

    # --- stepping -------------------------------------------------------------------------------
    def step(self, action: Any):
        a = action.detach().cpu().numpy() if isinstance(action, torch.Tensor) else np.asarray(action, dtype=float)
        a = a.reshape(-1)
        finite_action(a, a.shape)  # ValueError for a NaN / inf entry; the action keeps its dtype
        law = self._law_action(a)
        self.core.set_action(law[: self.task_spec().n_adapted])
        self._pre_step(law)
        return super().step(action if law is a else law)

    def _before_simulation_step(self) -> None:
        self._substep_hook()
        self.apply_external_force_now()
        self._t += 1.0 / self.sim_freq

    def apply_external_force_now(self) -> None:
        """Apply the core's external force at the end-effector for the coming substep (PhysX clears it)."""
        f = self.core.external_force
        if f.any():
            st = self.core.arm.state
            st.ee.add_force_at_point(f.astype(np.float32), st.pos.astype(np.float32))

    def _after_control_step(self) -> None:
        self._steps += 1
        self._info = self.task_info()

    # --- state (ManiSkill's state dict) -----------------------------------------------------------
    def task_snapshot(self) -> Dict[str, np.ndarray]:
        """The task's part of the state (numpy copies): the task clock and step count, the core's
        external force, goal, home, last action, statistics and random generator, ManiSkill's step count
        and the attributes of ``TASK_STATE`` (schedules, drawn parameters, ...)."""
        snap = {name: np.array(_get(self, name), dtype=float) for name in self._BASE_STATE + self.TASK_STATE}
        snap["core.rng"] = rng_words(self.core.rng)
        snap.update({f"core._stats.{k}": np.array(float(v)) for k, v in self.core._stats.items()})
        snap["elapsed_steps"] = self._elapsed_steps.detach().cpu().numpy().astype(float)
        return snap

    def restore_task(self, snap: Dict[str, np.ndarray]) -> None:
        """Take back :meth:`task_snapshot` (the generator in place), then :meth:`_restore_task_objects`."""
        for name in self._BASE_STATE + self.TASK_STATE:
            _set(self, name, _like(snap[name], _get(self, name)))
        set_rng_words(self.core.rng, snap["core.rng"])
        stats = self.core._stats
        for k in stats:
            stats[k] = _like(snap[f"core._stats.{k}"], stats[k])
        self._elapsed_steps[:] = torch.as_tensor(snap["elapsed_steps"], dtype=self._elapsed_steps.dtype)
        self._restore_task_objects()

    def _restore_task_objects(self) -> None:
        """Write what the restored task attributes imply to the simulator (hook; before the
        actor and articulation states are set), e.g. a drawn mass."""

    def get_state_dict(self) -> dict:
        """ManiSkill's state (actors, articulations, ``"controller"``: our control mode's state)
        plus ``"task"`` (:meth:`task_snapshot`), all float ``(1, D)`` tensors: restoring it with
        :meth:`set_state_dict` into this env or one made with the same id and arguments (and
        reset) makes the same observation, and the same actions then give the same trajectory."""
        state = super().get_state_dict()
        state["task"] = to_tensors(self.task_snapshot())
        return state

    def set_state_dict(self, state: dict, env_idx: Any = None) -> None:
        """Take back :meth:`get_state_dict`: the task first (which objects are simulated), then
        ManiSkill's actor and articulation states, then the controller (its joint torques)."""
        if "task" in state:
            self.restore_task(from_tensors(state["task"], self.task_snapshot()))
        super().set_state_dict(state, env_idx)
        if "controller" in state:
            self.agent.set_controller_state(state["controller"])

    def set_state(self, state: Any, env_idx: Any = None) -> None:
        """Take back a flat state (``get_state()``): ManiSkill's own reassembles actors and
        articulations only; here the whole state dict is, laid out as this env's."""
        self.set_state_dict(unflatten_state(state, self._init_raw_state), env_idx)

    # --- vilc interface -------------------------------------------------------------------------
    def gripper_action(self) -> np.ndarray:
        """The constant gripper part of the action (ManiSkill's sign: +1 open)."""
        n = self.agent.action_space.shape[-1] - self.core.arm.ctrl.control_dim
        return np.full(n, -self.GRIPPER_COMMAND)

    def vilc_reset(self, seed: int) -> Dict[str, Any]:
        """Reset with our core seeded by ``seed``; returns the step info at t = 0."""
        self.reset(seed=int(seed) % (2**31))
        self.core.seed(int(seed))
        return self.core.step_info()

    def vilc_step(self, action: np.ndarray) -> tuple[bool, Dict[str, Any]]:
        """One env step with the law's action ``action`` (gripper part added); returns
        (horizon reached, per-step info)."""
        full = np.concatenate([np.asarray(action, dtype=float), self.gripper_action()])
        self.step(full.astype(np.float32))
        return self._steps >= self.horizon, self._info

    def evaluate(self) -> dict:
        out = {"is_success": torch.tensor([bool(self._check_success())])}
        if self.terminated():
            out["fail"] = torch.tensor([True])
        return out

    def _get_obs_extra(self, info: dict) -> dict:
        return {"vilc": torch.from_numpy(self.vilc_observation())[None]}

    def compute_dense_reward(self, obs: Any, action: Any, info: dict) -> torch.Tensor:
        return torch.tensor([-self.core.cost()], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: Any, info: dict) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info)

    def render_frame(self) -> np.ndarray:
        """An RGB frame (H, W, 3) of the render camera."""
        img = self.render_rgb_array()
        return img[0].cpu().numpy() if isinstance(img, torch.Tensor) else np.asarray(img)
