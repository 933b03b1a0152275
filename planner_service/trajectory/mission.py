"""A many-lap mission's trajectory, timed once and replied compactly (up to 1000 laps).

The mission's path is ``first`` (start to the lap's junction point), ``count`` copies of the
closed ``lap`` (junction to junction, tangent-continuous there), and ``last`` (junction to the
goal). The time-optimal speed along it is periodic in the middle laps: the forward pass from
the start and the backward pass into the goal each last less than a lap once the profile has
touched the speed caps, after which it no longer depends on where it started. So four copies
are timed; if the second and third agree (they do unless a lap is shorter than the robot's
speeding up), the third is the steady lap and ``count - 4`` more copies of it are inserted.

To make the repeated block whole samples, the whole profile is slowed uniformly by the factor
``k = m dt / T_lap`` (``m = ceil(T_lap / dt)``, so ``k < 1 + dt / T_lap``, 0.3 % for a 7 s
lap): slowing down keeps every limit and makes the lap exactly ``m`` samples, so every middle
lap's samples are the same. The result declares that block (``model.Repeat``) for
``Trajectory.to_wire``. With fewer than four laps the path is timed as a whole, no block.
"""

from __future__ import annotations

import math

import numpy as np

from balancebot.interface.trajectory import Repeat, Trajectory, from_rows, wrap
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.path import densify, joined, path_geometry
from balancebot.planner_service.trajectory.pieces import PathPiece, sample_pieces
from balancebot.planner_service.trajectory.timing import (
    DEFAULT_DT_S,
    HEADING_SMOOTHING_M,
    MAX_SPACING_M,
    SpeedCap,
    drive_pieces,
    path_piece,
    time_path,
)

TIMED_COPIES = 4
PERIODIC_TOL = 1e-9
"""m/s: node speeds of the second and third timed laps must agree this well."""


def _dense(xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, dtype=float)
    return densify(xy, MAX_SPACING_M) if len(xy) > 1 else xy


def time_mission(
    first: np.ndarray,
    lap: np.ndarray,
    count: int,
    last: np.ndarray,
    limits: DriveLimits,
    start_heading: float | None = None,
    end_heading: float | None = None,
    dt_s: float = DEFAULT_DT_S,
    method: str = "forward-backward",
    smoothing_m: float = HEADING_SMOOTHING_M,
    v_start: float = 0.0,
    cap: SpeedCap | None = None,
) -> Trajectory:
    """The fastest trajectory along ``first``, ``lap`` x ``count``, ``last``, from ``v_start``
    (m/s: a robot already moving, a replan) to rest.

    Paths are (N x 2) metres; ``lap`` must start and end at the junction, where ``first`` ends
    and ``last`` begins (either may be that single point). Headings, ``dt_s``, ``method``,
    ``smoothing_m`` and ``cap`` (a speed cap by place) are as for ``timing.time_path``. From
    four laps on the result carries a repeat block of one middle lap.
    """
    first, lap, last = _dense(first), _dense(lap), _dense(last)
    if len(lap) < 2 or np.hypot(*(lap[0] - lap[-1])) > 1e-6:
        raise ValueError("the lap must be a closed path of at least two points")
    if count < TIMED_COPIES:
        xy = joined(first, *[lap] * count, last)
        return time_path(
            xy, limits, start_heading, end_heading, dt_s, method, smoothing_m, v_start, cap
        )
    geometry = path_geometry(joined(first, *[lap] * TIMED_COPIES, last), smoothing_m)
    drive = path_piece(geometry, limits, v_start, method=method, cap=cap)
    # Node index where each timed copy of the lap starts (and where the fourth ends).
    bounds = [len(first) - 1 + j * (len(lap) - 1) for j in range(TIMED_COPIES + 1)]
    second = drive.v[bounds[1] : bounds[2] + 1]
    third = drive.v[bounds[2] : bounds[3] + 1]
    if np.max(np.abs(second - third)) > PERIODIC_TOL:
        xy = joined(first, *[lap] * count, last)
        return time_path(
            xy, limits, start_heading, end_heading, dt_s, method, smoothing_m, v_start, cap
        )
    return _repeated(geometry, drive, bounds, count, limits, start_heading, end_heading, dt_s)


def _repeated(
    geometry, drive: PathPiece, bounds, count, limits, start_heading, end_heading, dt_s
) -> Trajectory:
    lap_s = drive.t[bounds[3]] - drive.t[bounds[2]]
    rows_per_lap = math.ceil(lap_s / dt_s - 1e-9)
    drive = drive.scaled(rows_per_lap * dt_s / lap_s)
    pieces = drive_pieces(geometry, limits, start_heading, end_heading, drive=drive)
    timed = sample_pieces(pieces, dt_s, limits)
    lead = sum(p.duration for p in pieces[: pieces.index(drive)])
    start = math.ceil((lead + drive.t[bounds[1]]) / dt_s - 1e-9)
    stop = start + rows_per_lap
    rows = timed.rows()
    gap = rows[stop, 1:] - rows[start, 1:]
    gap[2] = float(wrap(gap[2]))
    if np.max(np.abs(gap)) > 1e-6:
        raise ValueError("internal: the timed middle laps are not sampled alike")
    extra = count - TIMED_COPIES
    block = np.tile(rows[start:stop], (extra, 1))
    full = np.vstack([rows[:stop], block, rows[stop:]])
    return from_rows(full, dt_s, limits, Repeat(start, stop, extra))
