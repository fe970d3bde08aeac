"""Calibration of ``vilc-bench --estimate``: each task and learning agent of a profile timed
here and now (see :mod:`vilc_tasks.bench.estimate`), and the process time of one entry from it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from vilc_tasks.agents.model_based import fit_schedule
from vilc_tasks.agents.registry import agent_class, make_agent
from vilc_tasks.bench.jobs import thread_limits
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.tasks import make_task_env

ACT_STEPS = 3  # act() calls timed per learning agent


@dataclass
class TaskCost:
    build_s: float
    reset_s: float
    step_s: float
    episode_steps: int
    action_dim: int = 1


@dataclass
class AgentCost:
    calibrated_on: str
    samples: int
    train_s_per_sample: float  # beyond the env step
    act_s: float
    train_wall_s: float
    fit_s_per_transition: float = 0.0  # a planner's model fit, per transition fitted
    refit_growth: float = 0.0
    random_episodes: int = 1


def calibrate_task(task: str, profile: Profile) -> Tuple[TaskCost, Any]:
    """Time the env of ``task``: construction, a seeded reset, one whole episode of the stiff end
    of the action range; returns the cost and the env (left open)."""
    t0 = time.perf_counter()
    env = make_task_env(task, profile)
    t1 = time.perf_counter()
    env.reset(seed=profile.eval_seed_offset)
    t2 = time.perf_counter()
    action = np.ones(env.action_space.shape, dtype=np.float32)  # the stiff end of the range
    steps, done = 0, False
    while not done and steps < profile.max_episode_steps:
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        done = terminated or truncated
    t3 = time.perf_counter()
    return TaskCost(t1 - t0, t2 - t1, (t3 - t2) / max(steps, 1), steps, int(np.prod(env.action_space.shape))), env


def in_episodes(agent_name: str, profile: Profile) -> bool:
    """Whether the label's budget counts whole episodes (its agent's ``budget_unit``)."""
    return make_agent(profile.agent_of(agent_name), **profile.options(agent_name)).budget_unit == "episodes"


def budget_steps(agent_name: str, profile: Profile, episode_steps: int) -> int:
    """The agent's training budget in env steps (an episode budget times the episode length)."""
    budget = profile.budget(agent_name)
    return budget * episode_steps if in_episodes(agent_name, profile) else budget


def calibration_budget(agent_name: str, profile: Profile, episode_steps: int) -> int:
    """A short training run, in the agent's own budget unit."""
    budget = profile.budget(agent_name)
    agent = make_agent(profile.agent_of(agent_name), **profile.options(agent_name))
    if agent.budget_unit == "episodes":
        return max(1, min(budget, 2))
    if agent.planner:
        want = episode_steps  # the random first episode and a model fit; act() times the planner
    else:  # two episodes, past the random start
        want = max(2 * episode_steps, agent.warmup_steps + episode_steps)
    return max(1, min(budget, want))


def calibrate_agent(agent_name: str, task: str, env: Any, cost: TaskCost, profile: Profile) -> AgentCost:
    """Time a short ``train`` of the label ``agent_name`` on ``env`` (``task``, of cost ``cost``),
    its ``act`` (and ``explore_act``) on a few steps, with the label's CPUs as threads."""
    options = profile.options(agent_name)
    samples = calibration_budget(agent_name, profile, cost.episode_steps)
    with thread_limits(profile.cpus(agent_name)):
        agent = make_agent(profile.agent_of(agent_name), **options)
        episodic = agent.budget_unit == "episodes"
        t0 = time.perf_counter()
        stats = agent.train(env, samples, 0)
        train_wall = time.perf_counter() - t0
        if not episodic:
            samples = int(stats.get("samples", samples)) or samples
        obs, info = env.reset(seed=profile.eval_seed_offset)
        agent.reset()
        act_s = 0.0
        for _ in range(ACT_STEPS):
            t = time.perf_counter()
            action = agent.act(obs, info)
            act_s += time.perf_counter() - t
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                obs, info = env.reset(seed=profile.eval_seed_offset)
        act_s /= ACT_STEPS
        explore_s = 0.0  # a training step that plans otherwise (a disagreement exploration)
        if agent.explores:
            for _ in range(ACT_STEPS):
                t = time.perf_counter()
                agent.explore_act(obs)
                explore_s += time.perf_counter() - t
            explore_s /= ACT_STEPS
    if episodic:
        samples = int(stats.get("samples", samples * cost.episode_steps)) or samples * cost.episode_steps
    episodes = math.ceil(samples / max(cost.episode_steps, 1))
    fitting = {}
    if agent.planner:
        cfg = agent.config
        fitted = sum(fit_schedule(samples, cost.episode_steps, cfg.refit_growth, cfg.random_episodes))
        fit_s = float(stats.get("fit_seconds", 0.0))
        fitting = dict(fit_s_per_transition=fit_s / max(fitted, 1), refit_growth=cfg.refit_growth,
                       random_episodes=cfg.random_episodes)
        train_wall -= fit_s
    per_sample = (train_wall - samples * cost.step_s - episodes * cost.reset_s) / samples
    if agent.planner:
        per_sample = max(per_sample, act_s, explore_s)
    return AgentCost(task, samples, max(per_sample, 0.0), act_s, train_wall, **fitting)


def fit_seconds(agent: Optional[AgentCost], budget: int, episode_steps: int, chunk: int = 0) -> float:
    """A planner's model fits over a ``train`` of ``budget`` steps (in chunks of ``chunk`` steps,
    each starting from the transitions of the chunks before: a fine-tuning)."""
    if agent is None or not agent.fit_s_per_transition or budget <= 0:
        return 0.0
    chunk = chunk or budget
    fitted = sum(sum(fit_schedule(min(chunk, budget - start), episode_steps, agent.refit_growth,
                                  agent.random_episodes, prior=start))
                 for start in range(0, budget, chunk))
    return fitted * agent.fit_s_per_transition


def entry_seconds(task: TaskCost, agent: Optional[AgentCost], budget: int, episodes: int, chunk: int = 0) -> float:
    """Process seconds of an entry training ``budget`` steps and evaluating ``episodes`` episodes."""
    train_eps = math.ceil(budget / max(task.episode_steps, 1)) if budget else 0
    per_train = task.step_s + (agent.train_s_per_sample if agent else 0.0)
    per_eval = task.step_s + (agent.act_s if agent else 0.0)
    return (task.build_s + (train_eps + episodes) * task.reset_s + budget * per_train
            + episodes * task.episode_steps * per_eval + fit_seconds(agent, budget, task.episode_steps, chunk))


def learns(agent: str) -> bool:
    """Whether the registered ``agent``'s ``train`` learns (spends its budget)."""
    return bool(agent_class(agent).learns)


__all__ = ["ACT_STEPS", "AgentCost", "TaskCost", "budget_steps", "calibrate_agent", "calibrate_task",
           "calibration_budget", "entry_seconds", "fit_seconds", "in_episodes", "learns"]
