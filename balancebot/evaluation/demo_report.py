"""What ``balancebot demo`` leaves behind: the figures, the summary object and its table.

- ``plan.png``: the plan over the scenario (the report's Fig. 10 style, from ``plan_plot``);
- ``trajectory.png``: the planned path, the odometry path and the true path over the posts,
  like the report's Fig. 8 (odometry against Optitrack) and Fig. 10, read back from the MCAP
  telemetry log the controller wrote;
- ``speed.png``: the true path coloured by speed, and speed against time, planned and driven
  (a race engineer's lap chart);
- ``summary.json`` and a table: laps, time per lap, planned and driven length, minimum
  clearance, max |pitch|, odometry drift, and the pose the controller steered by (fused with
  motion capture with `--mocap`) with its error.
"""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from rich.table import Table

from balancebot.controller.node.telemetry_log import read_telemetry
from balancebot.geometry.plot import FIGSIZE, plot_path, plot_scenario
from balancebot.interface.plan_check import decode_plan
from balancebot.planner_service.mission.plot import save_plan_plot
from balancebot.scenario.model import Scenario

SUMMARY_KEYS = (
    "laps_completed",
    "fell",
    "contact",
    "objective",
    "tracker",
    "lap_times_s",
    "duration_s",
    "mission_time_s",
    "planned_time_s",
    "planned_length_m",
    "driven_length_m",
    "min_clearance_m",
    "max_abs_pitch",
    "odometry_drift_m",
    "realtime_factor",
    "pose_source",
    "mean_diff",
    "mean_diff_odometry",
    "final_pose_error_m",
    "max_pose_error_m",
    "mocap",
    "battery",
    "effort",
    "events",
    "gates_passed",
    "replan",
)
"""What the demo's summary takes from the controller's."""


def write_plan_png(scenario: Scenario, plan: dict, out: Path) -> None:
    save_plan_plot(scenario, decode_plan(plan)[0], out)


def write_trajectory_png(scenario: Scenario, plan: dict | None, log: Path, out: Path) -> int:
    """Planned, odometry and true paths from the telemetry log; returns the messages read."""
    from matplotlib.figure import Figure

    messages = [m for m in read_telemetry(log) if m.get("state") != "waiting_for_plan"]
    fig = Figure(figsize=FIGSIZE, layout="constrained")
    ax = fig.add_subplot()
    laps = "lap" if scenario.laps == 1 else "laps"
    plot_scenario(
        scenario,
        ax=ax,
        closed_gates=(),
        title=f"{scenario.name}, {scenario.laps} {laps}: planned, odometry and true paths",
    )
    if plan is not None:
        points = [(w["x"], w["y"]) for w in plan["waypoints"]]
        plot_path(ax, points, color="#7f7f7f", linestyle=":", marker="", label="planned")
    odometry = [(m["pose_odom"]["x"], m["pose_odom"]["y"]) for m in messages]
    truth = [(m["pose_true"]["x"], m["pose_true"]["y"]) for m in messages if m["pose_true"]]
    if truth:
        plot_path(ax, truth, color="#ff7f0e", linewidth=1.6, marker="", label="true (simulator)")
    if odometry:  # dashed on top: where the two agree, both stay visible
        plot_path(
            ax,
            odometry,
            color="#1f77b4",
            linewidth=1.0,
            linestyle="--",
            marker="",
            label="odometry",
        )
    if any(m.get("pose_source") == "fused" for m in messages):
        fused = [(m["pose"]["x"], m["pose"]["y"]) for m in messages]
        style = {"color": "#2ca02c", "linewidth": 1.0, "linestyle": "-.", "marker": ""}
        plot_path(ax, fused, label="fused (steered by)", **style)
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=150, bbox_inches="tight")  # the legend sits outside the axes
    return len(messages)


def write_speed_png(scenario: Scenario, plan: dict | None, log: Path, out: Path) -> None:
    """The true path coloured by speed, and speed against time, planned and driven."""
    import numpy as np

    from balancebot.geometry.speed_plot import save_speed_plot

    messages = [
        m for m in read_telemetry(log) if m.get("pose_true") and m.get("state") == "driving"
    ]
    driven = np.array(
        [(m["t"], m["pose_true"]["x"], m["pose_true"]["y"], m["v"]) for m in messages]
    ).reshape(-1, 4)
    trajectory = None if plan is None else decode_plan(plan)[1]
    planned = None if trajectory is None else trajectory.rows()
    save_speed_plot(scenario, driven, planned, out, scenario.name)


def demo_summary(control: dict, *, laps: int, wall_time_s: float, rate: float, files: dict) -> dict:
    """summary.json: the controller's results that the demo reports, and whether it succeeded."""
    result = {key: control.get(key) for key in SUMMARY_KEYS}
    # The controller's own verdict (laps by plan and by the true path, at the goal, no fall,
    # no contact, no wrong-way pass), and the demo's laps on top of it.
    success = bool(control.get("ok")) and (control.get("laps_completed") or 0) >= laps
    return {
        "ok": success and not control.get("contact") and not control.get("wrong_way"),
        "scenario": control.get("scenario"),
        "laps_requested": laps,
        **result,
        "state": control.get("state"),
        "rate": rate,
        "wall_time_s": wall_time_s,
        "files": files,
    }


def _number(value, unit: str, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f} {unit}".strip()


def summary_table(summary: dict) -> Table:
    """The demo's results as a two-column table."""
    table = Table(title=f"balancebot demo: {summary['scenario']}", show_header=False)
    table.add_column("measure", style="bold")
    table.add_column("value", justify="right")
    laps = summary.get("lap_times_s") or []
    pitch = summary.get("max_abs_pitch")
    rows = [
        ("laps", f"{summary.get('laps_completed')} / {summary['laps_requested']}"),
        ("time per lap", ", ".join(f"{t:.1f} s" for t in laps) or "-"),
        ("mission time", _number(summary.get("mission_time_s"), "s", 1)),
        ("planned time", _number(summary.get("planned_time_s"), "s", 1)),
        ("planned length", _number(summary.get("planned_length_m"), "m", 2)),
        ("driven length", _number(summary.get("driven_length_m"), "m", 2)),
        ("minimum clearance", _number(summary.get("min_clearance_m"), "m")),
        (
            "max |pitch|",
            "-" if pitch is None else f"{pitch:.3f} rad ({math.degrees(pitch):.1f} deg)",
        ),
        ("odometry drift", _number(summary.get("odometry_drift_m"), "m")),
        ("pose steered by", str(summary.get("pose_source") or "-")),
        ("its final error", _number(summary.get("final_pose_error_m"), "m", 4)),
        ("fell", "yes" if summary.get("fell") else "no"),
        ("contact", "yes" if summary.get("contact") else "no"),
        ("wall time", _number(summary.get("wall_time_s"), "s", 1)),
    ]
    for name, value in rows:
        table.add_row(name, value)
    return table
