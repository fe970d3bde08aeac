"""Turn a results file into a CSV, a Markdown leaderboard and plots; a group of profiles into
one README.

- ``results.csv``: one row per evaluation episode (plus one per skipped or failed entry),
  every task metric as a ``metric:<name>`` column.
- ``leaderboard.md``: the tables of :mod:`vilc_tasks.bench.tables` (scores against a fixed
  reference per task, Student-t intervals over seeds: :mod:`vilc_tasks.bench.summary`), and those the
  profile's :class:`~vilc_tasks.bench.profiles.ReportExtras` add.
- ``plots/``: stiffness profiles and learning curves (:mod:`vilc_tasks.bench.plots`).
- :func:`write_group_report`: every member profile's report in its folder and a combined
  ``README.md`` beside them, usable while members are still running.
- :func:`update_readme`: a group's headline (:mod:`vilc_tasks.bench.headline`) in a project
  README, between two markers.

Reports read the results through :mod:`vilc_tasks.bench.records` only: they rebuild from any
results file, with or without the code that ran it.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from vilc_tasks.bench.aggregate import PROFILE_PLOT, PROFILE_PLOT_FILE, plot_performance_profiles
from vilc_tasks.bench.headline import headline_table, member_counts
from vilc_tasks.bench.plots import (  # noqa: F401  (re-exported)
    learning_curves,
    plot_learning_curves,
    plot_task_traces,
    plot_traces,
    sample_curves,
)
from vilc_tasks.bench.profiles import GROUPS, PROFILES, Profile, ReportExtras
from vilc_tasks.bench.records import (  # noqa: F401  (latest_records: re-exported)
    DONE_STATUSES,
    RERUNS_FILE,
    RESULTS_FILE,
    current_records,
    entry_key,
    latest_records,
    pending_keys,
    planned_keys,
    read_records,
)
from vilc_tasks.bench.statistics import Estimate, bootstrap_ci, geometric_mean_ci, samples_to_match  # noqa: F401
from vilc_tasks.bench.summary import (  # noqa: F401  (re-exported)
    AgentSummary,
    overall_scores,
    reference_agent,
    summarise,
    task_label,
    training_curve,
)
from vilc_tasks.bench.tables import (  # noqa: F401  (re-exported)
    COST_RATIO_INTERVAL,
    headroom_table,
    leaderboard_markdown,
    leaderboard_sections,
    overall_table,
    rerun_lines,
    summary_tables,
)

CSV_FILE = "results.csv"
MARKDOWN_FILE = "leaderboard.md"
GROUP_FILE = "README.md"
PLOT_DIR = "plots"


# -- CSV ----------------------------------------------------------------------------
_CSV_BASE = ["status", "agent", "task", "seed", "episode", "reset_seed", "return", "mean_cost", "length",
             "samples", "budget", "train_time_s", "eval_time_s", "wall_time_s", "note"]


def episode_rows(records: Iterable[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Flat rows: one per evaluation episode of "ok" records, one per other record."""
    rows = []
    for rec in latest_records(records):
        common = {k: rec.get(k, "") for k in ("status", "agent", "task", "seed", "samples", "budget",
                                               "train_time_s", "eval_time_s", "wall_time_s")}
        if rec["status"] != "ok":
            rows.append({**common, "note": rec.get("reason") or rec.get("error", "")})
            continue
        for i, ep in enumerate(rec["episodes"]):
            row = {**common, "episode": i, "reset_seed": ep["reset_seed"], "return": ep["return"],
                   "mean_cost": ep["mean_cost"], "length": ep["length"],
                   "note": "capped at max_episode_steps" if ep.get("capped") else ""}
            row.update({f"metric:{k}": v for k, v in ep["metrics"].items()})
            rows.append(row)
    rows.sort(key=lambda r: (r["task"], r["agent"], r["seed"], r.get("episode", -1)))
    return rows


def write_csv(records: Iterable[Mapping[str, Any]], path: Path) -> Path:
    """Write :func:`episode_rows` to ``path``."""
    rows = episode_rows(records)
    metric_cols = sorted({k for r in rows for k in r if k.startswith("metric:")})
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=_CSV_BASE + metric_cols, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return Path(path)


# -- everything ---------------------------------------------------------------------
@dataclass
class Report:
    """Files written by :func:`write_report` and the Markdown text."""

    csv_path: Path
    markdown_path: Path
    plot_paths: Dict[str, Path]
    markdown: str


def pending_entries(profile: Profile, records: Iterable[Mapping[str, Any]]) -> List[Tuple[str, str, int]]:
    """The (agent, task, seed) entries of ``profile`` (task names resolved to their ids, as the
    records hold them) with no done record in ``records``."""
    return pending_keys(profile, records)


def _extras(profile: Optional[Profile]) -> Optional[ReportExtras]:
    return profile.report if profile is not None else None


def write_report(out_dir: Path, *, title: Optional[str] = None, plots: bool = True,
                 profile: Optional[Profile] = None) -> Report:
    """Write CSV, Markdown leaderboard and plots for ``out_dir/results.jsonl``; with the
    ``profile`` that fills it, the leaderboard lists the entries still to run.

    Raises:
        FileNotFoundError: if the results file does not exist.
    """
    out_dir = Path(out_dir)
    results = out_dir / RESULTS_FILE
    if not results.exists():
        raise FileNotFoundError(f"no results at {results}: run the benchmark first")
    records = current_records(read_records(results), profile)
    extras = _extras(profile)
    references = extras.plot_references if extras is not None else None
    plot_paths = plot_traces(records, out_dir / PLOT_DIR) if plots else {}
    curve_paths = (plot_learning_curves(records, out_dir / PLOT_DIR,
                                        references(summarise(records)) if references is not None else None)
                   if plots else {})
    if plots:
        (out_dir / PLOT_DIR).mkdir(parents=True, exist_ok=True)
        profiles = plot_performance_profiles(summarise(records), str(out_dir / PLOT_DIR / PROFILE_PLOT_FILE))
        if profiles is not None:
            plot_paths[PROFILE_PLOT] = Path(profiles)
    markdown = leaderboard_markdown(
        records,
        title=title or f"vilc-bench leaderboard: {out_dir.name}",
        plots={task: p.relative_to(out_dir).as_posix() for task, p in plot_paths.items()},
        learning_plots={task: p.relative_to(out_dir).as_posix() for task, p in curve_paths.items()},
        pending=pending_entries(profile, records) if profile is not None else (),
        extras=extras,
    )
    markdown += "\n" + "\n".join(rerun_lines(read_records(out_dir / RERUNS_FILE), records))
    plot_paths.update({f"learning:{task}": p for task, p in curve_paths.items()})
    md_path = out_dir / MARKDOWN_FILE
    md_path.write_text(markdown, encoding="utf-8")
    return Report(write_csv(records, out_dir / CSV_FILE), md_path, plot_paths, markdown)


def _member_profile(member: Union[str, Profile]) -> Tuple[str, Optional[Profile]]:
    if isinstance(member, Profile):
        return member.name, member
    return str(member), PROFILES.get(str(member))


def _group_records(top_dir: Path, members: Sequence[Union[str, Profile]]) -> List[Dict[str, Any]]:
    """Every current record (:func:`~vilc_tasks.bench.records.current_records`) of the group's
    members' results files (those that exist)."""
    out: List[Dict[str, Any]] = []
    for member in members:
        name, profile = _member_profile(member)
        path = Path(top_dir) / name / RESULTS_FILE
        if path.exists():
            out += current_records(read_records(path), profile)
    return out


def write_group_report(top_dir: Path, members: Sequence[Union[str, Profile]], title: str, *,
                       plots: bool = True) -> Path:
    """Write each member's report into ``top_dir/<member>/`` and a combined ``top_dir/README.md``
    with one section per member (its tables, links to its leaderboard and plots); returns the
    README's path.

    ``members`` are profile names or :class:`Profile` objects (the profiles as run, so that
    entries not recorded yet are listed as pending). A member with no results yet, or whose
    report cannot be built, gets a section saying so: the README can be rebuilt at any time
    while a group runs.
    """
    top_dir = Path(top_dir)
    top_dir.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    names = [_member_profile(m)[0] for m in members]
    lines = [f"# {title}", "", f"Built {stamp} from {len(names)} profile folders: "
             + ", ".join(f"[{n}](#{n.lower()})" for n in names) + ".", "",
             "Per profile: return, mean over seeds [95% t-interval]; cost / ref: mean episode cost "
             f"over the task's reference's (1 = as good as the reference, < 1 better); {COST_RATIO_INTERVAL}.", ""]
    for member in members:
        name, profile = _member_profile(member)
        folder = top_dir / name
        lines += [f"## {name}", ""]
        if profile is not None and profile.description:
            lines += [profile.description + ".", ""]
        results = folder / RESULTS_FILE
        if not results.exists():
            planned = f" ({len(planned_keys(profile))} entries planned)" if profile is not None else ""
            lines += [f"Pending: no results yet in `{name}/{RESULTS_FILE}`{planned}.", ""]
            continue
        try:
            report = write_report(folder, title=f"vilc-bench leaderboard: {name}", plots=plots, profile=profile)
            records = current_records(read_records(results), profile)
            rel = {key: p.relative_to(top_dir).as_posix() for key, p in report.plot_paths.items()}
            lines += [f"Full leaderboard: [{name}/{MARKDOWN_FILE}]({name}/{MARKDOWN_FILE}); every episode: "
                      f"[{name}/{CSV_FILE}]({name}/{CSV_FILE}).", ""]
            lines += leaderboard_sections(
                records, heading_level=3,
                plots={k: v for k, v in rel.items() if not k.startswith("learning:")},
                learning_plots={k.split(":", 1)[1]: v for k, v in rel.items() if k.startswith("learning:")},
                pending=pending_entries(profile, records) if profile is not None else (), extras=_extras(profile))
        except Exception as exc:  # one broken member must not hide the others
            lines += [f"Report failed: {type(exc).__name__}: {exc}", ""]
    lines += _group_sections(top_dir, members)
    path = top_dir / GROUP_FILE
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _group_sections(top_dir: Path, members: Sequence[Union[str, Profile]]) -> List[str]:
    """What the members' :class:`~vilc_tasks.bench.profiles.ReportExtras` add to a group (each
    once), from every current record of the group."""
    sections: List[Any] = []
    for member in members:
        extras = _extras(_member_profile(member)[1])
        sections += [s for s in (extras.group_sections if extras is not None else ()) if s not in sections]
    if not sections:
        return []
    records = _group_records(top_dir, members)
    return [line for section in sections for line in section(records)]


README_START, README_END = "<!-- results:start -->", "<!-- results:end -->"
#: the documentation pages a README block links, where ``docs/`` sits beside the README
DOCS_PAGES = (("leaderboard.md", "the reference leaderboard"), ("headroom.md", "headroom"))


def update_readme(readme: Path, top_dir: Path, members: Sequence[Union[str, Profile]], *, link: str) -> Path:
    """Rewrite the block between ``README_START`` and ``README_END`` in ``readme`` with the
    group's headline, from its results under ``top_dir``: how many of each member's entries are
    recorded, then one table (:func:`~vilc_tasks.bench.headline.headline_table`) with, per member
    and task, the task's headroom and each learner's headroom score (or its cost over the
    reference where the task has no oracle), and a link (``link``: the group README's path as
    the readme sees it) to the full leaderboard, where everything else is; and to the
    documentation's leaderboard and headroom pages where ``docs/`` sits beside ``readme``.

    Raises:
        ValueError: if ``readme`` lacks the two markers (nothing is written).
    """
    readme, top_dir = Path(readme), Path(top_dir)
    text = readme.read_text(encoding="utf-8")
    if README_START not in text or README_END not in text:
        raise ValueError(f"{readme} has no {README_START} ... {README_END} block to fill")
    names = [_member_profile(m)[0] for m in members]
    group = next((g for g in GROUPS if tuple(GROUPS[g]) == tuple(names)), "<group>")
    counts, rows = [], []
    for member in members:
        name, profile = _member_profile(member)
        results = top_dir / name / RESULTS_FILE
        records = current_records(read_records(results), profile) if results.exists() else []
        planned = len(planned_keys(profile)) if profile is not None else None
        counts.append((name, len({entry_key(r) for r in records if r["status"] in DONE_STATUSES}), planned))
        if records:
            rows.append((name, summarise(records), profile, records))
    lines = [README_START, "",
             f"Generated by `vilc-bench --profile {group} --report-only --readme {readme.name}` from the results "
             f"files under [{link}]({link}), the full leaderboard; every figure traces to a recorded entry "
             f"there. Intervals are 95% Student-t intervals over seeds. {member_counts(counts)}", ""]
    lines += headline_table(rows)
    docs = [f"[{title}](docs/{page})" for page, title in DOCS_PAGES if (readme.parent / "docs" / page).exists()]
    lines += [f"Everything else (cost ratios and the per-task tables, transfer and fine-tuning, force tracking, "
              f"which thesis claims hold): [the full leaderboard]({link})"
              + (f"; in the documentation: {', '.join(docs)}." if docs else "."), "", README_END]
    head, rest = text.split(README_START, 1)
    readme.write_text(head + "\n".join(lines) + rest.split(README_END, 1)[1], encoding="utf-8")
    return readme
