"""One entry per agent run again at today's code, and how far it lands from its record.

``vilc-bench --profile P --rerun-each`` picks, for every agent label of ``P``, the recorded
entry that took the least wall time (a label whose every entry took longer than
``max_minutes`` is left out and listed as such), runs it again with
:func:`~vilc_tasks.bench.driver.rerun_entry` and appends what came of it to
``<out>/reruns.jsonl``: the entry, the recorded and the new mean return with the code that
made each and the CPU kernels each ran on (:func:`~vilc_tasks.bench.records.machine`), and
the differences. An entry rerun before at the same commit with unmodified code
is not run again, so an interrupted run resumes. The profile's leaderboard lists the reruns
(:func:`~vilc_tasks.bench.tables.rerun_lines`).
"""
from __future__ import annotations

import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from vilc_tasks.bench.driver import rerun_entry
from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.records import (
    RERUNS_FILE,
    RESULTS_FILE,
    append_record,
    code_version,
    current_records,
    entry_key,
    read_records,
)

#: a rerun record's schema version
RERUN_SCHEMA = 1


def _stamp(record: Mapping[str, Any]) -> Dict[str, Any]:
    code = record.get("code") or {}
    return {"return_mean": record.get("return_mean"), "commit": code.get("commit"), "modified": code.get("modified"),
            "finished_at": record.get("finished_at"), "host": record.get("host"),
            "machine": record.get("machine"), "wall_time_s": record.get("wall_time_s")}


def rerun_choices(profile: Profile, records: Sequence[Mapping[str, Any]],
                  max_minutes: Optional[float] = None) -> Tuple[List[Tuple[str, str, int]], Dict[str, str]]:
    """The entry to rerun for each agent label of ``profile`` (its fastest current ``ok`` record),
    and why a label has none (no record yet, or every entry above ``max_minutes`` of wall time)."""
    fastest: Dict[str, Mapping[str, Any]] = {}
    for rec in current_records(records, profile):
        if rec.get("status") != "ok":
            continue
        label = rec["agent"]
        if label not in fastest or rec.get("wall_time_s", 0.0) < fastest[label].get("wall_time_s", 0.0):
            fastest[label] = rec
    chosen: List[Tuple[str, str, int]] = []
    skipped: Dict[str, str] = {}
    for label in profile.agents:
        rec = fastest.get(label)
        if rec is None:
            skipped[label] = "no finished record yet"
        elif max_minutes is not None and rec.get("wall_time_s", 0.0) > 60.0 * max_minutes:
            skipped[label] = (f"its fastest entry took {rec['wall_time_s'] / 60:.0f} min "
                              f"(more than {max_minutes:g} min)")
        else:
            chosen.append(entry_key(rec))
    return chosen, skipped


def _done_at(reruns: Sequence[Mapping[str, Any]], key: Tuple[str, str, int], commit: Optional[str]) -> bool:
    return commit is not None and any(
        (r["agent"], r["task"], r["seed"]) == key and r["rerun"]["commit"] == commit and r["rerun"]["modified"] is False
        for r in reruns)


def rerun_each(profile: Profile, out_dir: Path, max_minutes: Optional[float] = None,
               progress: Optional[Callable[[str], None]] = None) -> List[Dict[str, Any]]:
    """Rerun one entry per agent of ``profile`` from ``out_dir`` (:func:`rerun_choices`) and
    append each outcome to ``out_dir/reruns.jsonl``; returns the records appended.

    A label left out is appended too, with its reason, so that the leaderboard says which
    agents were not checked and why.
    """
    out_dir = Path(out_dir)
    records = read_records(out_dir / RESULTS_FILE)
    if not records:
        raise FileNotFoundError(f"no records in {out_dir / RESULTS_FILE}: nothing to rerun")
    chosen, skipped = rerun_choices(profile, records, max_minutes)
    code = code_version()
    path = out_dir / RERUNS_FILE
    done = read_records(path)
    out: List[Dict[str, Any]] = []
    base = {"schema": RERUN_SCHEMA, "profile": profile.name}
    last = {r["agent"]: r for r in done}
    for label, reason in skipped.items():
        if last.get(label, {}).get("reason") == reason and last[label]["rerun"]["commit"] == code["commit"]:
            continue
        rec = {**base, "status": "skipped", "agent": label, "task": None, "seed": None, "reason": reason,
               "rerun": {"commit": code["commit"], "modified": code["modified"]},
               "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        append_record(path, rec)
        out.append(rec)
    for key in chosen:
        if _done_at(done, key, code["commit"]):
            continue
        label, task, seed = key
        if progress is not None:
            progress(f"rerunning {label} | {task} | seed {seed}")
        start = time.time()
        result = rerun_entry(profile, out_dir, label, task, seed)
        rerun = {**_stamp(result["rerun"]), "wall_time_s": time.time() - start}
        rec = {**base, "status": "ok", "agent": label, "task": task, "seed": seed,
               "command": f"vilc-bench --profile {profile.name} --out {out_dir.as_posix()} "
                          f"--rerun {label} {task} {seed}",
               "recorded": _stamp(result["recorded"]), "rerun": rerun, "difference": result["difference"],
               "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        append_record(path, rec)
        out.append(rec)
    return out


__all__ = ["RERUN_SCHEMA", "rerun_choices", "rerun_each"]
