"""Draw a plan like the report's Fig. 9/10: the C-space, the gates with their numbers and
directions, the driven path in red with blue arrows along it, and the waypoints by kind.

Uses matplotlib's object API on an Agg canvas (no pyplot, no global figure state), so plots can
be drawn from any thread.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from balancebot.geometry.plot import DPI, FIGSIZE, plot_path, plot_scenario
from balancebot.interface.plan import Plan
from balancebot.scenario.model import Scenario

ARROW_SPACING_M = 0.4
"""Metres of straight path per driving-direction arrow."""

MIN_ARROW_SEGMENT_M = 0.15
"""Segments shorter than this (metres; the short chords round a post) get no arrow."""

_PATH = "#d62728"
_DRIVE = "#1f77b4"


def plan_figure(scenario: Scenario, plan: Plan, *, title: str | None = None) -> Figure:
    """A figure of the plan over the scenario, every gate drawn open (the C-space of the posts).

    The scenario layer (:func:`balancebot.geometry.plot.plot_scenario`) draws the arena, C-space,
    posts, gate numbers and directions, enter and exit points, start and goal; this adds the
    path, arrows along it and the turn waypoints.
    """
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    if title is None:
        title = (
            f"{plan.planner} on {plan.scenario}: {plan.length_m:.2f} m, "
            f"{len(plan.waypoints)} waypoints, {plan.planning_time_s * 1e3:.0f} ms"
        )
    plot_scenario(scenario, ax=ax, closed_gates=(), title=title)
    points = [(w.x, w.y) for w in plan.waypoints]
    _direction_arrows(ax, points)
    turns = [(w.x, w.y) for w in plan.waypoints if w.kind == "turn"]
    if turns:
        xs, ys = zip(*turns, strict=True)
        ax.plot(xs, ys, "o", color=_PATH, markersize=3, zorder=7, label="turn waypoint")
    ax.plot(
        [],
        [],
        marker=r"$\rightarrow$",
        linestyle="",
        color=_DRIVE,
        markersize=10,
        label="driving direction",
    )
    # Drawn last: it refreshes the legend with every entry above.
    plot_path(ax, points, color=_PATH, linewidth=1.3, marker="", label="planned path")
    return fig


def _direction_arrows(ax, points: list[tuple[float, float]]) -> None:
    """Arrows pointing the way driven, evenly along each segment of at least
    :data:`MIN_ARROW_SEGMENT_M`. Placed per segment, a line driven again on a later lap gets its
    arrows in the same places, and each is drawn once."""
    drawn: set[tuple[float, float, float, float]] = set()
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        seg = math.hypot(x1 - x0, y1 - y0)
        if seg < MIN_ARROW_SEGMENT_M:
            continue
        ux, uy = (x1 - x0) / seg, (y1 - y0) / seg
        count = max(1, int(seg / ARROW_SPACING_M))
        for k in range(count):
            t = (k + 0.5) / count
            x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
            key = (round(x, 6), round(y, 6), round(ux, 3), round(uy, 3))
            if key in drawn:
                continue
            drawn.add(key)
            ax.annotate(
                "",
                xy=(x + 0.03 * ux, y + 0.03 * uy),
                xytext=(x - 0.03 * ux, y - 0.03 * uy),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": _DRIVE,
                    "lw": 1.3,
                    "mutation_scale": 11,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
                zorder=7,
            )


def save_plan_plot(
    scenario: Scenario, plan: Plan, out: Path | str, *, title: str | None = None
) -> None:
    """Draw the plan and write it to ``out`` (format from the suffix, e.g. ``.png``)."""
    fig = plan_figure(scenario, plan, title=title)
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
