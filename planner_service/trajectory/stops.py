"""A polyline timed as Rotate-Translate-Rotate drives it: stop, turn in place, go straight.

This is the timing of the length objective's plan (the shortest path's polyline) under the same
limits as a timed trajectory, so the two objectives' durations compare like for like. Each
straight segment has a trapezoidal (or, when short, triangular) speed profile from rest to rest
under the rim speed, acceleration and braking bounds; each corner is a rotation in place under
the yaw-rate and wheel-acceleration bounds.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from balancebot.interface.trajectory import Trajectory
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.path import drop_repeats
from balancebot.planner_service.trajectory.pieces import Piece, Straight, sample_pieces
from balancebot.planner_service.trajectory.timing import DEFAULT_DT_S, turn_to

MIN_TURN_RAD = 1e-6
"""Corners that turn less than this are driven straight through (no stop), rad."""


def stop_pieces(
    points: np.ndarray,
    limits: DriveLimits,
    start_heading: float,
    end_heading: float | None = None,
) -> list[Piece]:
    """The rotations and straight drives of RTR along ``points`` (N x 2, m)."""
    pts = drop_repeats(points)
    pieces: list[Piece] = []
    heading = start_heading
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        bearing = math.atan2(y1 - y0, x1 - x0)
        turn = turn_to(x0, y0, heading, bearing, limits)
        if abs(turn.angle) > MIN_TURN_RAD:
            pieces.append(turn)
        heading = turn.theta0 + turn.angle
        pieces.append(Straight(x0, y0, heading, math.hypot(x1 - x0, y1 - y0), limits))
    if end_heading is not None:
        x, y = pts[-1]
        pieces.append(turn_to(x, y, heading, end_heading, limits))
    if not pieces:
        x, y = pts[-1]
        pieces.append(turn_to(x, y, start_heading, start_heading, limits))
    return pieces


def time_polyline_with_stops(
    points: np.ndarray,
    limits: DriveLimits,
    start_heading: float,
    end_heading: float | None = None,
    dt_s: float = DEFAULT_DT_S,
) -> Trajectory:
    """The RTR trajectory along the polyline ``points`` from ``start_heading`` (rad).

    Every vertex is a stop (with a rotation in place when the direction changes); a final
    rotation to ``end_heading`` is added when one is given.
    """
    return sample_pieces(stop_pieces(points, limits, start_heading, end_heading), dt_s, limits)


def duration_with_stops(
    points: np.ndarray, limits: DriveLimits, start_heading: float, end_heading: float | None = None
) -> float:
    """The unsampled duration of :func:`time_polyline_with_stops`, s."""
    return sum(p.duration for p in stop_pieces(points, limits, start_heading, end_heading))
