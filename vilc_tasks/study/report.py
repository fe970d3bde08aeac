"""What the study adds to the reports of its profiles: the force-tracking and transfer tables
beside the thesis's figures, the learning curves' reference returns, and the claims of a group."""
from __future__ import annotations

from vilc_tasks.bench.profiles import ReportExtras
from vilc_tasks.study.claims import claims_table, verdict_notes
from vilc_tasks.study.tables import force_tracking_table, match_targets, transfer_table

#: the study's :class:`~vilc_tasks.bench.profiles.ReportExtras` (every study profile's ``report``)
REPORT = ReportExtras(sections=(force_tracking_table, transfer_table), plot_references=match_targets,
                      group_sections=(claims_table, verdict_notes))


__all__ = ["REPORT"]
