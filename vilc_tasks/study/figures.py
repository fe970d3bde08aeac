"""The thesis's own figures, printed beside ours in the leaderboard's force-tracking and
transfer tables so that a reader compares a reproduction with its source at a glance.

Every figure is one :class:`ThesisFigure` of :data:`THESIS_FIGURES`, with the place it is
printed in the thesis. Agent labels are this leaderboard's (``adaptive`` = the hand-set
gains of ch. 9; ``sac-finetune`` = SAC learnt on task a and trained further on the task).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from vilc_tasks.bench.tasks import split_entry_task

#: ch. 9's two force-tracking tasks: the VIC force-tracking controller and HFMC
VIC_FORCE_TASK = "vilc/SweepForceTracking-v0"
HFMC_TASK = "vilc/SweepForceTracking-HFMC-v0"
#: ch. 11's tasks a, b, c (thesis Table 11.2 has no column for d = DrawerOpening)
CH11_LETTERS = {"vilc/CartesianCompliance-v0": "a", "vilc/FallingObject-v0": "b", "vilc/Push-v0": "c"}
#: unit of Table 11.2's sample counts, as printed there
TABLE_11_2_UNIT = 1e5


@dataclass(frozen=True)
class ThesisFigure:
    """One number printed in the thesis.

    Attributes:
        quantity: what it measures: a task metric's name (``force_mse``, N^2;
            ``time_to_steady_state_s``, s) or ``extra_samples`` (env steps beyond the
            transferred agent's to reach MPVIC's return, in units of :data:`TABLE_11_2_UNIT`).
        task: the gymnasium task id it belongs to.
        agent: our agent label for the thesis's method.
        value: the figure as printed.
        unit: its unit as printed.
        source: where the thesis prints it.
    """

    quantity: str
    task: str
    agent: str
    value: float
    unit: str
    source: str


def _table_11_2(agent: str, values: Tuple[float, float, float]) -> Tuple[ThesisFigure, ...]:
    tasks = tuple(CH11_LETTERS)
    # Task a is the transfer source: there the learner's row is its own training from scratch.
    labels = (agent, f"{agent}-finetune", f"{agent}-finetune") if agent != "mpvic" else (agent,) * 3
    return tuple(ThesisFigure("extra_samples", task, label, value, "1e5 samples", "Table 11.2")
                 for task, label, value in zip(tasks, labels, values))


def _ch9_pilco(task: str, controller: str, mse: float, settle: float) -> Tuple[ThesisFigure, ...]:
    # The thesis's PILCO policy is an RBF network of the contact state (gains chosen at every
    # step: our pilco-feedback); its figures stand beside the gains held per episode as well.
    return tuple(ThesisFigure(quantity, task, agent, value, unit, f"ch. 9, {controller}, PILCO gains (state feedback)")
                 for agent in ("pilco", "pilco-feedback")
                 for quantity, value, unit in (("force_mse", mse, "N^2"), ("time_to_steady_state_s", settle, "s")))


#: every figure of the thesis the leaderboard reproduces
THESIS_FIGURES: Tuple[ThesisFigure, ...] = (
    ThesisFigure("force_mse", VIC_FORCE_TASK, "adaptive", 0.26, "N^2", "ch. 9, VIC-force, hand-set gains"),
    ThesisFigure("force_mse", HFMC_TASK, "adaptive", 0.28, "N^2", "ch. 9, HFMC, hand-set gains"),
    # ch. 9.3: VIC-force reaches steady state in 1.5 s with the hand-set gains, 0.35 s with PILCO's;
    # HFMC in 0.32 s with PILCO's (no figure for its hand-set gains)
    ThesisFigure("time_to_steady_state_s", VIC_FORCE_TASK, "adaptive", 1.5, "s", "ch. 9, VIC-force, hand-set gains"),
    *_ch9_pilco(VIC_FORCE_TASK, "VIC-force", 0.18, 0.35),
    *_ch9_pilco(HFMC_TASK, "HFMC", 0.14, 0.32),
    *_table_11_2("sac", (50.0, 38.6, 27.95)),
    *_table_11_2("pets", (10.0, 3.2, 3.9)),
    *_table_11_2("mpvic", (10.0, 0.0, 0.0)),
)


def thesis_figure(quantity: str, task: str, agent: str) -> Optional[ThesisFigure]:
    """The thesis's figure of ``quantity`` for ``agent`` on ``task`` (an entry's task, any
    backend), or None when the thesis prints none."""
    task_id, _ = split_entry_task(task)
    return next((f for f in THESIS_FIGURES if (f.quantity, f.task, f.agent) == (quantity, task_id, agent)), None)
