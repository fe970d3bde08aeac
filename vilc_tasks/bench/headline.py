"""The headline of a group of profiles: one table, a row per (profile, task), saying how much a
variable stiffness can win on the task and where each learner stands.

- **Headroom**: 1 - C_oracle / C_tuned (:func:`~vilc_tasks.bench.summary.task_headroom`), mean
  over seeds with its 95% interval; "no oracle yet" where the task has a tuned constant but no
  oracle record, and the task's own reference where it has neither (force tracking: the hand-set
  gains).
- **Learners**: each learning agent's headroom score, (C_tuned - C_agent) / (C_tuned - C_oracle)
  paired by seed (:func:`~vilc_tasks.bench.summary.headroom_scores`); where the task has no
  headroom, its cost over the task's reference. A learner the profile plans on the task with no
  record yet reads "pending".

The table is built from the records as every other table is (:func:`~vilc_tasks.bench.summary.summarise`
of the current records), never typed in: it is what ``vilc-bench --profile <group> --report-only
--readme README.md`` writes into a README (:func:`vilc_tasks.bench.report.update_readme`).
"""
from __future__ import annotations

import math
from typing import Any, List, Mapping, Optional, Sequence, Tuple

from vilc_tasks.bench.profiles import Profile
from vilc_tasks.bench.records import pending_keys, planned_keys
from vilc_tasks.bench.summary import MIN_HEADROOM, ORACLE, TUNED_REFERENCE, AgentSummary, task_headroom, task_label
from vilc_tasks.bench.tables import fmt_ratio_estimate, markdown_table

HEADLINE_HEADER = ("Profile", "Task", "Headroom [95% CI]",
                   "Learners: headroom score [95% CI], best first (else cost / reference)")


def _learner_names(profile: Optional[Profile]) -> Optional[Tuple[set, set]]:
    """The registered agents that learn and those that are privileged; None without a profile or
    where the registry cannot be read (the records alone decide then)."""
    if profile is None:
        return None
    try:
        from vilc_tasks.agents.registry import agents_where

        return set(agents_where("learns")), set(agents_where("privileged"))
    except (ImportError, KeyError, ValueError):
        return None


def is_learner(label: str, profile: Optional[Profile], summary: Optional[AgentSummary] = None) -> bool:
    """Whether ``label`` is a learner: neither of the score's two ends (``tuned``, the privileged
    ``oracle``) nor a baseline that spends no samples. Read off the registry through the profile
    (:meth:`~vilc_tasks.bench.profiles.Profile.agent_of`) where it can be, else off the records
    (``summary``: training samples, a transfer, a fine-tuning)."""
    if label in (TUNED_REFERENCE, ORACLE):
        return False
    names = _learner_names(profile)
    if names is not None and profile is not None:
        learns, privileged = names
        agent = profile.agent_of(label)
        if agent in learns or agent in privileged:
            return agent in learns and agent not in privileged
    if summary is None or summary.status != "ok":
        return False
    return summary.samples > 0 or summary.transferred or bool(summary.fine_tuned_from)


def _task_order(profile: Optional[Profile], tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    planned = list(dict.fromkeys(task for _, task, _ in planned_keys(profile))) if profile is not None else []
    return [t for t in planned if t in tables] + [t for t in tables if t not in planned]


def _learner_cells(task: str, rows: Sequence[AgentSummary], profile: Optional[Profile],
                   pending: Sequence[Tuple[str, str, int]], score: bool) -> str:
    ok = [s for s in rows if s.status == "ok" and s.agent != s.reference and is_learner(s.agent, profile, s)]
    if score:
        scored = [(s, s.headroom_score) for s in ok if s.headroom_scores]
        scored += [(s, s.cost_ratio) for s in ok if not s.headroom_scores]
    else:
        scored = [(s, s.cost_ratio) for s in ok]

    def key(item: Tuple[AgentSummary, Any]) -> Tuple[int, float]:
        s, e = item
        by_score = score and bool(s.headroom_scores)
        value = e.mean if math.isfinite(e.mean) else (-math.inf if by_score else math.inf)
        return (0 if by_score else 1, -value if by_score else value)

    cells = []
    for s, e in sorted(scored, key=key):
        cell = f"{s.agent} {fmt_ratio_estimate(e)}"
        if score and not s.headroom_scores:
            cell += f" (cost / {s.reference})"
        cells.append(cell)
    shown = {s.agent for s in rows}
    failed = [s.agent for s in rows if s.status == "error" and is_learner(s.agent, profile, s)]
    waiting = [a for a in dict.fromkeys(a for a, t, _ in pending if t == task)
               if a not in shown and is_learner(a, profile)]
    cells += [f"{a} failed" for a in failed] + [f"{a} pending" for a in waiting]
    return "; ".join(cells) if cells else "-"


def headline_rows(name: str, tables: Mapping[str, Sequence[AgentSummary]], profile: Optional[Profile] = None,
                  records: Sequence[Mapping[str, Any]] = ()) -> List[List[str]]:
    """The headline's rows of one profile (``name``), from its task summaries (``tables``:
    :func:`~vilc_tasks.bench.summary.summarise` of its current ``records``), tasks in the
    profile's order."""
    pending = pending_keys(profile, records) if profile is not None else []
    out = []
    for task in _task_order(profile, tables):
        rows = tables[task]
        room = task_headroom(rows)
        reference = next((s.reference for s in rows if s.reference), "")
        if room is not None:
            seeds = len(room.episodes)
            headroom = (f"{fmt_ratio_estimate(room.headroom)}, {seeds} seed{'s' if seeds != 1 else ''}"
                        + (f", under {MIN_HEADROOM:.0%}" if room.flat else ""))
            learners = _learner_cells(task, rows, profile, pending, score=True)
        else:
            if reference == TUNED_REFERENCE:
                headroom = "no oracle yet"
            else:
                headroom = f"none (reference: {reference})" if reference else "none (no reference yet)"
            learners = _learner_cells(task, rows, profile, pending, score=False)
            if learners != "-" and reference:
                learners = f"cost / {reference}: {learners}"
        out.append([name, task_label(task), headroom, learners])
    return out


def headline_table(members: Sequence[Tuple[str, Mapping[str, Sequence[AgentSummary]], Optional[Profile],
                                           Sequence[Mapping[str, Any]]]]) -> List[str]:
    """The headline table's Markdown lines with its legend, over ``members``: (profile name, task
    summaries, profile or None, current records) each; nothing where no member has a task."""
    body: List[List[str]] = []
    for name, tables, profile, records in members:
        body += headline_rows(name, tables, profile, records)
    if not body:
        return []
    legend = ("Headroom: 1 - C_oracle / C_tuned, mean over seeds, of the tuned constant's cost and the privileged "
              "oracle's (a schedule optimised per episode in hindsight) on the oracle's episodes: a lower bound of "
              f"what a variable stiffness can win on the task; under {MIN_HEADROOM:.0%} a task cannot tell "
              "learners apart. Learners: each one's headroom score (C_tuned - C_agent) / (C_tuned - C_oracle), "
              "paired by seed, mean over seeds: 0 = the tuned constant, 1 = the oracle, < 0 worse than the "
              "constant. Where a task has no oracle, the learners' mean episode cost over the task's reference "
              "(< 1 better; on force tracking the reference is the hand-set gains of the adaptive law).")
    return [legend, ""] + markdown_table(HEADLINE_HEADER, body) + [""]


def member_counts(members: Sequence[Tuple[str, int, Optional[int]]]) -> str:
    """One line from (profile name, entries recorded, entries planned or None where the profile
    is not known) triples, e.g. ``Entries recorded: a 3 of 4, b 0 of 8.``"""
    return "Entries recorded: " + ", ".join(
        f"{n} {done}" + (f" of {planned}" if planned is not None else "") for n, done, planned in members) + "."


__all__ = ["HEADLINE_HEADER", "headline_rows", "headline_table", "is_learner", "member_counts"]
