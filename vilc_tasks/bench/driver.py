"""Run a profile's agents x tasks x seeds and append one JSON line per (agent, task, seed).

Each entry: build its own env and the agent, ``train`` it with the profile's sample
budget, then evaluate ``eval_episodes`` deterministic episodes whose env resets are
seeded (the same seeds for every agent, see :meth:`Profile.eval_seeds`). Entries share
no state, so they run anywhere (:mod:`vilc_tasks.bench.executors`: in this process,
``--jobs N`` local workers, or Ray) with the same records.

Results go to ``<out>/results.jsonl``, one record per entry, written by the driver alone
as soon as the entry ends, so an interrupted run resumes by skipping the (agent, task,
seed) entries already recorded as done ("ok" or "not_applicable"); failed
entries are recorded too and retried on the next run.

This module is the driver: it schedules the jobs (transfer models first, then the entries
they release) on an executor, writes what comes back (:class:`_ResultsWriter`) and retries
the jobs whose worker died. An entry itself is :mod:`vilc_tasks.bench.entries`; the records
:mod:`vilc_tasks.bench.records`.
"""
from __future__ import annotations

import math
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Set, Tuple

from tqdm.auto import tqdm

from vilc_tasks.bench.executors import Executor, describe, make_executor
from vilc_tasks.bench.jobs import ENTRY, MODEL, Job, execute, numba_cache_is_cold, warm_numba_cache
from vilc_tasks.bench.plans import AgentPlan, EntryKey, agent_plan, entry_keys, entry_plan, model_plan, validate_profile
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.records import (
    DONE_STATUSES,
    MODEL_DIR,
    RESULTS_FILE,
    Log,
    append_record,
    code_version,
    entry_key,
    read_records,
    record_matches,
    remove_partial_writes,
    status_record,
)
from vilc_tasks.bench.tasks import backend_has_task, entry_task, resolve_task_id, split_entry_task
from vilc_tasks.bench.transfer import model_ready
from vilc_tasks.errors import UnknownNameError

#: what ``run_benchmark(redo=...)`` runs again of the done entries
REDO_CHOICES = ("uncoded", "all")


@dataclass
class RunSummary:
    """What :func:`run_benchmark` did.

    Attributes:
        results_path: the JSONL results file.
        ran: entries trained and evaluated in this run.
        resumed: entries skipped because the file already recorded them as done.
        not_applicable: (agent, task, reason) pairs skipped in this run.
        failed: (agent, task, seed, error) entries that raised or whose worker kept dying.
        executor: the executor's name.
        retried: jobs started again after their worker died.
        wall_time_s: the run's wall time.
    """

    results_path: Path
    ran: int = 0
    resumed: int = 0
    not_applicable: List[Tuple[str, str, str]] = field(default_factory=list)
    failed: List[Tuple[str, str, int, str]] = field(default_factory=list)
    executor: str = "inprocess"
    retried: int = 0
    wall_time_s: float = 0.0


def _entry_line(record: Mapping[str, Any], attempts: int) -> str:
    """The log line of a finished entry: agent, task, seed, return, time."""
    what = f"{record['agent']} | {record['task']} | seed {record['seed']}"
    tries = f" (attempt {attempts})" if attempts > 1 else ""
    if record["status"] == "ok":
        return (f"done    {what} | return {record.get('return_mean', math.nan):.4g} | "
                f"{record.get('wall_time_s', 0.0):.1f} s{tries}")
    if record["status"] == "not_applicable":
        return f"n/a     {what} | {record.get('reason', '')}"
    return f"FAILED  {what} | {record.get('error', '')} | {record.get('wall_time_s', 0.0):.1f} s{tries}"


def run_benchmark(
    profile: Profile,
    out_dir: Path,
    *,
    fresh: bool = False,
    fail_fast: bool = False,
    progress: bool = True,
    log: Optional[Log] = None,
    executor: Any = None,
    jobs: Optional[int] = None,
    address: Optional[str] = None,
    max_retries: Optional[int] = None,
    on_submit: Optional[Callable[[Any, Any], None]] = None,
    redo: Optional[str] = None,
) -> RunSummary:
    """Run every (agent, task, seed) of ``profile`` not yet in ``out_dir/results.jsonl``.

    Entries run on an executor (:mod:`vilc_tasks.bench.executors`): by default one after
    another in this process; ``jobs`` > 1 local worker processes; ``executor="ray"`` Ray tasks
    (a local cluster, or the one at ``address``). Each entry builds its own env and seeds
    itself, so its record is the same under every executor. Transfer agents' source models
    are learnt first (once per agent and seed, unless the file exists) and the entries using
    them start once their file is there.

    This process alone writes the results file, one complete line per finished entry. A job
    whose worker dies is started again up to ``max_retries`` times (from its checkpoint, with
    the profile's ``checkpoints``), then recorded as an error with the reason.

    Args:
        profile: what to run (validated first; task names are resolved to ids).
        out_dir: output folder (created).
        fresh: move an existing results file aside (timestamped) and start over.
        fail_fast: stop at the first failing entry (in-process: re-raise its exception).
        progress: show a tqdm bar over entries.
        log: where the per-entry lines go (default: ``tqdm.write``).
        executor: an :class:`~vilc_tasks.bench.executors.Executor`, or a name ("inprocess",
            "local", "ray"), or None (from ``jobs``).
        jobs: worker processes (local) or CPUs (Ray's local cluster).
        address: Ray cluster address (``executor="ray"`` only).
        max_retries: starts after a worker died, per job (default: the executor's).
        on_submit: called with (executor, job) after each job is handed to the executor.
        redo: run done entries again, their new records superseding the old ones (which stay
            in the file): ``"uncoded"`` those whose record names no code (made before records
            carried their commit), so that every record says what made it; ``"all"`` every
            entry of ``profile`` (narrow it with ``--agents/--tasks/--seeds``) not already
            recorded by this unmodified commit, so that an interrupted redo resumes, e.g. to
            record a metric added since. None (the default): only pending and stale entries.
    """
    started = time.perf_counter()
    if redo not in (None, *REDO_CHOICES):
        raise ValueError(f"unknown redo {redo!r}; valid choices are {list(REDO_CHOICES)} or None")
    log = log or tqdm.write
    profile = validate_profile(profile)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / RESULTS_FILE
    own_executor = not isinstance(executor, Executor)
    if own_executor:
        executor = make_executor(executor, jobs=jobs, address=address, fail_fast=fail_fast,
                                 **({} if max_retries is None else {"max_retries": max_retries}))
    elif max_retries is not None:
        executor.max_retries = max_retries
    try:
        executor.check_storage(out_dir)
        remove_partial_writes(path)
        if fresh and path.exists():
            backup = path.with_name(f"results.{datetime.now().strftime('%Y%m%d-%H%M%S')}.jsonl")
            path.rename(backup)
            log(f"moved the previous results to {backup}")
        summary = RunSummary(results_path=path, executor=executor.name)
        latest = {entry_key(r): r for r in read_records(path, log) if r["status"] in DONE_STATUSES}
        wanted = entry_keys(profile)
        agents = {label: agent_plan(profile, label) for label in profile.agents}  # each label resolved once
        stale = [k for k in wanted if k in latest
                 and not record_matches(latest[k], entry_plan(profile, *k, agent=agents[k[0]]).protocol)]
        again = [k for k in wanted if redo and k in latest and k not in stale and _redo(latest[k], redo)]
        pending = [k for k in wanted if k not in latest or k in stale or k in again]
        summary.resumed = len(wanted) - len(pending)
        if summary.resumed:
            log(f"resuming {path}: {summary.resumed} of {len(wanted)} entries already done, skipping them")
        if stale:
            log(f"{len(stale)} recorded entries were made with another budget, options, env or evaluation "
                f"seeds than the profile now gives: running them again ({', '.join(map(str, stale[:5]))}"
                f"{', ...' if len(stale) > 5 else ''})")
        if again:
            why = "name no code" if redo == "uncoded" else "are redone"
            log(f"{len(again)} recorded entries {why}: running them again ({', '.join(map(str, again[:5]))}"
                f"{', ...' if len(again) > 5 else ''})")
        with tqdm(total=len(pending), unit="entry", desc=profile.name, disable=not progress) as bar:
            writer = _ResultsWriter(path, summary, bar, log)
            plan = _Schedule.of(profile, agents, pending, out_dir, writer, log)
            _drive(executor, plan, writer, profile, fail_fast=fail_fast, progress=progress, bar=bar,
                   log=log, on_submit=on_submit)
        summary.wall_time_s = time.perf_counter() - started
        log(f"{describe(executor)}: {summary.ran} entries ran in {summary.wall_time_s:.1f} s")
        return summary
    finally:
        if own_executor:
            executor.close()


def _redo(record: Mapping[str, Any], redo: str) -> bool:
    """Whether ``run_benchmark(redo=redo)`` runs the entry of the done ``record`` again."""
    if record["status"] != "ok":
        return False
    code = record.get("code") or {}
    if redo == "uncoded":
        return not code.get("commit")
    now = code_version()
    return not (now["commit"] and code.get("commit") == now["commit"] and code.get("modified") is False
                and now["modified"] is False)


class _ResultsWriter:
    """The only writer of the results file: one complete line per finished entry, never two
    for one entry in a run; keeps the run's summary and progress bar up to date."""

    def __init__(self, path: Path, summary: RunSummary, bar: Any, log: Log) -> None:
        self.path, self.summary, self.bar, self.log = path, summary, bar, log
        self.written: Set[EntryKey] = set()
        self.na_pairs: Set[Tuple[str, str]] = set()

    def record(self, record: Dict[str, Any], attempts: int = 1) -> None:
        key = entry_key(record)
        if key in self.written:
            return
        self.written.add(key)
        if attempts > 1:
            record["attempts"] = attempts
        append_record(self.path, record)
        self.bar.update(1)
        status, summary = record["status"], self.summary
        if status == "ok":
            summary.ran += 1
        elif status == "not_applicable":
            pair = (record["agent"], record["task"])
            if pair not in self.na_pairs:
                self.na_pairs.add(pair)
                summary.not_applicable.append((*pair, str(record.get("reason", ""))))
                self.log(f"skipping {pair[0]} on {pair[1]}: not applicable ({record.get('reason', '')})")
            return
        else:
            summary.failed.append((record["agent"], record["task"], record["seed"], str(record.get("error", ""))))
            if record.get("stage") == "make_env":
                self.log(f"could not make {record['task']}: {record.get('error', '')}")
        self.log(_entry_line(record, attempts))


@dataclass
class _Schedule:
    """What to submit: the transfer source models to learn (first) and the entries ready to
    run (``todo``), and the entries waiting for a model, by (agent, source task, seed)."""

    todo: List[Job]
    waiting: Dict[EntryKey, List[Job]]

    @classmethod
    def of(cls, profile: Profile, agents: Mapping[str, AgentPlan], pending: Sequence[EntryKey], out_dir: Path,
           writer: _ResultsWriter, log: Log) -> "_Schedule":
        trace_seed = min(profile.seeds)
        models: List[Job] = []
        ready: List[Job] = []
        waiting: Dict[EntryKey, List[Job]] = {}
        for label, task, seed in pending:
            missing = backend_has_task(*split_entry_task(task))
            if missing is not None:  # a task the backend lacks: recorded at once, nothing to run
                writer.record(status_record("not_applicable", label, task, seed, profile.name, reason=missing))
                continue
            plan = entry_plan(profile, label, task, seed, record_trace=seed == trace_seed, agent=agents[label])
            job = Job(ENTRY, plan, str(out_dir))
            source = plan.agent.source
            if source is None or model_ready(source, seed, out_dir / MODEL_DIR, plan.backend):
                ready.append(job)
                continue
            key = (source.label, entry_task(source.task, plan.backend), seed)
            if key not in waiting:  # each missing model is learnt once
                waiting[key] = []
                models.append(Job(MODEL, model_plan(profile, source, seed, plan.backend), str(out_dir)))
            waiting[key].append(job)
        if models:
            log(f"learning {len(models)} transfer model(s) first: " + ", ".join(f"{m.agent} seed {m.seed}"
                                                                              for m in models))
        return cls(models + ready, waiting)


def _drive(executor: Executor, plan: _Schedule, writer: _ResultsWriter, profile: Profile, *, fail_fast: bool,
           progress: bool, bar: Any, log: Log, on_submit: Optional[Callable[[Any, Any], None]]) -> None:
    """Submit jobs while the executor has CPUs free, record what comes back, start a crashed
    job again up to the executor's retries, release the entries waiting for a learnt model."""
    todo = plan.todo
    if todo and executor.name != "inprocess" and numba_cache_is_cold():
        warm_numba_cache(profile, list(dict.fromkeys(j.task for j in todo)), log)
    running: Dict[Tuple[str, str, str, int], Job] = {}
    attempts: Dict[Tuple[str, str, str, int], int] = {}
    stop = False

    def finish(job: Job, record: Dict[str, Any]) -> None:
        nonlocal stop
        if job.kind != MODEL:
            writer.record(record, attempts.get(job.key, 1))
            stop = stop or (record["status"] == "error" and fail_fast)
            return
        dependents = plan.waiting.pop((job.agent, job.task, job.seed), [])
        if record["status"] == "ok":
            log(f"done    {job.label} | {record.get('wall_time_s', 0.0):.1f} s")
            todo.extend(dependents)
            return
        log(f"FAILED  {job.label} | {record.get('error', '')}")
        for dep in dependents:
            writer.record(status_record(
                "error", dep.agent, dep.task, dep.seed, profile.name, stage="source_model",
                error=f"learning the transfer source model failed: {record.get('error', '')}",
                traceback=record.get("traceback")))
        stop = stop or fail_fast

    while (todo or running) and not (stop and not running):
        used = sum(j.cpus for j in running.values())
        while todo and not stop and (not running or used + todo[0].cpus <= executor.capacity):
            job = todo.pop(0)
            attempts[job.key] = attempts.get(job.key, 0) + 1
            running[job.key] = job
            used += job.cpus
            if progress:
                bar.set_postfix_str(job.label)
            executor.submit(job)
            if on_submit is not None:
                on_submit(executor, job)
        for outcome in executor.wait(timeout=1.0):
            job = outcome.job
            running.pop(job.key, None)
            if outcome.crash is None:
                finish(job, outcome.record)
                continue
            tries = attempts[job.key]
            if tries <= executor.max_retries:
                writer.summary.retried += 1
                log(f"retry   {job.label}: {outcome.crash}; starting it again "
                    f"(attempt {tries + 1} of {executor.max_retries + 1})")
                todo.insert(0, job)
                continue
            finish(job, status_record(
                "error", job.agent, job.task, job.seed, profile.name, stage="worker",
                error=f"the worker running it died {tries} time(s), last: {outcome.crash}",
                executor=executor.name))
    if stop:
        log(f"stopped at the first failed entry (fail_fast); {len(todo)} not started")


def rerun_entry(profile: Profile, out_dir: Path, agent: str, task: str, seed: int) -> Dict[str, Any]:
    """Run the recorded entry (agent, task, seed) of ``out_dir`` again, in this process and in a
    scratch folder (a transfer agent reuses the recorded learnt file, copied there), and say how
    far the new record lands from the recorded one.

    Returns:
        ``recorded`` and ``rerun`` (the two records) and ``difference``: the absolute and
        relative difference of the mean return, the largest absolute difference of an episode
        return, and of each mean metric.

    Raises:
        KeyError: (an UnknownNameError) if ``out_dir`` holds no finished record of that entry,
            listing the entries it holds.
    """
    profile = validate_profile(profile)
    task = entry_task(resolve_task_id(split_entry_task(task)[0]), split_entry_task(task)[1])
    records = {entry_key(r): r for r in read_records(Path(out_dir) / RESULTS_FILE) if r["status"] == "ok"}
    recorded = records.get((agent, task, int(seed)))
    if recorded is None:
        held = ", ".join(f"{a} {t} {s}" for a, t, s in sorted(records)) or "(none)"
        raise UnknownNameError(f"{out_dir} has no finished record of {agent} {task} seed {seed}; it holds: {held}")
    with tempfile.TemporaryDirectory() as scratch:
        models = Path(out_dir) / MODEL_DIR
        if models.is_dir():
            shutil.copytree(models, Path(scratch) / MODEL_DIR)
        job = Job(ENTRY, entry_plan(profile, agent, task, int(seed), record_trace=recorded.get("trace") is not None),
                  scratch)
        rerun = execute(job, "inprocess", catch=False)
    ep_diff = max((abs(a["return"] - b["return"]) for a, b in zip(recorded["episodes"], rerun["episodes"])),
                  default=math.nan)
    diff = abs(rerun["return_mean"] - recorded["return_mean"])
    return {"recorded": recorded, "rerun": rerun, "difference": {
        "return_mean": diff, "return_mean_relative": diff / max(abs(recorded["return_mean"]), 1e-12),
        "episode_return_max": ep_diff,
        "metrics": {m: abs(rerun["metrics"].get(m, math.nan) - v) for m, v in recorded["metrics"].items()}}}


__all__ = ["REDO_CHOICES", "RunSummary", "rerun_entry", "run_benchmark"]
