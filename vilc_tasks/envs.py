"""Gymnasium API over the task environments: ``gym.make("vilc/<Task>-v0", backend="robosuite")``.

Observation: float32 vector laid out by the task spec (``env.unwrapped.obs_layout``).
Action: the normalised stiffness of the task's adapted axes, in [-1, 1] (force-tracking
tasks: the normalised force-controller gains, ``action_kind == "force_gains"``).
Reward: -C from :func:`vilc_tasks.specs.reward`, evaluated on the observations
themselves, so a planner using the pure function optimises exactly the env reward.
``terminated`` is never set by the regulation tasks; ``truncated`` marks the horizon.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple, cast

import gymnasium as gym
import numpy as np

from vilc_tasks.contract import ForceGainBackend, SpecEnvContract, TaskBackend
from vilc_tasks.specs.base import TaskSpec
from vilc_tasks.specs.registry import gym_id_kwargs, registered_task_ids, task_classes, task_params

BACKENDS = ("robosuite", "maniskill")


class VilcEnv(SpecEnvContract, gym.Env):
    """One task on one backend behind the gymnasium interface.

    Args:
        task: task name (a task registered on some backend, see :func:`registered_task_ids`).
        backend: simulator backend: "robosuite" (MuJoCo) or "maniskill" (SAPIEN, CPU; needs the
            ``maniskill`` extra and a Vulkan driver).
        **task_kwargs: keyword arguments of the task class (alpha_Q, alpha_R, task options, and
            robosuite's standard keyword arguments or ManiSkill's); unknown ones raise TypeError.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str, backend: str = "robosuite", render_mode: Optional[str] = None, **task_kwargs: Any):
        names = sorted({kwargs["task"] for kwargs in gym_id_kwargs().values()})
        if task not in names:
            raise ValueError(f"unknown task {task!r}; valid tasks are {names}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; valid backends are {list(BACKENDS)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task_name = task
        self.backend = backend
        self.render_mode = render_mode
        self.sim_env: TaskBackend = _make_task(task, backend, render_mode, task_kwargs)
        # a task with a controller choice picks its spec variant (action names and bounds)
        self.task_spec: TaskSpec = self.sim_env.core.spec
        spec = self.task_spec
        self.weights = self.sim_env.core.weights
        n = spec.n_adapted
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (spec.obs_dim,), np.float32)
        self.action_low = spec.action_low
        self.action_high = spec.action_high
        self.fixed_stiffness = np.array(spec.fixed_stiffness, dtype=float)
        self.control_dt = 1.0 / self.sim_env.control_freq
        self._obs: Optional[np.ndarray] = None
        self._needs_reset = True

    # --- the vilc contract (the rest comes from SpecEnvContract) -------------------------------
    def adaptive_law_action(self) -> np.ndarray:
        """Action selecting the force controller's default (hand-set) gains (force-tracking tasks)."""
        if not self.supports_adaptive_law:
            raise ValueError(f"{self.task_name} has no adaptive force controller (action_kind={self.action_kind!r})")
        return cast(ForceGainBackend, self.sim_env).default_action()

    def episode_metrics(self) -> Dict[str, float]:
        """Task metrics of the episode so far (deviation, success, forces)."""
        return self.sim_env.episode_metrics()

    # --- gymnasium ----------------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        info = self.sim_env.vilc_reset(int(self.np_random.integers(2**63 - 1)))
        self._obs = self.sim_env.vilc_observation()
        self._needs_reset = False
        return self._obs.copy(), info

    def step(self, action: np.ndarray):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has ended or not started)")
        a = self.checked_action(action)
        done, info = self.sim_env.vilc_step(a)
        next_obs = self.sim_env.vilc_observation()
        r = float(self.reward_fn(self._obs.astype(np.float64), a, next_obs.astype(np.float64)))
        self._obs = next_obs
        terminated = bool(self.sim_env.terminated())
        truncated = bool(done) and not terminated
        if terminated or truncated:
            self._needs_reset = True
            info["episode_metrics"] = self.episode_metrics()
        return next_obs.copy(), r, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.sim_env.render_frame()

    def close(self) -> None:
        self.sim_env.close()


def _make_task(task: str, backend: str, render_mode: Optional[str], kwargs: Dict[str, Any]) -> TaskBackend:
    """The task's simulator env on ``backend``."""
    if backend == "maniskill":
        try:
            import vilc_tasks.maniskill.tasks  # noqa: F401  (registers the ManiSkill tasks)
        except ImportError as e:
            raise ImportError(f"backend='maniskill' needs mani-skill: pip install 'vilc-tasks[maniskill]' ({e})") from e
        TASKS = task_classes("maniskill")
        if task not in TASKS:
            raise ValueError(f"{task} has no ManiSkill version yet; ManiSkill tasks are {sorted(TASKS)}")
        kwargs.setdefault("obs_mode", "none")  # this wrapper builds the observation and reward itself
        kwargs.setdefault("reward_mode", "none")
        if render_mode == "rgb_array":
            kwargs.setdefault("render_mode", "rgb_array")
        return TASKS[task](**kwargs)
    import vilc_tasks.robosuite.tasks  # noqa: F401  (registers the robosuite tasks)

    TASKS = task_classes("robosuite")
    if "robot" in kwargs:
        kwargs["robots"] = kwargs.pop("robot")
    if render_mode == "rgb_array":
        kwargs.setdefault("has_offscreen_renderer", True)
    return TASKS[task](**kwargs)


def make_env(task: str, **kwargs: Any) -> VilcEnv:
    """Entry point used by the gymnasium registry."""
    return VilcEnv(task, **kwargs)


def register_gym_envs() -> Tuple[str, ...]:
    """Register ``vilc/<Task>-v0`` (and ``vilc/<Task>-<CONTROLLER>-v0`` per other controller) with
    gymnasium for every task registered on a backend; returns :func:`registered_task_ids`."""
    for gym_id, kwargs in gym_id_kwargs().items():
        if gym_id not in gym.registry:
            gym.register(id=gym_id, entry_point="vilc_tasks.envs:make_env", kwargs=kwargs)
    return registered_task_ids()


__all__ = ["BACKENDS", "VilcEnv", "make_env", "register_gym_envs", "registered_task_ids", "task_params"]
