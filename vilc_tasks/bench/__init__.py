"""The leaderboard: profiles, the runner that fills ``results.jsonl``, and report writers.

Command line: ``vilc-bench`` or ``python -m vilc_tasks.bench`` (see :mod:`.cli`).
"""
from vilc_tasks.bench.profiles import PROFILES, Profile, get_profile, profile_names
from vilc_tasks.bench.report import Report, leaderboard_markdown, summarise, write_csv, write_report
from vilc_tasks.bench.runner import RunSummary, read_records, run_benchmark, run_entry, run_episode

__all__ = [
    "PROFILES",
    "Profile",
    "Report",
    "RunSummary",
    "get_profile",
    "leaderboard_markdown",
    "profile_names",
    "read_records",
    "run_benchmark",
    "run_entry",
    "run_episode",
    "summarise",
    "write_csv",
    "write_report",
]
