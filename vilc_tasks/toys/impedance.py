"""A point mass under variable impedance control: the VIC closed loop without a robot.

Per world axis the end-effector obeys the impedance law of thesis eq. 6.5,

    M a = K (x_goal - x) - D v + f_ext,    D = 2 sqrt(K M)  (critical damping),

with f_ext the force the environment exerts on the end-effector (N, world
frame; the sign of the public API), integrated by
:func:`~vilc_tasks.controllers.point_mass.impedance_step` (numpy or batched torch,
so a planner can use the exact toy dynamics as its model).

:class:`ImpedanceToy` wraps it in the vilc env contract (same observation
layout, bounds, pure reward and metrics as the simulator tasks), seconds
instead of minutes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.contract import SpecEnvContract
from vilc_tasks.controllers.config import AXES
from vilc_tasks.controllers.point_mass import impedance_step
from vilc_tasks.specs.base import F_EXT_TIMINGS, CostWeights, TaskSpec

FORCE_KINDS: Tuple[str, ...] = ("none", "constant", "step", "sinusoid", "train")


@dataclass(frozen=True)
class ExternalForce:
    """External force profile of :class:`ImpedanceToy` (N, world frame, time in s).

    Attributes:
        kind: "none"; "constant" (``force`` all the time); "step" (``force``
            from ``t_on`` to ``t_off``); "sinusoid" (``force`` sin(2 pi
            ``frequency`` t)); "train" (thesis ch. 11 training mode, Algorithm 6: every
            ``period`` s a new force ~ U(-``train_force``, ``train_force``) N and a new
            goal offset ~ U(-``train_goal``, ``train_goal``) m on each axis; ``period=None``
            draws at every control step, as CartesianCompliance's training mode does).
        force: force vector (3,) of the deterministic kinds (N).
        t_on, t_off: switching times of "step" (s).
        frequency: frequency of "sinusoid" (Hz).
        period: seconds > 0 each "train" draw holds (default 1 s: the MPVIC toy tests' data);
            None draws anew at every control step.
        train_force: force bound of "train" (N).
        train_goal: goal-offset bound of "train" (m).
    """

    kind: str = "none"
    force: Tuple[float, float, float] = (0.0, 0.0, 10.0)
    t_on: float = 1.0
    t_off: float = 3.0
    frequency: float = 0.5
    period: Optional[float] = 1.0
    train_force: float = 20.0
    train_goal: float = 0.1

    def __post_init__(self) -> None:
        if self.kind not in FORCE_KINDS:
            raise ValueError(f"unknown force kind {self.kind!r}; valid kinds are {list(FORCE_KINDS)}")
        force = np.asarray(self.force, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ValueError(f"external force must be 3 finite numbers (N, world x/y/z), got {self.force!r}")
        object.__setattr__(self, "force", tuple(float(f) for f in force))
        scalars = ("t_on", "t_off", "frequency", "train_force", "train_goal")
        scalars += () if self.period is None else ("period",)
        bad = [n for n in scalars if not (np.isfinite(getattr(self, n)) and getattr(self, n) >= 0)]
        if bad:
            raise ValueError(f"external force parameters {bad} must be finite and >= 0")
        if self.t_off < self.t_on:
            raise ValueError(f"external force t_off={self.t_off} s is before t_on={self.t_on} s")
        if self.kind == "train" and self.period is not None and self.period <= 0:
            raise ValueError(f"external force period must be None (a new draw every control step) or > 0 s for the "
                             f"'train' profile, got {self.period!r}")

    def sample(self, times: np.ndarray, home: np.ndarray, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """Force (T, 3) in N and goal (T, 3) in m at each time (s) of ``times``."""
        n = len(times)
        goal = np.tile(home, (n, 1))
        force = np.zeros((n, 3))
        f = np.asarray(self.force)
        if self.kind == "constant":
            force[:] = f
        elif self.kind == "step":
            on = (times >= self.t_on - 1e-9) & (times < self.t_off - 1e-9)
            force[on] = f
        elif self.kind == "sinusoid":
            force = np.sin(2.0 * np.pi * self.frequency * times)[:, None] * f
        elif self.kind == "train":
            if self.period is None:
                segment = np.arange(n)
            else:
                segment = np.floor(times / self.period + 1e-9).astype(int)
            n_seg = int(segment.max()) + 1
            seg_force = rng.uniform(-self.train_force, self.train_force, (n_seg, 3))
            seg_goal = rng.uniform(-self.train_goal, self.train_goal, (n_seg, 3))
            force = seg_force[segment]
            goal = goal + seg_goal[segment]
        return force, goal


class ImpedanceToy(SpecEnvContract, gym.Env):
    """Point mass under critically damped VIC under an external force profile; vilc env contract.

    Observation (float32, layout of a :class:`TaskSpec` named "ImpedanceToy"):
    eef_pos (m), eef_vel (m/s), f_ext (N, force on the end-effector), goal_pos
    (m), stiffness (N/m, the adapted axes' stiffness last commanded). With
    ``f_ext_timing="ended"`` (default) f_ext and goal_pos are those of the control
    step that just ended, as a wrist sensor reads them on the simulator tasks
    (zero force and the first step's goal at reset); with ``"ahead"`` they are
    those of the coming step, announced one step early (a feed-forward signal
    that no simulator task gives: it takes the sensing delay out of a test).
    Action: normalised stiffness of the adapted axes in [-1, 1]; the other axes
    keep ``fixed_stiffness``.
    Reward: the spec's pure reward (thesis eq. 11.2). The episode is truncated
    after ``horizon`` steps; it never terminates.

    Args:
        dofs: adapted axes, a non-empty subset of ("x", "y", "z") in that order.
        force_profile: an :class:`ExternalForce`, or a kind name (then ``profile_options`` are
            its fields).
        horizon: episode length (steps of ``1 / control_freq`` s).
        mass: apparent mass (kg).
        k_min, k_max: adapted stiffness bounds (N/m).
        fixed_stiffness: stiffness of all three axes before adaptation (N/m).
        control_freq: decision rate (Hz).
        substeps: integration substeps per decision.
        alpha_Q, alpha_R: cost scale factors (see :class:`CostWeights`).
        q_mode: the cost's tracking weight Q, "constant" (default) or "linear" in the deviation.
        f_ext_timing: "ended" (default) or "ahead": which step the observed force and goal describe.
        home: start position and goal without offset (m).
        **profile_options: fields of :class:`ExternalForce` when ``force_profile`` is a kind name.
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        dofs: Sequence[str] = ("z",),
        force_profile: Any = "none",
        horizon: int = 50,
        mass: float = 1.0,
        k_min: float = 20.0,
        k_max: float = 2000.0,
        fixed_stiffness: Sequence[float] = (1000.0, 1000.0, 1000.0),
        control_freq: float = 10.0,
        substeps: int = 10,
        alpha_Q: float = 1.0,
        alpha_R: float = 0.1,
        home: Sequence[float] = (0.0, 0.0, 0.0),
        q_mode: str = "constant",
        f_ext_timing: str = "ended",
        **profile_options: Any,
    ) -> None:
        dofs = tuple(dofs)
        if not dofs or any(d not in AXES for d in dofs) or list(dofs) != sorted(set(dofs), key=AXES.index):
            raise ValueError(f"dofs must be a non-empty ordered subset of {AXES}, got {dofs}")
        if isinstance(force_profile, ExternalForce):
            if profile_options:
                raise ValueError(f"force profile options {sorted(profile_options)} given with an "
                                 "ExternalForce instance")
        elif isinstance(force_profile, str):
            force_profile = ExternalForce(kind=force_profile, **profile_options)
        else:
            raise ValueError(f"force_profile must be an ExternalForce or one of {list(FORCE_KINDS)}, "
                             f"got {force_profile!r}")
        if f_ext_timing not in F_EXT_TIMINGS:
            raise ValueError(f"unknown f_ext_timing {f_ext_timing!r}; valid ones are {list(F_EXT_TIMINGS)}")
        self.f_ext_timing = f_ext_timing
        if not (isinstance(horizon, int) and horizon > 0):
            raise ValueError(f"horizon must be a positive number of steps, got {horizon!r}")
        if not (np.isfinite(mass) and mass > 0 and control_freq > 0 and substeps >= 1):
            raise ValueError(f"need mass > 0 kg, control_freq > 0 Hz, substeps >= 1; "
                             f"got {mass}, {control_freq}, {substeps}")
        fixed = np.asarray(fixed_stiffness, dtype=float)
        if fixed.shape != (3,) or not np.all(np.isfinite(fixed)) or np.any(fixed <= 0):
            raise ValueError(f"fixed_stiffness must be 3 positive N/m values, got {fixed_stiffness!r}")
        self.force_profile = force_profile
        self.mass = float(mass)
        self.substeps = int(substeps)
        self.home = np.asarray(home, dtype=float)
        self.task_spec = TaskSpec(
            name="ImpedanceToy",
            adapted_dofs=dofs,
            k_min=float(k_min),
            k_max=float(k_max),
            fixed_stiffness=tuple(float(k) for k in fixed),
            horizon=horizon,
            control_freq=float(control_freq),
        )
        self.weights: CostWeights = self.task_spec.cost_weights(alpha_Q, alpha_R, q_mode)
        n = len(dofs)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.task_spec.obs_dim,), np.float32)
        self.action_low = np.full(n, self.task_spec.k_min)
        self.action_high = np.full(n, self.task_spec.k_max)
        self.fixed_stiffness = fixed
        self.control_dt = 1.0 / float(control_freq)
        self._axes = np.asarray(self.task_spec.adapted_index)
        self._needs_reset = True

    # --- the vilc contract comes from SpecEnvContract ------------------------------------------
    def episode_metrics(self) -> Dict[str, float]:
        """Deviation from the goal (m), mean adapted stiffness (N/m), peak force (N), summed cost."""
        n = max(self._n, 1)
        return {
            "mean_deviation_m": self._dev_sum / n,
            "max_deviation_m": self._dev_max,
            "mean_stiffness": self._k_sum / n,
            "max_force_n": self._f_max,
            "cost_sum": self._cost_sum,
        }

    # --- gymnasium --------------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        times = np.arange(self.task_spec.horizon + 1) * self.control_dt
        self._forces, self._goals = self.force_profile.sample(times, self.home, self.np_random)
        self._t = 0
        self._pos = self._goals[0].copy()
        self._vel = np.zeros(3)
        self._K = self.fixed_stiffness.copy()
        self._K[self._axes] = np.clip(self._K[self._axes], self.action_low, self.action_high)
        self._n, self._dev_sum, self._dev_max, self._k_sum, self._f_max, self._cost_sum = 0, 0.0, 0.0, 0.0, 0.0, 0.0
        self._needs_reset = False
        self._obs = self._observe()
        return self._obs.astype(np.float32), self._info()

    def step(self, action: np.ndarray):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has ended or not started)")
        a = self.checked_action(action)
        self._K[self._axes] = self.action_to_stiffness(a)
        f, goal = self._forces[self._t], self._goals[self._t]
        self._pos, self._vel = impedance_step(
            self._pos, self._vel, f, goal, self._K, self.mass, self.control_dt, self.substeps
        )
        self._t += 1
        next_obs = self._observe()
        r = float(self.reward_fn(self._obs, a, next_obs))
        self._obs = next_obs
        dev = float(np.linalg.norm(goal - self._pos))
        self._n += 1
        self._dev_sum += dev
        self._dev_max = max(self._dev_max, dev)
        self._k_sum += float(np.mean(self._K[self._axes]))
        self._f_max = max(self._f_max, float(np.linalg.norm(f)))
        self._cost_sum -= r
        truncated = self._t >= self.task_spec.horizon
        info = self._info()
        if truncated:
            self._needs_reset = True
            info["episode_metrics"] = self.episode_metrics()
        return next_obs.astype(np.float32), r, False, truncated, info

    def _observe(self) -> np.ndarray:
        lay = self.obs_layout
        obs = np.zeros(self.task_spec.obs_dim)
        obs[lay["eef_pos"]] = self._pos
        obs[lay["eef_vel"]] = self._vel
        obs[lay["f_ext"]], obs[lay["goal_pos"]] = self._sensed()
        obs[lay["stiffness"]] = self._K[self._axes]
        return obs

    def _sensed(self) -> Tuple[np.ndarray, np.ndarray]:
        """Observed force (N) and goal (m): the coming step's, or the one that just ended's."""
        if self.f_ext_timing == "ahead":
            return self._forces[self._t].copy(), self._goals[self._t].copy()
        if self._t == 0:
            return np.zeros(3), self._goals[0].copy()
        return self._forces[self._t - 1].copy(), self._goals[self._t - 1].copy()

    def _info(self) -> Dict[str, Any]:
        f, goal = self._sensed()
        return {"stiffness": self._K.copy(), "f_ext": f, "goal_pos": goal,
                "deviation": float(np.linalg.norm(goal - self._pos))}
