"""The leaderboard's records: the results file, its record schema and what a record stands for.

``<out>/results.jsonl`` holds one JSON record per line, one per finished (agent, task, seed)
entry: "ok" (trained and evaluated), "not_applicable" (with the reason) or "error" (with the
stage and traceback, retried on the next run). This module reads and appends them
(:func:`read_records`, :func:`append_record`), keys them (:func:`entry_key`), makes the
status records (:func:`status_record`), stamps the code and the machine's numeric kernels
that made them (:func:`code_version`, :func:`machine`) and says whether a done record still
stands for its entry in a profile (:func:`record_matches`, :func:`current_records`). The
reports read the results through this module only.
"""
from __future__ import annotations

import functools
import json
import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence

from vilc_tasks import __version__
from vilc_tasks.bench.plans import EntryKey, agent_plan, entry_keys, entry_plan, validate_profile
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.checks import jsonable

RESULTS_FILE = "results.jsonl"
RERUNS_FILE = "reruns.jsonl"  # one entry per agent run again at a later commit (vilc_tasks.bench.reruns)
MODEL_DIR = "models"  # learnt files of the transfer agents, one per (agent, seed)
CHECKPOINT_DIR = "checkpoints"  # training checkpoints of unfinished entries (profiles with checkpoints)
RECORD_SCHEMA = 1
DONE_STATUSES = ("ok", "not_applicable")
#: tracked folders of results, left out of a record's ``modified``: a run appends to them
RESULT_FOLDERS = ("leaderboard", "results")

Log = Callable[[str], None]


# -- the results file ---------------------------------------------------------------
def read_records(path: Path, log: Optional[Log] = None) -> List[Dict[str, Any]]:
    """All records of a JSONL results file; unreadable lines (a run killed mid-write) are skipped."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                if log is not None:
                    log(f"{path}:{lineno}: ignoring an unreadable line (interrupted write?)")
                continue
            if isinstance(record, dict) and {"agent", "task", "seed", "status"} <= set(record):
                records.append(record)
    return records


def _scratch_name(path: Path) -> str:
    return f".{path.name}.{os.getpid()}.tmp"


def append_record(path: Path, record: Mapping[str, Any]) -> None:
    """Add ``record`` as one JSON line at the end of ``path`` and flush it to disk, atomically.

    The file is written anew beside itself and renamed over the old one: a reader, and a
    driver killed at any moment, sees the file before or after the record, never part of its
    line. (An append cannot promise that: a SIGKILL cuts a ``write()`` of several pages to a
    regular file short, leaving a torn line.) A torn line an older writer left at the end is
    closed first, so that the new record stays parseable.
    """
    path = Path(path)
    line = (json.dumps(jsonable(record)) + "\n").encode("utf-8")
    old = path.read_bytes() if path.exists() else b""
    if old and not old.endswith(b"\n"):
        old += b"\n"
    data = memoryview(old + line)
    tmp = path.with_name(_scratch_name(path))
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        written = 0
        while written < len(data):
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    try:  # the rename itself on disk
        folder = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(folder)
    except OSError:
        pass
    finally:
        os.close(folder)


def remove_partial_writes(path: Path) -> None:
    """Delete the scratch copies of ``path`` that a writer killed in :func:`append_record` left."""
    path = Path(path)
    for scratch in path.parent.glob(f".{path.name}.*.tmp"):
        scratch.unlink(missing_ok=True)


def entry_key(record: Mapping[str, Any]) -> EntryKey:
    """The (agent, task, seed) identity of a record (the task names its backend:
    :func:`~vilc_tasks.bench.tasks.entry_task`)."""
    return str(record["agent"]), str(record["task"]), int(record["seed"])


def latest_records(records: Iterable[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """One record per (agent, task, seed): the last done one, else the last failure."""
    chosen: Dict[EntryKey, Dict[str, Any]] = {}
    for record in records:
        key = entry_key(record)
        previous = chosen.get(key)
        if previous is None or record["status"] in DONE_STATUSES or previous["status"] not in DONE_STATUSES:
            chosen[key] = dict(record)
    return list(chosen.values())


# -- what a record says about itself ------------------------------------------------
def now() -> str:
    """The time a record is finished, UTC, to the second."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def status_record(status: str, label: str, task: str, seed: int, profile: str, **extra: Any) -> Dict[str, Any]:
    """A record of ``status`` (e.g. "not_applicable" with a ``reason``, "error" with an ``error``)
    for the entry (``label``, ``task`` as recorded, ``seed``) of the profile named ``profile``."""
    return {"schema": RECORD_SCHEMA, "status": status, "profile": profile, "agent": label,
            "task": task, "seed": seed, "finished_at": now(), **extra}


@functools.lru_cache(maxsize=1)
def code_version() -> Dict[str, Any]:
    """What code made a record: the package version and, in a git checkout, the commit and
    whether tracked files outside :data:`RESULT_FOLDERS` differed from it (``None`` where git
    cannot tell): the results files a run writes into do not make its code modified."""
    return _code_version(Path(__file__).resolve().parents[2], __version__)


def _code_version(root: Path, version: str) -> Dict[str, Any]:

    def git(*args: str) -> Optional[str]:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    outside = [f":(exclude){folder}" for folder in RESULT_FOLDERS]
    status = git("status", "--porcelain", "--untracked-files=no", "--", ".", *outside) if commit else None
    return {"version": version, "commit": commit, "modified": None if status is None else bool(status)}


def machine() -> Dict[str, Any]:
    """The CPU and numeric kernels a record's floats come from: the CPU's model name, the
    instruction set torch dispatches its CPU kernels to (``torch.backends.cpu.get_cpu_capability``,
    which ``ATEN_CPU_CAPABILITY`` can lower) and every BLAS loaded in this process with the core
    type it runs (numpy's, scipy's and torch's are loaded first; ``OPENBLAS_CORETYPE`` can set the
    type; ``None`` without threadpoolctl).

    A learner's record is reproduced bit for bit only on the same kernels: a GP fit or a
    network update rounds differently under AVX-512 than under AVX2, and the policy search that
    follows amplifies the difference as another training seed would. The physics of the
    fixed-stiffness baselines does not depend on them on these tasks.
    """
    import scipy.linalg  # noqa: F401  (its BLAS is loaded, so that every process names the same ones)
    import torch

    blas = None
    try:
        from threadpoolctl import threadpool_info

        blas = "; ".join(sorted({f"{lib.get('internal_api')} {lib.get('version')} {lib.get('architecture')}"
                                 for lib in threadpool_info() if lib.get("user_api") == "blas"})) or None
    except Exception:  # threadpoolctl is optional: the record says it could not tell
        blas = None
    return {"cpu": _cpu_model(), "torch_cpu": torch.backends.cpu.get_cpu_capability(), "blas": blas}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def same_kernels(first: Optional[Mapping[str, Any]], second: Optional[Mapping[str, Any]]) -> Optional[bool]:
    """Whether two records' :func:`machine` stamps name the same torch and BLAS kernels (``None``
    where either record has no stamp)."""
    if not first or not second:
        return None
    return all(first.get(k) == second.get(k) for k in ("torch_cpu", "blas"))


# -- whether a record stands for its entry ------------------------------------------
def entry_protocol(profile: Profile, label: str, task: str, seed: int) -> Dict[str, Any]:
    """What the record of the entry (``label``, ``task`` as recorded, ``seed``) must have been
    made with to stand for it in ``profile`` (:attr:`~vilc_tasks.bench.plans.EntryPlan.protocol`)."""
    return entry_plan(profile, label, task, seed).protocol


def record_matches(record: Mapping[str, Any], protocol: Mapping[str, Any]) -> bool:
    """Whether a done record was made with ``protocol`` (:func:`entry_protocol`). A record from
    before records carried their protocol is compared on what it holds: budget, options, env
    keyword arguments, evaluation seeds and, for a transfer, the source's samples; a record of
    an entry found not applicable always matches."""
    if record.get("status") != "ok":
        return True
    if "protocol" in record:
        return jsonable(record["protocol"]) == protocol
    held = {"budget": record.get("budget"), "agent_kwargs": record.get("agent_kwargs"),
            "env_kwargs": record.get("env_kwargs"),
            "eval_seeds": [ep.get("reset_seed") for ep in record.get("episodes", [])]}
    if any(jsonable(value) != protocol[key] for key, value in held.items()):
        return False
    source = protocol.get("source")
    return source is None or not record.get("source_samples") or int(record["source_samples"]) == source["budget"]


def current_records(records: Sequence[Mapping[str, Any]], profile: Optional[Profile]) -> List[Dict[str, Any]]:
    """``records`` without those of the profile's planned entries that it now makes otherwise
    (:func:`record_matches`): a report of the profile shows what its protocol gives, the
    entries made otherwise count as pending until they are run again. Without a profile, all."""
    if profile is None:
        return [dict(r) for r in records]
    planned = set(entry_keys(profile))
    plans = {label: agent_plan(profile, label) for label in {key[0] for key in planned}}

    def stands(record: Mapping[str, Any]) -> bool:
        label, task, seed = entry_key(record)
        return record_matches(record, entry_plan(profile, label, task, seed, agent=plans[label]).protocol)

    return [dict(r) for r in records if entry_key(r) not in planned or stands(r)]


def planned_keys(profile: Profile) -> List[EntryKey]:
    """The (agent, task, seed) entries of ``profile`` as it names its tasks, in run order."""
    return entry_keys(profile)


def pending_keys(profile: Profile, records: Iterable[Mapping[str, Any]]) -> List[EntryKey]:
    """The (agent, task, seed) entries of ``profile`` (task names resolved to their ids, as the
    records hold them) with no done record in ``records``."""
    done = {entry_key(r) for r in latest_records(records) if r["status"] in DONE_STATUSES}
    return [key for key in entry_keys(validate_profile(profile)) if key not in done]


__all__ = ["CHECKPOINT_DIR", "DONE_STATUSES", "MODEL_DIR", "RECORD_SCHEMA", "RERUNS_FILE", "RESULTS_FILE",
           "RESULT_FOLDERS",
           "append_record", "code_version", "current_records", "entry_key", "entry_protocol", "latest_records",
           "machine", "now", "pending_keys", "planned_keys", "read_records", "record_matches", "remove_partial_writes",
           "same_kernels", "status_record"]
