"""A race engineer's lap chart: the driven path coloured by speed over the arena, and speed
against time, planned and driven (``demo``'s ``speed.png``, ``task gates --plot-dir``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from balancebot.geometry.plot import plot_scenario
from balancebot.scenario.model import Scenario


def save_speed_plot(
    scenario: Scenario,
    driven: np.ndarray,
    planned: np.ndarray | None,
    out: Path,
    title: str,
) -> None:
    """``driven``: rows ``t, x, y, v`` (s, m, m, m/s) of the robot; ``planned``: the plan's
    trajectory rows ``t, x, y, theta, v, omega``, or None. Writes a PNG to ``out``."""
    fig = Figure(figsize=(13, 6), layout="constrained")
    top, chart = fig.subplots(1, 2, width_ratios=(1, 1.3))
    plot_scenario(scenario, ax=top, closed_gates=(), title=f"{title}: driven path by speed")
    v_max = max(float(np.max(np.abs(driven[:, 3]))) if len(driven) else 0.0, 0.1)
    if len(driven) > 1:
        segments = np.stack([driven[:-1, 1:3], driven[1:, 1:3]], axis=1)
        lines = LineCollection(segments, cmap="turbo", linewidths=2.0)
        lines.set_array(np.abs(driven[:-1, 3]))
        lines.set_clim(0.0, v_max)
        top.add_collection(lines)
        fig.colorbar(lines, ax=top, label="speed (m/s)", shrink=0.8)
    if planned is not None:
        chart.plot(planned[:, 0], planned[:, 4], color="#7f7f7f", label="planned")
    if len(driven):
        chart.plot(driven[:, 0] - driven[0, 0], driven[:, 3], color="#d62728", label="driven")
    chart.set_xlabel("time (s)")
    chart.set_ylabel("speed (m/s)")
    chart.set_title("speed against time")
    chart.grid(True, alpha=0.3)
    chart.legend()
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=110)
