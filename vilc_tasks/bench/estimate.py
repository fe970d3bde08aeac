"""What a profile will cost, from a short calibration run on this machine (``vilc-bench --estimate``).

Calibration, each piece timed here and now:

- every task of the profile: env construction, a seeded reset, and one whole episode of the
  stiff baseline's action (time per env step, episode length);
- every learning agent: a short ``train`` (one or two episodes, past the agent's random start:
  its ``warmup_steps``) on the first task it applies to (transfer agents: the transfer source),
  then ``act`` on a few steps (a planner's CEM-MPC step), each with the entry's CPUs as torch
  threads.

An entry's process time is then: env construction + resets + budget x (env step + the agent's
training time per sample) + evaluation episodes x episode length x (env step + act), plus the
whole episodes the agent simulates besides (:meth:`~vilc_tasks.agents.base.Agent.simulated_episodes`:
the tuned constant's search, the oracle's replays) at the task's step and reset times. The
training time per sample is the calibration's, and never less than one ``act`` for a planner
(it plans at every step after its first episode), nor than one ``explore_act`` for an agent
that explores otherwise (its class declares ``explores``: a model learning that plans on the
ensemble disagreement).

A planner's model fits are counted apart: the calibration's seconds per fitted transition
times the transitions of every fit of the entry's refit schedule
(:func:`~vilc_tasks.agents.model_based.fit_schedule`; a fine-tuning's chunks start from the
transitions of the chunks before). The calibration's fit starts cold and runs more epochs
than a warm-started one, so that term leans high. The fits of an agent whose class declares
``growing_fits`` (a GP's) grow with their data too and are not counted apart: their figures
are lower bounds.

Wall time at W workers comes from list scheduling the entries (source models first) on W
CPUs, each entry holding its CPUs for its estimated time.

Against a results file (:func:`progress`), the recorded entries count at their measured wall
time, and a pending entry whose agent has recorded entries on the same task is priced at
their mean wall time instead of the calibration: what is left of a run, measured where it can be.
"""
from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple

import numpy as np
from tqdm.auto import tqdm

from vilc_tasks.agents.registry import agent_class, make_agent, why_not_applicable
from vilc_tasks.bench.calibration import (
    AgentCost,
    TaskCost,
    budget_steps,
    calibrate_agent,
    calibrate_task,
    entry_seconds,
    learns,
)
from vilc_tasks.bench.plans import entry_keys, source_plan, validate_profile
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.records import DONE_STATUSES, entry_key, latest_records
from vilc_tasks.bench.tasks import backend_has_task, build_env, entry_task, make_task_env, split_entry_task
from vilc_tasks.bench.transfer import model_ready

#: calibrated / measured time of the recorded fixed-gain entries above which --estimate warns
LOADED_CALIBRATION = 1.5


@dataclass
class Estimate:
    """The calibration and the cost of every entry (process seconds), with what is not applicable."""

    profile: Profile
    tasks: Dict[str, TaskCost]
    agents: Dict[str, AgentCost]
    entry_s: Dict[Tuple[str, str, int], float]
    source_s: Dict[Tuple[str, str, int], float]
    not_applicable: Dict[Tuple[str, str], str]
    calibration_s: float
    missing: Dict[str, str] = field(default_factory=dict)

    def process_hours(self) -> Dict[Tuple[str, str], float]:
        """(agent, task) -> process-hours over all seeds; a transfer agent's source learning is
        the row (agent, "<source> (source model)")."""
        out: Dict[Tuple[str, str], float] = {}
        for (agent, task, _), s in self.entry_s.items():
            out[(agent, task)] = out.get((agent, task), 0.0) + s / 3600
        for (agent, task, _), s in self.source_s.items():
            key = (agent, f"{task} (source model)")
            out[key] = out.get(key, 0.0) + s / 3600
        return out

    def wall_s(self, workers: int) -> float:
        """Wall time at ``workers`` CPUs: list scheduling in run order, source models first."""
        slots = [0.0] * max(1, int(workers))
        heapq.heapify(slots)
        model_done: Dict[Tuple[str, int], float] = {}
        end = 0.0

        def place(cost: float, cpus: int, not_before: float = 0.0) -> float:
            cpus = min(cpus, len(slots))
            taken = [heapq.heappop(slots) for _ in range(cpus)]
            start = max(max(taken), not_before)
            for _ in taken:
                heapq.heappush(slots, start + cost)
            return start + cost

        for (agent, _task, seed), cost in self.source_s.items():
            model_done[(agent, seed)] = place(cost, self.profile.cpus(agent))
            end = max(end, model_done[(agent, seed)])
        for (agent, task, seed), cost in self.entry_s.items():
            learner = self.profile.finetune[agent].source if agent in self.profile.finetune else agent
            end = max(end, place(cost, self.profile.cpus(agent), model_done.get((learner, seed), 0.0)))
        return end


@dataclass
class Progress:
    """A profile's results file against its estimate (process seconds per entry).

    Attributes:
        done_s: recorded entries, at their measured wall time (``wall_time_s``).
        left: the estimate of what is left: the pending entries, each at its recorded
            siblings' mean wall time where its (agent, task) has recorded entries, else at the
            calibration, and the source models not yet learnt.
        from_records: pending entries priced from their recorded siblings.
        scaled: pending entries of an agent recorded on other tasks only: the calibration times
            that agent's measured / calibrated time on its recorded entries.
        load: the calibration's time over the measured one, median over the recorded entries
            of agents that do not learn (env steps only): well above 1, the machine was busier
            during the calibration than during the run, and calibrated figures lean high by
            about that factor (None without such entries).
    """

    done_s: Dict[Tuple[str, str, int], float]
    left: Estimate
    from_records: Tuple[Tuple[str, str, int], ...]
    scaled: Tuple[Tuple[str, str, int], ...] = ()
    load: Optional[float] = None


def progress(est: Estimate, records: Iterable[Mapping[str, Any]], model_dir: Path) -> Progress:
    """What is done and what is left of ``est``'s profile, given the ``records`` of its results
    file and its transfer agents' learnt files under ``model_dir``."""
    latest = {entry_key(r): r for r in latest_records(records) if r["status"] in DONE_STATUSES}
    done_s = {key: float(r.get("wall_time_s") or 0.0) for key, r in latest.items() if key in est.entry_s}
    timed = {key: float(r["wall_time_s"]) for key, r in latest.items()
             if r["status"] == "ok" and r.get("wall_time_s") is not None}
    measured: Dict[Tuple[str, str], List[float]] = {}
    for (agent, task, _), seconds in timed.items():
        measured.setdefault((agent, task), []).append(seconds)
    # an agent's measured / calibrated time on its recorded entries scales its other tasks' estimates
    totals: Dict[str, np.ndarray] = {}
    for key, seconds in timed.items():
        if est.entry_s.get(key, 0.0) > 0:
            totals[key[0]] = totals.get(key[0], np.zeros(2)) + (seconds, est.entry_s[key])
    left_s, from_records, scaled = {}, [], []
    for key, seconds in est.entry_s.items():
        if key in done_s:
            continue
        if key[:2] in measured:
            left_s[key] = float(np.mean(measured[key[:2]]))
            from_records.append(key)
        elif key[0] in totals:
            left_s[key] = seconds * float(totals[key[0]][0] / totals[key[0]][1])
            scaled.append(key)
        else:
            left_s[key] = seconds
    sources = {(agent, task, seed): s for (agent, task, seed), s in est.source_s.items()
               if not model_ready(source_plan(est.profile, agent), seed, model_dir, split_entry_task(task)[1])}
    left = dataclasses.replace(est, entry_s=left_s, source_s=sources)
    loads = [est.entry_s[key] / seconds for key, seconds in timed.items()
             if seconds > 0 and est.entry_s.get(key, 0.0) > 0 and not learns(est.profile.agent_of(key[0]))]
    load = float(np.median(loads)) if loads else None
    return Progress(done_s, left, tuple(from_records), tuple(scaled), load)


def format_progress(prog: Progress, workers: int) -> str:
    """The ``--estimate`` lines on a run under way: recorded and left, in process-hours."""
    left = prog.left
    n_left, n_sources = len(left.entry_s), len(left.source_s)
    hours = (sum(left.entry_s.values()) + sum(left.source_s.values())) / 3600
    lines = [f"recorded: {len(prog.done_s)} of {len(prog.done_s) + n_left} applicable entries, "
             f"{sum(prog.done_s.values()) / 3600:.3g} process-hours measured",
             f"left: {n_left} entries" + (f" and {n_sources} source model(s)" if n_sources else "")
             + f", {hours:.3g} process-hours ({len(prog.from_records)} at their recorded siblings' mean wall time, "
               f"{len(prog.scaled)} at the calibration scaled by their agent's measured / calibrated time, "
               f"the rest calibrated)",
             f"wall time left at {workers} worker(s): {_duration(left.wall_s(workers))}"]
    if prog.load is not None and prog.load > LOADED_CALIBRATION:
        measured = set(prog.from_records) | set(prog.scaled)  # priced off the run's own times already
        at_run_speed = sum(s if key in measured else s / prog.load for key, s in left.entry_s.items())
        at_run_speed += sum(left.source_s.values()) / prog.load
        lines.append(f"warning: the calibration ran {prog.load:.1f}x slower than the recorded entries of agents "
                     "that do not learn: the machine was busier during it than during the run, so the "
                     f"calibrated figures lean high by about that much (at the run's speed: about "
                     f"{at_run_speed / 3600:.3g} process-hours left)")
    return "\n".join(lines)


def estimate(profile: Profile, *, progress: bool = True, log: Any = None) -> Estimate:
    """Calibrate ``profile``'s tasks and agents here and estimate the cost of every entry."""
    log = log or tqdm.write
    started = time.perf_counter()
    profile = validate_profile(profile)
    entries = entry_keys(profile)
    tasks: Dict[str, TaskCost] = {}
    envs: Dict[str, Any] = {}
    missing: Dict[str, str] = {}
    wanted_tasks = list(dict.fromkeys(t for _, t, _ in entries))
    transfer = tuple(a for a in profile.transfer_agents if a in profile.agents)
    sources = [entry_task(profile.transfer_source, b) for b in profile.backends] if transfer else []
    na: Dict[Tuple[str, str], str] = {}
    agents: Dict[str, AgentCost] = {}
    learners = [a for a in profile.agents if profile.budget(a) > 0 and learns(profile.agent_of(a))]
    steps = len(wanted_tasks) + len(sources) + len(learners)
    with tqdm(total=steps, desc="calibrating", unit="step", disable=not progress) as bar:
        try:
            for task in wanted_tasks:
                reason = backend_has_task(*split_entry_task(task))
                if reason is not None:
                    missing[task] = reason
                else:
                    tasks[task], envs[task] = calibrate_task(task, profile)
                bar.update(1)
            for agent in profile.agents:
                for task in envs:
                    env = _entry_env(agent, task, profile, envs)
                    reason = why_not_applicable(profile.agent_of(agent), env)
                    if env is not envs[task]:
                        env.close()
                    if reason is not None:
                        na[(agent, task)] = reason
            source_envs: Dict[str, Any] = {}
            for source in sources:
                task_id, backend = split_entry_task(source)
                kwargs = dict(profile.transfer_env_kwargs)
                if backend != "robosuite":
                    kwargs["backend"] = backend
                source_profile = _with_env_kwargs(profile, task_id, kwargs)
                tasks[f"{source} (source)"], source_envs[source] = calibrate_task(source, source_profile)
                bar.update(1)
            for agent in learners:
                if agent in profile.finetune:  # costs what its transfer agent costs per sample
                    bar.update(1)
                    continue
                if agent in transfer and sources:
                    where = sources[0]
                    cost = tasks[f"{where} (source)"]
                    env = build_env(split_entry_task(where)[0], split_entry_task(where)[1],
                                      profile.source_kwargs(agent), profile.common(agent))
                else:
                    where = next((t for t in envs if (agent, t) not in na
                                  and profile.runs(agent, split_entry_task(t)[0])), None)
                    if where is None:
                        bar.update(1)
                        continue
                    cost, env = tasks[where], _entry_env(agent, where, profile, envs)
                bar.set_postfix_str(f"{agent} on {where}")
                try:
                    agents[agent] = calibrate_agent(agent, where, env, cost, profile)
                finally:
                    if env not in envs.values():
                        env.close()
                log(f"calibrated {agent} on {where}: {agents[agent].samples} samples in "
                    f"{agents[agent].train_wall_s:.1f} s, act {agents[agent].act_s * 1000:.1f} ms")
                bar.update(1)
        finally:
            for env in list(envs.values()) + list(locals().get("source_envs", {}).values()):
                env.close()
    entry_s: Dict[Tuple[str, str, int], float] = {}
    source_s: Dict[Tuple[str, str, int], float] = {}
    built: Dict[str, Any] = {}  # one agent per label, asked what it simulates besides
    for agent, task, seed in entries:
        if task in missing or (agent, task) in na:
            continue
        steps = tasks[task].episode_steps
        budget = budget_steps(agent, profile, steps) if learns(profile.agent_of(agent)) else 0  # baselines: none
        if agent in profile.finetune:
            tune = profile.finetune[agent]
            evals = (math.ceil(tune.budget / tune.eval_every) + 1) * tune.curve_episodes
            entry_s[(agent, task, seed)] = entry_seconds(tasks[task], agents.get(tune.source), tune.budget,
                                                          profile.eval_episodes + evals, tune.eval_every)
        elif agent in transfer:
            backend = split_entry_task(task)[1]
            source = entry_task(profile.transfer_source, backend)
            if (agent, source, seed) not in source_s and f"{source} (source)" in tasks:
                source_s[(agent, source, seed)] = entry_seconds(
                    tasks[f"{source} (source)"], agents.get(agent),
                    budget_steps(agent, profile, tasks[f"{source} (source)"].episode_steps), 0)
            entry_s[(agent, task, seed)] = entry_seconds(tasks[task], agents.get(agent), 0, profile.eval_episodes)
        else:
            episodes = len(profile.eval_seeds(seed, agent))
            entry_s[(agent, task, seed)] = entry_seconds(tasks[task], agents.get(agent), budget, episodes)
            # whole episodes the agent simulates besides (a search, an oracle's replays)
            if agent not in built:
                built[agent] = make_agent(profile.agent_of(agent), **profile.options(agent))
            searched, replays = built[agent].simulated_episodes(tasks[task].action_dim)
            entry_s[(agent, task, seed)] += ((searched + replays * episodes)
                                             * (steps * tasks[task].step_s + tasks[task].reset_s))
    return Estimate(profile, tasks, agents, entry_s, source_s, na, time.perf_counter() - started, missing)


def _entry_env(agent: str, task: str, profile: Profile, envs: Mapping[str, Any]) -> Any:
    """The calibrated env of ``task``, or, when the agent's entries see the task otherwise (a
    variant's env kwargs, CommonStiffness), a new env as its entries make it."""
    task_id = split_entry_task(task)[0]
    if profile.task_kwargs(agent, task_id) == dict(profile.env_kwargs.get(task_id, {})) and not profile.common(agent):
        return envs[task]
    return make_task_env(task, profile, agent)


def _with_env_kwargs(profile: Profile, task_id: str, kwargs: Mapping[str, Any]) -> Profile:
    env_kwargs = {**profile.env_kwargs, task_id: {k: v for k, v in kwargs.items() if k != "backend"}}
    return dataclasses.replace(profile, env_kwargs=env_kwargs)


def _hours(h: float) -> str:
    if h == 0:
        return "-"
    return f"{h:.3g}"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def format_estimate(est: Estimate, workers: int) -> str:
    """The ``--estimate`` printout: entries, process-hours per agent and task, wall time."""
    p = est.profile
    n_entries = len(entry_keys(p))
    runnable = len(est.entry_s)
    lines = [f"profile {p.name}: {n_entries} entries ({runnable} applicable, {n_entries - runnable} not), "
             f"{len(p.seeds)} seed(s) x {p.eval_episodes} evaluation episode(s)"
             + (f", plus {len(est.source_s)} transfer source model(s)" if est.source_s else ""),
             f"calibrated on this machine in {est.calibration_s:.0f} s:"]
    for task, c in est.tasks.items():
        lines.append(f"  {task}: env {c.step_s * 1000:.1f} ms/step, episode {c.episode_steps} steps, "
                     f"build {c.build_s:.2f} s, reset {c.reset_s:.2f} s")
    for agent, c in est.agents.items():
        lines.append(f"  {agent} ({p.cpus(agent)} CPU): train {c.train_s_per_sample * 1000:.1f} ms/sample beyond the "
                     f"env (from {c.samples} samples on {c.calibrated_on}), act {c.act_s * 1000:.1f} ms")
    hours = est.process_hours()
    columns = list(dict.fromkeys(t for _, t in hours))
    short = {t: t.split("/")[-1].replace("-v0", "") for t in columns}
    lines += ["", "process-hours per agent and task (all seeds):", "",
              "| agent | " + " | ".join(short[t] for t in columns) + " | total |",
              "|---|" + "---|" * (len(columns) + 1)]
    for agent in dict.fromkeys(a for a, _ in hours):
        row = [_hours(hours.get((agent, t), 0.0)) if (agent, t) not in est.not_applicable else "n/a" for t in columns]
        total = sum(v for (a, _), v in hours.items() if a == agent)
        lines.append(f"| {agent} | " + " | ".join(row) + f" | {_hours(total)} |")
    total_h = sum(hours.values())
    longest = max(list(est.entry_s.values()) + list(est.source_s.values()) or [0.0])
    lines += ["", f"total: {total_h:.4g} process-hours; longest entry {_duration(longest)}",
              f"wall time at {workers} worker(s): {_duration(est.wall_s(workers))}"
              + "".join(f"; at {w}: {_duration(est.wall_s(w))}" for w in (2, 8, 32, 128) if w != workers)]
    note = _fits_note(p)
    if note:
        lines.append(note)
    return "\n".join(lines)


def _fits_note(profile: Profile) -> str:
    """How far the model fits of the profile's agents are from measured: those whose fits grow
    with their data (lower bounds) and the planners' (counted on their refit schedule, high)."""
    agents = list(dict.fromkeys(profile.agent_of(a) for a in profile.agents))
    growing = [a.upper() + "'s" for a in agents if agent_class(a).growing_fits]
    planners = [a.upper() + "'s" for a in agents if agent_class(a).planner]
    parts = []
    if growing:
        parts.append(f"{' and '.join(growing)} GP fits are extrapolated from a short run: lower bounds")
    if planners:
        parts.append(f"{' and '.join(planners)} fits are counted on their refit schedule at the cost of one cold fit: "
                     "they lean high")
    return f"({'; '.join(parts)})" if parts else ""
