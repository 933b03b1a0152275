"""The per-scenario racing table of ``bench planners --optimal``: the floor, the optimal
reference, the planned and the driven time, and the driven least clearance (issue 26)."""

from __future__ import annotations

from collections.abc import Sequence

from balancebot.evaluation.bench.report import _median
from balancebot.evaluation.bench.runs import RunRecord

RACING_HEADERS = (
    ("scenario", "scenario"),
    ("floor_time_s", "floor s"),
    ("optimal_time_s", "optimal s"),
    ("time_planned_time_s", "planned s"),
    ("driven_time_s", "driven s"),
    ("driven_min_clearance_m", "least clearance m"),
    ("time_ratio", "planned/optimal"),
)
"""The per-scenario racing table of one planner (medians over its solved runs)."""


def rows(records: Sequence[RunRecord], planner: str) -> list[dict]:
    """Per scenario, in first-seen order: ``planner``'s medians of :data:`RACING_HEADERS`."""
    names = list(dict.fromkeys(r.scenario for r in records))
    found = []
    for name in names:
        mine = [r for r in records if r.scenario == name and r.planner == planner and r.solved]
        row: dict = {"scenario": name}
        for key, _ in RACING_HEADERS[1:]:
            row[key] = _median([getattr(r, key) for r in mine])
        found.append(row)
    return found


def table(racing_rows: Sequence[dict], planner: str):
    """The racing rows as a rich Table."""
    from rich.table import Table

    out = Table(title=f"minimum-time racing, {planner}: floor, optimal reference, planned, driven")
    for i, (_, heading) in enumerate(RACING_HEADERS):
        out.add_column(heading, justify="left" if i == 0 else "right", no_wrap=i == 0)
    for row in racing_rows:
        cells = [row["scenario"]]
        for key, _ in RACING_HEADERS[1:]:
            value = row[key]
            text = "-" if value is None else f"{value:.3f}" if "ratio" in key else f"{value:.3g}"
            cells.append(text)
        out.add_row(*cells)
    return out
