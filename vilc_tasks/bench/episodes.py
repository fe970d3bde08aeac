"""One evaluation episode of an agent on an env, and what its record keeps of it."""
from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.binding import TRANSLATIONAL_AXES
from vilc_tasks.checks import jsonable

# Per-step info entries kept in the recorded trace (the stiffness, force and deviation rows of
# the trace plots).
TRACE_INFO_KEYS = ("stiffness", "f_ext", "eef_pos", "goal_pos", "deviation")
#: the episode metric the bench adds to every task's: :func:`stiffness_force_correlation`
STIFFNESS_FORCE_R = "stiffness_force_r"


def _numeric(mapping: Mapping[str, Any]) -> Dict[str, float]:
    """The scalar numeric entries of ``mapping`` as floats (bools become 0 / 1)."""
    out = {}
    for key, value in mapping.items():
        if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)) or (
            isinstance(value, np.ndarray) and value.size == 1
        ):
            out[str(key)] = float(np.asarray(value).reshape(()))
    return out


def stiffness_force_correlation(stiffness: Any, f_ext: Any, adapted_dofs: Any) -> Optional[float]:
    """How closely the stiffness follows the sensed force over an episode: Pearson's r between
    the stiffness (N/m) and the magnitude of the external force (N) on each adapted
    translational axis, the axes' steps pooled.

    Args:
        stiffness: the per-step translational stiffness, (T, 3) for x, y, z.
        f_ext: the per-step external force at the end effector, (T, 3).
        adapted_dofs: the names of the adapted axes; those outside x, y, z are left out.

    Returns:
        r in [-1, 1], or None where it is undefined: no adapted translational axis, fewer than
        3 steps, or a stiffness or force that does not vary (a constant stiffness has none).
    """
    axes = [TRANSLATIONAL_AXES.index(d) for d in adapted_dofs if d in TRANSLATIONAL_AXES]
    k = np.asarray(stiffness, dtype=float)
    f = np.asarray(f_ext, dtype=float)
    if not axes or k.ndim != 2 or f.shape != k.shape or k.shape[0] < 3 or k.shape[1] != len(TRANSLATIONAL_AXES):
        return None
    k, f = k[:, axes].ravel(), np.abs(f[:, axes]).ravel()
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(f))):
        return None
    if np.ptp(k) <= 1e-9 * max(float(np.abs(k).max()), 1.0) or np.ptp(f) == 0.0:
        return None
    return float(np.clip(np.corrcoef(k, f)[0, 1], -1.0, 1.0))


def run_episode(
    agent: Agent,
    env: gym.Env,
    reset_seed: int,
    *,
    max_steps: int,
    record_trace: bool = False,
) -> Tuple[Dict[str, Any], Optional[Dict[str, Any]]]:
    """One deterministic evaluation episode.

    Returns:
        The episode record (return, mean cost per step, length, task metrics from
        ``env.unwrapped.episode_metrics()`` and :data:`STIFFNESS_FORCE_R` where it is defined)
        and, if ``record_trace``, the per-step trace (time in s, action, reward and the info
        entries of TRACE_INFO_KEYS).
    """
    plan = None
    if agent.privileged:  # e.g. the oracle: it optimises this episode before it starts
        plan = jsonable(agent.plan_episode(env, reset_seed))
    obs, info = env.reset(seed=reset_seed)
    agent.reset()
    dt = float(getattr(env.unwrapped, "control_dt", 1.0))
    trace: Optional[Dict[str, Any]] = None
    if record_trace:
        trace = {"dt": dt, "adapted_dofs": list(getattr(env.unwrapped, "adapted_dofs", ())),
                 "t": [], "action": [], "reward": [], **{k: [] for k in TRACE_INFO_KEYS}}
    rewards: List[float] = []
    stiffness: List[Any] = []
    forces: List[Any] = []
    terminated = truncated = False
    while not (terminated or truncated) and len(rewards) < max_steps:
        action = agent.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if "stiffness" in info and "f_ext" in info:
            stiffness.append(np.asarray(info["stiffness"], dtype=float).reshape(-1)[:3])
            forces.append(np.asarray(info["f_ext"], dtype=float).reshape(-1)[:3])
        if trace is not None:
            trace["t"].append(len(rewards) * dt)
            trace["action"].append(np.asarray(action, dtype=float).tolist())
            trace["reward"].append(float(reward))
            for key in TRACE_INFO_KEYS:
                if key in info:
                    trace[key].append(np.asarray(info[key], dtype=float).tolist())
    metrics_fn = getattr(env.unwrapped, "episode_metrics", None)
    metrics = _numeric(metrics_fn()) if callable(metrics_fn) else {}
    r = stiffness_force_correlation(stiffness, forces, getattr(env.unwrapped, "adapted_dofs", ()))
    if r is not None:
        metrics[STIFFNESS_FORCE_R] = r
    episode = {
        "reset_seed": reset_seed,
        "return": float(np.sum(rewards)),
        # Reward is -cost, so the mean cost per step is minus the mean reward.
        "mean_cost": float(-np.mean(rewards)) if rewards else math.nan,
        "length": len(rewards),
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "capped": not (terminated or truncated),
        "metrics": metrics,
    }
    if plan is not None:
        episode["plan"] = plan
    return episode, trace


__all__ = ["STIFFNESS_FORCE_R", "TRACE_INFO_KEYS", "run_episode", "stiffness_force_correlation"]
