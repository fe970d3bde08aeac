"""Where the leaderboard's entries run: in this process, in local worker processes, or on Ray.

Every executor runs :class:`~vilc_tasks.bench.jobs.Job` s through the same function,
:func:`~vilc_tasks.bench.jobs.execute`, so an entry's record is the same under every executor;
only its timings, ``host``, ``machine`` (on another host) and ``executor`` differ.

The driver (:func:`vilc_tasks.bench.driver.run_benchmark`) alone writes ``results.jsonl``;
executors only hand records back. A worker that dies mid-job (killed, out of memory) is
reported as a crash (:attr:`~vilc_tasks.bench.jobs.Outcome.crash`); the driver retries the job
a bounded number of times.

- :class:`InProcessExecutor` (``--jobs 1``, the default): one job at a time in the driver.
- :class:`LocalExecutor` (``--jobs N``): N worker processes started with ``spawn``; each one
  imports ``vilc_tasks`` itself and exits when the driver goes away.
- :class:`RayExecutor` (``--executor ray [--address ADDR]``): each job is a Ray task asking for
  ``job.cpus`` CPUs; Ray is imported only here (the ``ray`` extra).
"""
from __future__ import annotations

import math
import os
import socket
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional

from vilc_tasks.bench.jobs import Job, Outcome, execute
from vilc_tasks.bench.records import CHECKPOINT_DIR, MODEL_DIR

EXECUTORS = ("inprocess", "local", "ray")
DEFAULT_MAX_RETRIES = 2
# BLAS / OpenMP pools read these when they load: workers start with one thread each and
# :func:`~vilc_tasks.bench.jobs.thread_limits` raises torch's count to the job's CPUs.
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


class ExecutorError(RuntimeError):
    """An executor cannot start (bad settings, unreachable cluster, unwritable shared folder)."""


def probe_storage(out_dir: str, token_name: str, token: str) -> Optional[str]:
    """None if this machine sees the driver's token file in ``out_dir`` and can write there,
    else what is wrong (run on every node before a Ray run starts)."""
    host = socket.gethostname()
    folder = Path(out_dir)
    try:
        seen = (folder / token_name).read_text()
    except OSError as e:
        return f"{host} cannot read {folder} ({e}): it does not see the driver's output folder"
    if seen != token:
        return f"{host} sees another {folder} than the driver (a local folder, not shared storage)"
    probe = folder / f".write-probe-{host}-{os.getpid()}"
    try:
        for sub in (MODEL_DIR, CHECKPOINT_DIR):
            (folder / sub).mkdir(parents=True, exist_ok=True)
        probe.write_text(host)
        probe.unlink()
    except OSError as e:
        return f"{host} cannot write to {folder} ({e})"
    return None


# -- executors ----------------------------------------------------------------------
class Executor:
    """The interface the driver uses.

    ``capacity`` CPUs are available; the driver keeps the CPUs of its submitted jobs within
    it (a job larger than the whole capacity still runs, alone). ``submit`` starts a job;
    ``wait`` blocks up to ``timeout`` seconds and returns the outcomes that arrived.
    """

    name = "executor"
    capacity = 1
    max_retries = DEFAULT_MAX_RETRIES

    def submit(self, job: Job) -> None:
        raise NotImplementedError

    def wait(self, timeout: Optional[float] = None) -> List[Outcome]:
        raise NotImplementedError

    def check_storage(self, out_dir: Path) -> None:
        """Raise :class:`ExecutorError` if a worker could not write to ``out_dir``."""

    def close(self) -> None:
        pass

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class InProcessExecutor(Executor):
    """One job at a time, in the driver's own process (exceptions re-raised with ``fail_fast``)."""

    name = "inprocess"

    def __init__(self, *, fail_fast: bool = False) -> None:
        self._queue: List[Job] = []
        self.fail_fast = fail_fast

    def submit(self, job: Job) -> None:
        self._queue.append(job)

    def wait(self, timeout: Optional[float] = None) -> List[Outcome]:
        if not self._queue:
            return []
        job = self._queue.pop(0)
        return [Outcome(job, execute(job, self.name, catch=not self.fail_fast))]


def _worker_main(conn: Any, parent_pid: int) -> None:
    """A local worker: run the jobs the driver sends until it sends None or goes away."""
    import vilc_tasks  # noqa: F401  (registers the tasks in this process)

    def watch_parent() -> None:
        # Never outlive the driver: a rerun would otherwise race this worker for a checkpoint.
        while True:
            if os.getppid() != parent_pid:
                os._exit(3)
            time.sleep(0.5)

    threading.Thread(target=watch_parent, daemon=True).start()
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        conn.send(execute(job, LocalExecutor.name))


@dataclass
class _Worker:
    process: Any
    conn: Any
    job: Optional[Job] = None


class LocalExecutor(Executor):
    """``jobs`` worker processes on this machine (``spawn``: each imports ``vilc_tasks`` itself)."""

    name = "local"

    def __init__(self, jobs: int, *, max_retries: int = DEFAULT_MAX_RETRIES) -> None:
        import multiprocessing

        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ExecutorError(f"--jobs must be a whole number >= 1, got {jobs!r}")
        self.capacity = jobs
        self.max_retries = max_retries
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: List[_Worker] = []

    def _start_worker(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True,
                                    name=f"vilc-bench-worker-{len(self._workers)}")
        saved = {k: os.environ.get(k) for k in _THREAD_ENV}
        try:
            for key in _THREAD_ENV:
                os.environ.setdefault(key, "1")
            process.start()
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
        child.close()
        worker = _Worker(process, parent)
        self._workers.append(worker)
        return worker

    @property
    def worker_pids(self) -> Dict[int, Optional[Job]]:
        """Live worker process ids and the job each one runs."""
        return {w.process.pid: w.job for w in self._workers}

    def submit(self, job: Job) -> None:
        worker = next((w for w in self._workers if w.job is None), None)
        if worker is None:
            worker = self._start_worker()
        worker.job = job
        try:
            worker.conn.send(job)
        except (BrokenPipeError, OSError):
            pass  # the worker is dead: wait() reports the crash and the driver retries

    def wait(self, timeout: Optional[float] = None) -> List[Outcome]:
        from multiprocessing.connection import wait as wait_ready

        busy = [w for w in self._workers if w.job is not None]
        if not busy:
            return []
        handles = [w.conn for w in busy] + [w.process.sentinel for w in busy]
        ready = set(wait_ready(handles, timeout))
        outcomes = []
        for worker in busy:
            if worker.conn not in ready and worker.process.sentinel not in ready:
                continue
            job, record = worker.job, None
            try:
                if worker.conn.poll():
                    record = worker.conn.recv()
            except (EOFError, OSError):
                record = None
            if record is not None:
                worker.job = None
                outcomes.append(Outcome(job, record))
                continue
            worker.process.join(timeout=5)
            code = worker.process.exitcode
            how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            outcomes.append(Outcome(job, crash=f"worker process {worker.process.pid} died ({how})"))
            worker.conn.close()
            self._workers.remove(worker)
        return outcomes

    def close(self) -> None:
        for worker in self._workers:
            try:
                worker.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for worker in self._workers:
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(timeout=5)
            worker.conn.close()
        self._workers = []


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise ExecutorError(f"--executor ray needs Ray: pip install 'vilc-tasks[ray]' ({e})") from None
    return ray


def check_address(address: str, timeout: float = 3.0) -> None:
    """Raise :class:`ExecutorError` at once if nothing listens at a Ray ``address`` (``host:port``
    or ``ray://host:port``); ``"auto"`` is left to Ray."""
    if address == "auto":
        return
    target = address.split("://", 1)[-1]
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ExecutorError(f"--address must be host:port, ray://host:port or auto, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise ExecutorError(f"cannot reach a Ray cluster at {address} ({e}); start one with "
                            "'ray start --head' there or leave --address out for a local cluster") from None


def _ray_execute(job: Job) -> Dict[str, Any]:
    import vilc_tasks  # noqa: F401  (registers the tasks in the Ray worker)

    return execute(job, RayExecutor.name)


class RayExecutor(Executor):
    """Each job is a Ray task asking for ``job.cpus`` CPUs.

    Args:
        address: a running cluster (``host:port``, ``ray://host:port`` or ``auto``); None
            starts a local cluster on this machine with ``num_cpus`` CPUs (default: all).
        num_cpus: CPUs of the local cluster; with an address, at most this many CPUs are
            used at once (default: the cluster's).
        probe_timeout_s: seconds every node has to answer the storage probe
            (:meth:`check_storage`). A node's first worker imports vilc_tasks (robosuite,
            ManiSkill), which took over 2 minutes on a 2-core machine busy with two other runs.
    """

    name = "ray"

    def __init__(self, address: Optional[str] = None, *, num_cpus: Optional[int] = None,
                 max_retries: int = DEFAULT_MAX_RETRIES, probe_timeout_s: float = 600.0) -> None:
        if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
            raise ExecutorError(f"--jobs must be a whole number >= 1, got {num_cpus!r}")
        if not (isinstance(probe_timeout_s, (int, float)) and math.isfinite(probe_timeout_s) and probe_timeout_s >= 0):
            raise ExecutorError(f"probe_timeout_s must be a finite number of seconds >= 0, got {probe_timeout_s!r}")
        self.probe_timeout_s = float(probe_timeout_s)
        if address is not None:
            check_address(address)
        ray = _import_ray()
        self._ray = ray
        self.max_retries = max_retries
        env_vars = {key: os.environ.get(key, "1") for key in _THREAD_ENV}
        for key in ("MUJOCO_GL", "NUMBA_CACHE_DIR"):
            if key in os.environ:
                env_vars[key] = os.environ[key]
        kwargs: Dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                                      runtime_env={"env_vars": env_vars})
        if address is None:
            kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
        try:
            ray.init(address=address, **kwargs)
        except Exception as e:  # Ray raises ConnectionError, RuntimeError, ValueError, ...
            raise ExecutorError(f"could not start Ray{'' if address is None else f' at {address}'}: "
                                f"{type(e).__name__}: {e}") from None
        cluster = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = min(cluster, num_cpus) if (address is not None and num_cpus) else cluster
        self._remote = ray.remote(_ray_execute)
        self._refs: Dict[Any, Job] = {}

    def check_storage(self, out_dir: Path) -> None:
        ray = self._ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        out_dir = Path(out_dir).resolve()
        token_name, token = f".storage-probe-{uuid.uuid4().hex}", uuid.uuid4().hex
        (out_dir / token_name).write_text(token)
        probe = ray.remote(probe_storage)
        try:
            nodes = [n for n in ray.nodes() if n.get("Alive")]
            refs = [probe.options(num_cpus=0,
                                  scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False))
                    .remote(str(out_dir), token_name, token) for n in nodes]
            _, late = ray.wait(refs, num_returns=len(refs), timeout=self.probe_timeout_s)
            if late:
                silent = [n.get("NodeManagerAddress", n["NodeID"]) for n, r in zip(nodes, refs) if r in late]
                raise ExecutorError(
                    f"{len(silent)} of {len(nodes)} Ray node(s) ({', '.join(silent)}) did not answer the storage "
                    f"probe within {self.probe_timeout_s:g} s: a node too busy to start a worker, or one that "
                    "cannot be reached; retry, or give it longer (RayExecutor(probe_timeout_s=...))")
            problems = [p for p in ray.get(refs) if p is not None]
        finally:
            (out_dir / token_name).unlink(missing_ok=True)
        if problems:
            raise ExecutorError("the output folder must be on storage every Ray node reads and writes: "
                                + "; ".join(problems))

    def submit(self, job: Job) -> None:
        ref = self._remote.options(num_cpus=job.cpus, max_retries=0, name=job.label).remote(job)
        self._refs[ref] = job

    def wait(self, timeout: Optional[float] = None) -> List[Outcome]:
        ray = self._ray
        if not self._refs:
            return []
        ready, _ = ray.wait(list(self._refs), num_returns=1, timeout=timeout)
        if ready:  # collect everything else that is done too
            ready, _ = ray.wait(list(self._refs), num_returns=len(self._refs), timeout=0)
        outcomes = []
        for ref in ready:
            job = self._refs.pop(ref)
            try:
                outcomes.append(Outcome(job, ray.get(ref)))
            except ray.exceptions.RayError as e:  # the worker died (killed, OOM, node lost)
                first = str(e).strip().splitlines()[0] if str(e).strip() else ""
                outcomes.append(Outcome(job, crash=f"{type(e).__name__}: {first}"))
        return outcomes

    def close(self) -> None:
        if self._ray.is_initialized():
            self._ray.shutdown()


def make_executor(name: Optional[str] = None, *, jobs: Optional[int] = None, address: Optional[str] = None,
                  fail_fast: bool = False, max_retries: int = DEFAULT_MAX_RETRIES) -> Executor:
    """The executor for the CLI's ``--executor`` / ``--jobs`` / ``--address``.

    ``name`` None picks "inprocess" for ``jobs`` None or 1, "local" for more.

    Raises:
        ExecutorError: an unknown name, ``jobs`` < 1, an address without Ray, an unreachable
            address, or Ray missing.
    """
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ExecutorError(f"--jobs must be a whole number >= 1 (worker processes), got {jobs!r}")
    if name is None:
        name = "inprocess" if jobs in (None, 1) else "local"
    if name not in EXECUTORS:
        raise ExecutorError(f"unknown executor {name!r}; valid executors are: {', '.join(EXECUTORS)}")
    if address is not None and name != "ray":
        raise ExecutorError(f"--address is for --executor ray, not {name!r}")
    if max_retries < 0:
        raise ExecutorError(f"--retries must be >= 0, got {max_retries}")
    if name == "inprocess":
        if jobs not in (None, 1):
            raise ExecutorError(f"the inprocess executor runs one entry at a time; --jobs {jobs} needs "
                                "--executor local or ray")
        return InProcessExecutor(fail_fast=fail_fast)
    if name == "local":
        executor: Executor = LocalExecutor(jobs or (os.cpu_count() or 1), max_retries=max_retries)
        return executor
    return RayExecutor(address, num_cpus=jobs, max_retries=max_retries)


def describe(executor: Executor) -> str:
    return f"{executor.name} executor, {executor.capacity} CPU{'s' if executor.capacity != 1 else ''}"


__all__ = ["DEFAULT_MAX_RETRIES", "EXECUTORS", "Executor", "ExecutorError", "InProcessExecutor", "LocalExecutor",
           "RayExecutor", "check_address", "describe", "make_executor", "probe_storage"]
