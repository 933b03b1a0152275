"""A timed trajectory (docs/interface.md, "Timed trajectories") and its wire form, bounded for long
missions.

A :class:`Trajectory` holds samples every ``dt_s`` seconds of the unicycle's pose and speeds,
``t, x, y, theta, v, omega`` (s, m, m, rad in [-π, π), m/s, rad/s), and the limits it obeys.
Its arrays are always the full (expanded) trajectory.

Long missions (up to 1000 laps at some 400 samples a lap) would make replies of megabytes, so a
trajectory may declare a repeated block, :class:`Repeat`: rows ``[start, stop)`` are followed by
``count`` identical copies (only ``t`` moves on), because a lap is closed and every middle lap is
timed alike. On the wire such a trajectory may be sent compact: the rows up to ``stop``, then
the rows after the copies, with ``"repeat": {"start", "stop", "count"}`` meaning rows
``[start, stop)`` are driven ``count`` more times after row ``stop - 1``; ``t`` on the wire
counts the compact rows (``k dt_s``) and ``duration_s`` is the expanded duration.
:func:`from_wire` expands it again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.limits import WIRE_KEYS, DriveLimits
from balancebot.model.params import default_robot

COLUMNS: tuple[str, ...] = ("t", "x", "y", "theta", "v", "omega")
MAX_DT_S = 0.05
"""The interface's largest sample period, s."""
MAX_ROWS = 10_000
"""Default bound on the rows of one reply (about 0.45 MB of JSON: a reply carries waypoints
and legs too, and must stay within the wire's 1 MiB)."""
MAX_EXPANDED_ROWS = 2_000_000
"""Bound on the rows :func:`from_wire` expands to (1000 laps of 40 s at 0.02 s), 96 MB."""
_DECIMALS = (3, 4, 4, 4, 4, 4)
"""Wire rounding per column: ms for t; 0.1 mm, 0.1 mrad, 0.1 mm/s, 0.1 mrad/s for the rest."""
_WIRE_KEYS = ("dt_s", "duration_s", "columns", "samples", "limits")


@dataclass(frozen=True)
class Repeat:
    """Rows ``[start, stop)`` followed by ``count`` more identical copies (module docstring)."""

    start: int
    stop: int
    count: int

    @property
    def rows(self) -> int:
        """Rows in one copy of the block."""
        return self.stop - self.start


def wrap(theta: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-π, π), rad."""
    return np.mod(np.asarray(theta, dtype=float) + math.pi, 2.0 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples every ``dt_s`` seconds from ``t = 0`` (module docstring); arrays are read-only."""

    dt_s: float
    """Sample period, s (at most 0.05)."""
    t: np.ndarray
    """Sample times ``k dt_s``, s."""
    x: np.ndarray
    """Axle position, m."""
    y: np.ndarray
    """Axle position, m."""
    theta: np.ndarray
    """Heading in [-π, π), rad, counter-clockwise from +x."""
    v: np.ndarray
    """Forward speed, m/s."""
    omega: np.ndarray
    """Yaw rate, rad/s."""
    limits: DriveLimits
    """The limits the samples obey."""
    repeat: Repeat | None = field(default=None)
    """A declared repeated block of the rows, or None."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and 0.0 < self.dt_s <= MAX_DT_S + 1e-12):
            raise ValueError(f"dt_s must be in (0, {MAX_DT_S}] s, got {self.dt_s}")
        n = None
        for name in COLUMNS:
            arr = np.array(getattr(self, name), dtype=float)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be a 1-D array of finite numbers")
            if n is not None and len(arr) != n:
                raise ValueError(f"{name} has {len(arr)} samples, t has {n}")
            n = len(arr)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        if n == 0:
            raise ValueError("a trajectory needs at least one sample")
        r = self.repeat
        if r is not None and not (0 <= r.start < r.stop and r.count >= 0):
            raise ValueError(f"repeat block {r} is not 0 <= start < stop, count >= 0")
        if r is not None and r.stop + r.count * r.rows >= n:
            raise ValueError(f"repeat block {r} does not end before the last of {n} samples")
        if r is not None and r.count > 0 and not self._copies_match(r):
            raise ValueError(f"the rows after block {r} are not copies of it")

    def _copies_match(self, r: Repeat) -> bool:
        rows = self.rows()[:, 1:]
        copies = rows[r.stop : r.stop + r.count * r.rows].reshape(r.count, r.rows, -1)
        return bool(np.all(np.abs(copies - rows[r.start : r.stop]) <= 1e-9))

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s (the robot is at rest at the goal from then on)."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return len(self.t)

    def rows(self) -> np.ndarray:
        """The samples as an (n, 6) array in :data:`COLUMNS` order."""
        return np.column_stack([getattr(self, name) for name in COLUMNS])

    def compact_rows(self) -> np.ndarray:
        """The rows without the repeated copies (all of them without a repeat block)."""
        if self.repeat is None:
            return self.rows()
        r = self.repeat
        keep = np.r_[0 : r.stop, r.stop + r.count * r.rows : len(self)]
        return np.column_stack([getattr(self, name)[keep] for name in COLUMNS])

    def to_wire(self, max_rows: int = MAX_ROWS) -> dict:
        """The interface's ``trajectory`` object, compact if the rows exceed ``max_rows``.

        Raises BalanceBotError (LIMIT_EXCEEDED) when even the compact form has more rows.
        """
        repeat = self.repeat if len(self) > max_rows else None
        rows = self.compact_rows() if repeat is not None else self.rows()
        if len(rows) > max_rows:
            raise BalanceBotError.of(
                ErrorCode.LIMIT_EXCEEDED,
                f"the trajectory has {len(rows)} samples; a reply holds at most {max_rows}",
                "trajectory.samples",
            )
        rows[:, 0] = np.arange(len(rows)) * self.dt_s
        for j, decimals in enumerate(_DECIMALS):
            rows[:, j] = np.round(rows[:, j], decimals)
        # -0.0 would print as "-0.0": fold it into 0.0 (adding 0.0 does).
        samples = (rows + 0.0).tolist()
        obj = {
            "dt_s": self.dt_s,
            "duration_s": round(self.duration_s, 3),
            "columns": list(COLUMNS),
            "samples": samples,
            "limits": self.limits.as_dict(),
        }
        if repeat is not None:
            obj["repeat"] = {"start": repeat.start, "stop": repeat.stop, "count": repeat.count}
        return obj


def from_rows(
    rows: np.ndarray, dt_s: float, limits: DriveLimits, repeat: Repeat | None = None
) -> Trajectory:
    """A trajectory from (n, 6) rows; ``t`` is set to ``k dt_s`` and theta wrapped."""
    rows = np.asarray(rows, dtype=float)
    t = np.arange(len(rows)) * dt_s
    return Trajectory(
        dt_s, t, rows[:, 1], rows[:, 2], wrap(rows[:, 3]), rows[:, 4], rows[:, 5], limits, repeat
    )


def expand(compact: np.ndarray, repeat: Repeat) -> np.ndarray:
    """The full rows of compact rows with ``repeat`` (``t`` is left for the caller to set)."""
    block = compact[repeat.start : repeat.stop]
    parts = [compact[: repeat.stop], np.tile(block, (repeat.count, 1)), compact[repeat.stop :]]
    return np.vstack(parts)


def concat(trajectories: Sequence[Trajectory], tol: float = 1e-6) -> Trajectory:
    """One trajectory driving ``trajectories`` one after the other.

    Each must start in the state (pose and speeds, within ``tol``) where the previous ends, at
    the same ``dt_s`` and limits; the first sample of each next one is that same instant and is
    dropped. At most one of them may carry a repeat block; its rows are renumbered.
    """
    if not trajectories:
        raise ValueError("concat needs at least one trajectory")
    first = trajectories[0]
    parts, repeat, offset = [first.rows()], first.repeat, len(first)
    for i, traj in enumerate(trajectories[1:], start=1):
        if abs(traj.dt_s - first.dt_s) > 1e-12 or traj.limits != first.limits:
            raise ValueError(f"trajectories[{i}] has another dt_s or other limits")
        gap = parts[-1][-1, 1:] - traj.rows()[0, 1:]
        gap[2] = float(wrap(gap[2]))
        if np.max(np.abs(gap)) > tol:
            raise ValueError(f"trajectories[{i}] does not start where trajectories[{i - 1}] ends")
        if traj.repeat is not None:
            if repeat is not None:
                raise ValueError("at most one of the trajectories may carry a repeat block")
            r = traj.repeat
            repeat = Repeat(r.start - 1 + offset, r.stop - 1 + offset, r.count)
            if r.start == 0:
                raise ValueError(f"trajectories[{i}]'s repeat block starts at its shared row 0")
        parts.append(traj.rows()[1:])
        offset += len(traj) - 1
    return from_rows(np.vstack(parts), first.dt_s, first.limits, repeat)


def _invalid(message: str, where: str, code: ErrorCode = ErrorCode.INVALID_REQUEST):
    return BalanceBotError.of(code, message, f"trajectory.{where}" if where else "trajectory")


def _number(value: object, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _invalid(f"expected a finite number, got {value!r}", where)
    if positive and not value > 0.0:
        raise _invalid(f"expected a positive number, got {value!r}", where)
    return float(value)


def _integer(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _invalid(f"expected an integer, got {value!r}", where)
    return value


def _limits(obj: object, wheel_base_m: float) -> DriveLimits:
    if not isinstance(obj, dict):
        raise _invalid(f"expected an object with keys {list(WIRE_KEYS)}", "limits")
    for key in obj:
        if key not in (*WIRE_KEYS, "battery_v"):
            raise _invalid(f"unknown key {key!r}", f"limits.{key}")
    values = {}
    for key in WIRE_KEYS:
        if key not in obj:
            raise _invalid("missing", f"limits.{key}")
        values[key] = _number(obj[key], f"limits.{key}", positive=True)
    # Optional: a plan of an older service leaves out the voltage; it assumed the nominal.
    if "battery_v" in obj:
        values["battery_v"] = _number(obj["battery_v"], "limits.battery_v", positive=True)
    return DriveLimits(**values, wheel_base_m=wheel_base_m)


def _samples(obj: object, dt_s: float) -> np.ndarray:
    if not isinstance(obj, list) or not obj:
        raise _invalid("expected a non-empty list of rows", "samples")
    if len(obj) > MAX_EXPANDED_ROWS:
        raise _invalid(f"more than {MAX_EXPANDED_ROWS} rows", "samples", ErrorCode.LIMIT_EXCEEDED)
    for k, row in enumerate(obj):
        if not isinstance(row, list) or len(row) != len(COLUMNS):
            raise _invalid(f"expected a row of {len(COLUMNS)} numbers", f"samples[{k}]")
        if not all(type(value) is float or type(value) is int for value in row):
            j = next(j for j, v in enumerate(row) if type(v) is not float and type(v) is not int)
            raise _invalid(f"expected a number, got {row[j]!r}", f"samples[{k}][{j}]")
    rows = np.array(obj, dtype=float)
    if not np.all(np.isfinite(rows)):
        k, j = np.argwhere(~np.isfinite(rows))[0]
        raise _invalid(f"expected a finite number, got {rows[k, j]}", f"samples[{k}][{j}]")
    late = np.abs(rows[:, 0] - np.arange(len(rows)) * dt_s) > 1e-3
    if late.any():
        k = int(np.argmax(late))
        raise _invalid(f"t must be {k} x dt_s, got {rows[k, 0]}", f"samples[{k}][0]")
    bad = np.abs(rows[:, 3]) > math.pi + 1e-3
    if bad.any():
        k = int(np.argmax(bad))
        raise _invalid(f"theta must be in [-pi, pi), got {rows[k, 3]}", f"samples[{k}][3]")
    return rows


def _repeat(obj: object, rows: np.ndarray) -> Repeat:
    if not isinstance(obj, dict) or set(obj) != {"start", "stop", "count"}:
        raise _invalid("expected an object with keys start, stop, count", "repeat")
    start, stop, count = (_integer(obj[k], f"repeat.{k}") for k in ("start", "stop", "count"))
    n = len(rows)
    if not 0 <= start < stop < n:
        raise _invalid(f"need 0 <= start < stop < {n} (the samples), got {start}, {stop}", "repeat")
    if count < 0:
        raise _invalid(f"expected count >= 0, got {count}", "repeat.count")
    if n + count * (stop - start) > MAX_EXPANDED_ROWS:
        raise _invalid(
            f"expands to more than {MAX_EXPANDED_ROWS} rows", "repeat", ErrorCode.LIMIT_EXCEEDED
        )
    gap = rows[stop, 1:] - rows[start, 1:]
    gap[2] = float(wrap(gap[2]))
    if np.max(np.abs(gap)) > 2e-3:
        raise _invalid("the row after the block must repeat its first row (a closed lap)", "repeat")
    return Repeat(start, stop, count)


def from_wire(obj: object, wheel_base_m: float | None = None) -> Trajectory:
    """The trajectory of a wire object, validated; a repeat block is expanded.

    ``wheel_base_m`` (default: the report robot's) completes the limits, which the wire leaves
    out. Raises BalanceBotError (INVALID_REQUEST, or LIMIT_EXCEEDED for an oversized one) whose
    field names the offending part, e.g. ``trajectory.samples[3][2]``.
    """
    if not isinstance(obj, dict):
        raise _invalid(f"expected an object, got {type(obj).__name__}", "")
    for key in obj:
        if key not in (*_WIRE_KEYS, "repeat"):
            raise _invalid(f"unknown key {key!r}", str(key))
    for key in _WIRE_KEYS:
        if key not in obj:
            raise _invalid("missing", key)
    dt_s = _number(obj["dt_s"], "dt_s", positive=True)
    if dt_s > MAX_DT_S:
        raise _invalid(f"at most {MAX_DT_S} s, got {dt_s}", "dt_s")
    if obj["columns"] != list(COLUMNS):
        raise _invalid(f"expected {list(COLUMNS)}, got {obj['columns']!r}", "columns")
    base = wheel_base_m if wheel_base_m is not None else default_robot().body.wheel_base
    limits = _limits(obj["limits"], base)
    rows = _samples(obj["samples"], dt_s)
    repeat = _repeat(obj["repeat"], rows) if "repeat" in obj else None
    full = expand(rows, repeat) if repeat is not None else rows
    duration = _number(obj["duration_s"], "duration_s")
    if abs(duration - (len(full) - 1) * dt_s) > 1e-3:
        raise _invalid(f"expected {(len(full) - 1) * dt_s:.3f} s, got {duration}", "duration_s")
    return from_rows(full, dt_s, limits, repeat)
