"""What every worker runs: a :class:`Job` (an entry, or a transfer agent's source learning)
turned into its record by :func:`execute`, the same function under every executor.

:func:`execute` builds the entry's own env, sets torch's and BLAS's thread counts from the
job's CPUs, trains and evaluates, and returns the entry's record (or an error record with the
traceback). An entry shares no state with other entries, so its record is the same under
every executor; only its timings, ``host`` and ``executor`` differ.
"""
from __future__ import annotations

import os
import socket
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

from vilc_tasks.agents.registry import agent_class
from vilc_tasks.bench.entries import entry_env, run_entry, tensorboard_folder
from vilc_tasks.bench.plans import EntryPlan, ModelPlan
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.records import CHECKPOINT_DIR, MODEL_DIR, machine, status_record
from vilc_tasks.bench.tasks import DEFAULT_BACKEND, make_task_env, split_entry_task
from vilc_tasks.bench.transfer import pretrained_agent
from vilc_tasks.forwarding import Forwarded

ENTRY = "entry"  # an (agent, task, seed) entry of the leaderboard: one line of results.jsonl
MODEL = "model"  # a transfer agent's learning on the transfer source (one file per agent and seed)


@dataclass(frozen=True)
class Job:
    """One unit of work: an entry, or a transfer agent's source learning.

    Attributes:
        kind: :data:`ENTRY` or :data:`MODEL`.
        plan: what it runs: an :class:`~vilc_tasks.bench.plans.EntryPlan` (an entry) or a
            :class:`~vilc_tasks.bench.plans.ModelPlan` (a source learning).
        out_dir: the output folder (models and checkpoints live below it).
    """

    kind: str
    plan: Union[EntryPlan, ModelPlan]
    out_dir: str

    @property
    def agent(self) -> str:
        """The label of the agent it runs."""
        return self.plan.label

    task = Forwarded("plan", 'The entry\'s task as recorded (``"<id>"`` or ``"<id>@<backend>"``); for a '
                     ":data:`MODEL` job, the transfer source on the entry's backend.")
    seed = Forwarded("plan", "The training seed.")
    cpus = Forwarded("plan", "CPUs the job asks for; torch and BLAS use this many threads.")

    @property
    def key(self) -> Tuple[str, str, str, int]:
        return self.kind, self.agent, self.task, self.seed

    @property
    def label(self) -> str:
        what = f"{self.agent} | {self.task} | seed {self.seed}"
        return what if self.kind == ENTRY else f"{what} (source model)"


@dataclass
class Outcome:
    """What came back for a job: its record, or why the worker running it died."""

    job: Job
    record: Optional[Dict[str, Any]] = None
    crash: Optional[str] = None


@contextmanager
def thread_limits(n: int) -> Iterator[None]:
    """Run with ``n`` torch intra-op threads and (with threadpoolctl installed) ``n`` BLAS threads."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    limiter = None
    try:
        from threadpoolctl import threadpool_limits

        limiter = threadpool_limits(int(n))
    except Exception:  # threadpoolctl is optional; torch's count is what the agents use
        limiter = None
    try:
        yield
    finally:
        torch.set_num_threads(previous)
        if limiter is not None:
            limiter.restore_original_limits()


def execute(job: Job, executor: str, *, catch: bool = True) -> Dict[str, Any]:
    """Run ``job`` here and return its record, stamped with ``executor`` and this host.

    With ``catch`` (the default) an exception becomes an ``"error"`` record holding the
    message, the stage it happened in (``make_env`` or ``run``) and the traceback.
    """
    started = time.perf_counter()
    stage = "make_env" if job.kind == ENTRY else "run"
    try:
        with thread_limits(job.cpus):
            if isinstance(job.plan, ModelPlan):
                record = _learn_model(job.plan, Path(job.out_dir))
            else:
                env = entry_env(job.plan)
                stage = "run"
                try:
                    record = _run_entry_on(job.plan, env, Path(job.out_dir))
                finally:
                    env.close()
    except Exception as exc:
        if not catch:
            raise
        record = status_record("error", job.agent, job.task, job.seed, job.plan.profile,
                               error=f"{type(exc).__name__}: {exc}", stage=stage,
                               traceback=traceback.format_exc(limit=12),
                               wall_time_s=time.perf_counter() - started)
    record.update(executor=executor, host=socket.gethostname(), cpus=job.cpus, machine=machine())
    if job.kind == MODEL:
        record["kind"] = MODEL
    return record


def _run_entry_on(plan: EntryPlan, env: Any, out: Path) -> Dict[str, Any]:
    reason = agent_class(plan.agent.agent).why_not_applicable(env)
    if reason is not None:
        return status_record("not_applicable", plan.label, plan.task, plan.seed, plan.profile, reason=reason)
    return run_entry(plan, env, model_dir=out / MODEL_DIR, checkpoint_dir=out / CHECKPOINT_DIR)


def _learn_model(plan: ModelPlan, out: Path) -> Dict[str, Any]:
    started = time.perf_counter()
    logs = tensorboard_folder(plan, agent_class(plan.source.agent))
    _, samples = pretrained_agent(plan.source, plan.seed, out / MODEL_DIR, plan.backend, logs)
    record = status_record("ok", plan.label, plan.task, plan.seed, plan.profile, samples=samples,
                           wall_time_s=time.perf_counter() - started)
    record["return_mean"] = float("nan")
    return record


def numba_cache_is_cold() -> bool:
    """Whether ``NUMBA_CACHE_DIR`` holds no compiled kernels yet (each worker would compile them)."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    return bool(folder) and not any(Path(folder).rglob("*.nbi"))


def warm_numba_cache(profile: Profile, tasks: List[str], log: Any) -> None:
    """Compile the controllers' kernels once here (a reset and a step of each task) so that
    parallel workers load them from ``NUMBA_CACHE_DIR`` instead of each compiling them."""
    started = time.perf_counter()
    for task in tasks:
        if split_entry_task(task)[1] != DEFAULT_BACKEND:
            continue
        try:
            env = make_task_env(task, profile)
        except Exception:  # the entry itself records the error
            continue
        try:
            env.reset(seed=0)
            env.step(env.action_space.sample() * 0)
        except Exception:
            pass
        finally:
            env.close()
    log(f"compiled the controller kernels into {os.environ.get('NUMBA_CACHE_DIR')} "
        f"({time.perf_counter() - started:.0f} s)")


__all__ = ["ENTRY", "MODEL", "Job", "Outcome", "execute", "numba_cache_is_cold", "thread_limits", "warm_numba_cache"]
