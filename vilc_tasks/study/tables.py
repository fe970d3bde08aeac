"""The study's own leaderboard tables: force tracking beside the thesis's ch. 9 figures, and
transfer and fine-tuning beside its Table 11.2 (the samples a fine-tuning needs to reach
MPVIC's evaluated return), with the reference returns of the learning-curve plots
(:func:`match_targets`). :data:`~vilc_tasks.study.report.REPORT` adds them to the study's reports.
"""
from __future__ import annotations

import math
from typing import Dict, List, Mapping, Sequence

from vilc_tasks.bench.statistics import Estimate, curve_samples_to_match
from vilc_tasks.bench.summary import SETTLED, AgentSummary, task_label
from vilc_tasks.bench.tables import fmt_estimate, fmt_number, fmt_ratio, fmt_ratio_estimate, markdown_table
from vilc_tasks.study.figures import TABLE_11_2_UNIT, thesis_figure

#: columns of the force-tracking table (thesis ch. 9), for tasks reporting ``force_mse``
FORCE_TRACKING_METRICS = ("force_mse", "force_mse_phase1", "force_mse_phase2", "time_to_steady_state_s", SETTLED,
                          "overshoot_n", "steady_state_variance", "motion_rmse_m")
#: metrics of the force-tracking table printed beside the thesis's figure
_THESIS_METRICS = ("force_mse", "time_to_steady_state_s")
#: the agent whose evaluated return a fine-tuning has to reach (thesis Table 11.2)
MATCH_TARGET = "mpvic"


def _thesis_cell(quantity: str, task: str, agent: str, scale: float = 1.0) -> str:
    fig = thesis_figure(quantity, task, agent)
    return "" if fig is None else fmt_number(fig.value / scale)


def force_tracking_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Force MSE (N^2), time to steady state (s), overshoot (N), ... of every agent on every
    force-tracking task, next to the thesis's figures; empty if there is no such task."""
    header, body = ["Task", "Agent"], []
    for m in FORCE_TRACKING_METRICS:
        header += [m, f"{m} (thesis)"] if m in _THESIS_METRICS else [m]
    for task, rows in tables.items():
        for s in rows:
            if s.status != "ok" or "force_mse" not in s.metrics:
                continue
            row = [task_label(task), s.agent]
            for m in FORCE_TRACKING_METRICS:
                row.append(fmt_estimate(s.metrics[m]) if m in s.metrics else "")
                if m in _THESIS_METRICS:
                    row.append(_thesis_cell(m, task, s.agent))
            body.append(row)
    if not body:
        return []
    return (["## Force tracking", "", "Contact force error against f_d (thesis ch. 9): MSE in N^2 over the "
             "episode and per phase, time to steady state (s, within 0.3 N to the end; an episode that never "
             "settles counts at its end, 5 s on SweepForceTracking, so the figure is then a lower bound), settled "
             "(share of the episodes that settle), overshoot (N), "
             "steady-state variance (N^2), motion RMS error (m); 'thesis': the figure ch. 9 prints for the "
             "same controller and gains (hand-set = adaptive; its PILCO policy chooses the gains from the state "
             "at every step, as pilco-feedback does, and stands beside pilco's held gains too).", ""]
            + markdown_table(header, body) + [""])


def _curve_targets(s: AgentSummary, matched: AgentSummary) -> List[float]:
    """The return each of ``s``'s curves is read against: ``matched``'s mean return on the
    evaluation episodes that curve was evaluated on, or its mean return over all its episodes
    for a curve that records none (or none that ``matched`` has)."""
    seeds = s.curve_reset_seeds or ((),) * len(s.curves)
    targets = [matched.return_on(r) for r in seeds]
    return [t if math.isfinite(t) else matched.return_mean for t in targets]


def _extra_samples(s: AgentSummary, matched: AgentSummary) -> str:
    """Extra env steps (in units of the thesis's Table 11.2) ``s`` needs to reach ``matched``'s
    evaluated return: each seed's curve against ``matched``'s return on the episodes that curve
    was evaluated on (its mean return for a curve that records none)."""
    unit = TABLE_11_2_UNIT
    target = matched.return_mean
    if s.fine_tuned_from or (s.curves and not s.transferred):
        match = curve_samples_to_match(s.curves, _curve_targets(s, matched))
        if match is None:
            return "no curve"
        if match.reached == len(match.per_seed):
            return fmt_estimate(Estimate(*(v / unit for v in match.estimate[:3]), match.estimate.n))
        if match.reached == 0:
            return f"> budget ({fmt_number(match.budget / unit)})"
        return f"> {fmt_number(match.lower_bound / unit)} ({match.reached}/{len(match.per_seed)} seeds)"
    if s.transferred:
        # On the transfer source the agent's own learning counts; elsewhere it used none.
        spent = s.source_samples if s.trained_on == s.task else 0.0
        return fmt_number(spent / unit) if s.return_mean >= target else f"> {fmt_number(spent / unit)}"
    return ""


def match_targets(tables: Mapping[str, Sequence[AgentSummary]]) -> Dict[str, Dict[str, float]]:
    """Task -> {label: return} of :data:`MATCH_TARGET` on the tasks that have fine-tuning
    curves: its mean return on the evaluation episodes those curves were evaluated on (the
    return they are read against, averaged over the curves), for the learning-curve plots."""
    out: Dict[str, Dict[str, float]] = {}
    for task, rows in tables.items():
        ok = [s for s in rows if s.status == "ok"]
        matched = next((s for s in ok if s.agent == MATCH_TARGET), None)
        tuned = [s for s in ok if s.fine_tuned_from and s.curves]
        if matched is None or not tuned or not math.isfinite(matched.return_mean):
            continue
        targets = [t for s in tuned for t in _curve_targets(s, matched)]
        out[task] = {f"{MATCH_TARGET} (evaluated, the curves' episodes)": float(sum(targets) / len(targets))}
    return out


def _fails(s: AgentSummary) -> bool:
    """Whether an agent costs more than its task's reference on every seed's interval (the
    interval of its cost ratio lies above 1): a target it sets says little about transfer."""
    return s.cost_ratio.has_interval and s.cost_ratio.lo > 1.0


def transfer_table(tables: Mapping[str, Sequence[AgentSummary]]) -> List[str]:
    """Per task: each transferred agent's return (its transfer score) and each fine-tuning's
    extra samples to reach :data:`MATCH_TARGET`'s evaluated return, next to the thesis's
    Table 11.2; empty without transferred or fine-tuned agents."""
    body = []
    for task, rows in tables.items():
        ok = [s for s in rows if s.status == "ok"]
        shown = [s for s in ok if s.transferred or s.fine_tuned_from]
        if not shown:
            continue
        matched = next((s for s in ok if s.agent == MATCH_TARGET), None)
        for s in sorted(shown, key=lambda s: (bool(s.fine_tuned_from), s.agent)):
            how = (f"fine-tuned from {s.fine_tuned_from}" if s.fine_tuned_from
                   else "learnt here" if s.trained_on == task else f"from {task_label(s.trained_on)}")
            extra = _extra_samples(s, matched) if matched is not None and math.isfinite(matched.return_mean) else "-"
            if s.fine_tuned_from and matched is not None and _fails(matched):
                extra += (f" (target: {MATCH_TARGET} failing, {fmt_ratio(matched.cost_ratio.mean)} of the "
                          "reference's cost)")
            thesis = _thesis_cell("extra_samples", task, s.agent)
            if thesis and thesis != "0":  # the table's x1e5, and the x1e4 its prose implies
                thesis = f"{thesis} (x1e4 read: {_thesis_cell('extra_samples', task, s.agent, scale=10.0)})"
            body.append([task_label(task), s.agent, how, fmt_estimate(s.ret), fmt_ratio_estimate(s.cost_ratio),
                         extra, thesis])
    if not body:
        return []
    return (["## Transfer and fine-tuning", "",
             "Transferred agents learnt once per seed on the source task and act on every task with no retraining "
             "('learnt here' on the source itself): their return is the transfer score. A fine-tuning starts from "
             "a transferred agent and trains further on the task, evaluating as it goes. Extra samples: the env "
             f"steps (x{TABLE_11_2_UNIT:.0e}, the unit of thesis Table 11.2) until the agent's evaluated return "
             f"reaches {MATCH_TARGET}'s on the task: the first point of each seed's fine-tuning curve from which it "
             "stays at or above it (not its first crossing), "
             f"mean over seeds [95% CI], each seed's curve (evaluated on the first few evaluation episodes of that "
             f"seed) read against {MATCH_TARGET}'s return on those same episodes; '> budget' when no seed's does, "
             "'> N (k/n seeds)' when k of n do (N counts the others at their budget); "
             "for a transferred agent, the samples it "
             "learnt with on the source, or 0 elsewhere, when it matches with no more. Where the target is "
             f"{MATCH_TARGET} failing (its cost ratio's interval lies above 1), the cell says so: reaching it "
             "says little about transfer. Table 11.2 says x1e5, "
             "but its prose gives SAC 500 000 and PETS and MPVIC 100 000 samples on task a, a tenth of the "
             "table's task-a column (50 and 10): read as x1e4, its figures are a tenth of those; both "
             "readings are given.", ""]
            + markdown_table(["Task", "Agent", "Training", "Return", "Cost / ref",
                              f"Extra samples to {MATCH_TARGET} (x1e5)", "Thesis (x1e5)"], body) + [""])


__all__ = ["FORCE_TRACKING_METRICS", "MATCH_TARGET", "force_tracking_table", "match_targets", "transfer_table"]
