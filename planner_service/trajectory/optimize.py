"""The fastest of a few smoothing strengths, and of the route driven with stops.

Smoothing trades length for speed: a larger turn radius ``r*`` lets the robot carry more speed
through a turn but lengthens the path, and what pays depends on the course (the research note
found wider hairpins slower on a stadium). So the route is smoothed at each of a few strengths,
each result is timed under the limits, and the fastest is kept; the route itself, driven with
stops as RTR drives it, is a candidate too, so the result is never slower than the length
objective's plan (docs/interface.md, "Timed trajectories": "keeping whichever is faster").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from balancebot.interface.trajectory import Trajectory
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.obstacles import Obstacles
from balancebot.planner_service.trajectory.smoothing import (
    Crossing,
    SmoothingOptions,
    SmoothResult,
    smooth_route,
)
from balancebot.planner_service.trajectory.stops import time_polyline_with_stops
from balancebot.planner_service.trajectory.timing import DEFAULT_DT_S, time_path

TURN_RADII_M: tuple[float, ...] = (0.15, 0.3, 0.5, 0.8)
"""Default smoothing strengths tried, m."""
STOPS = "stops"


@dataclass(frozen=True, eq=False)
class Fastest:
    """The fastest candidate and every candidate's duration."""

    trajectory: Trajectory
    choice: str
    """``"r*=<radius>"`` for a smoothed path, or ``"stops"`` for the route driven by RTR."""
    smooth: SmoothResult | None
    """The chosen smoothing (None for ``stops``): its path, anchors and clearance."""
    durations: dict[str, float]
    """Duration of each candidate, s (``inf`` where the smoothing failed)."""
    failures: dict[str, str]
    """Why each failed candidate failed."""


def fastest(
    route: np.ndarray,
    obstacles: Obstacles | Sequence[Obstacles],
    clearance_m: float,
    limits: DriveLimits,
    start_heading: float,
    end_heading: float | None = None,
    radii: Sequence[float] = TURN_RADII_M,
    dt_s: float = DEFAULT_DT_S,
    options: SmoothingOptions | None = None,
    **smooth_kwargs,
) -> Fastest:
    """Smooth ``route`` at each of ``radii`` (``SmoothingOptions.turn_radius_m``), time each,
    and return the fastest, the route with stops included. ``smooth_kwargs`` go to
    ``smoothing.smooth_route`` (``segment_sets``, ``crossings``, ``fixed``, ``closed``).
    """
    options = options if options is not None else SmoothingOptions()
    stops = time_polyline_with_stops(route, limits, start_heading, end_heading, dt_s)
    best: tuple[Trajectory, str, SmoothResult | None] = (stops, STOPS, None)
    durations, failures = {STOPS: stops.duration_s}, {}
    for radius in radii:
        name = f"r*={radius:g}"
        smooth = smooth_route(
            route,
            obstacles,
            clearance_m,
            options=replace(options, turn_radius_m=radius),
            **smooth_kwargs,
        )
        if not smooth.ok:
            durations[name], failures[name] = float("inf"), smooth.message
            continue
        timed = time_path(smooth.xy, limits, start_heading, end_heading, dt_s)
        durations[name] = timed.duration_s
        if timed.duration_s < best[0].duration_s:
            best = (timed, name, smooth)
    return Fastest(best[0], best[1], best[2], durations, failures)


def crossing_points(smooth: SmoothResult, crossings: Sequence[Crossing]) -> list[np.ndarray]:
    """Where the smoothed path crosses each gate (its crossing vertices' final places), m."""
    return [smooth.xy[smooth.anchors[c.vertex]] for c in crossings]
