"""The leaderboard: profiles, the driver that fills ``results.jsonl``, and report writers.

Layers, each importing only those before it:

- :mod:`.profiles` (what to run; the registry of installed profiles), :mod:`.tasks` (task
  names, entry tasks per backend, their envs), :mod:`.plans` (a profile resolved per label and
  per entry);
- :mod:`.records` (the results file, its schema, provenance, and whether a record still stands
  for its entry);
- :mod:`.episodes`, :mod:`.transfer`, :mod:`.entries` (one entry: episodes, transfer models,
  fine-tuning, its record), :mod:`.jobs` (what every worker runs);
- :mod:`.executors` (in-process, local workers, Ray) and :mod:`.driver` (the schedule, the
  results writer, :func:`run_benchmark`);
- reports over the records only: :mod:`.statistics`, :mod:`.summary`, :mod:`.tables`,
  :mod:`.plots`, :mod:`.report`; the cost estimate: :mod:`.calibration`, :mod:`.estimate`.

Command line: ``vilc-bench`` or ``python -m vilc_tasks.bench`` (see :mod:`.cli`).
"""
from vilc_tasks.bench.driver import RunSummary, run_benchmark
from vilc_tasks.bench.entries import run_entry
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.bench.profiles import PROFILES, Profile, get_profile, profile_names
from vilc_tasks.bench.records import read_records
from vilc_tasks.bench.report import Report, leaderboard_markdown, summarise, write_csv, write_report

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
