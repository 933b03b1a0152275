"""Readers for the MovingAI grid benchmark files (N. Sturtevant, IEEE TCIAIG 4(2), 2012).

``.map``: four header lines (``type octile``, ``height H``, ``width W``, ``map``) and H rows of W
characters; (0, 0) is the top-left corner and x is the column. ``.`` and ``G`` are passable,
``@``, ``O`` and ``T`` blocked. ``S`` (swamp) and ``W`` (water) have move rules of their own that
the octile model here cannot express, so a map holding them is rejected rather than silently
misread; so is any other character. Line endings may be LF or CRLF.

``.map.scen``: a ``version 1`` line, then tab-separated rows ``bucket map width height start_x
start_y goal_x goal_y optimal_length``; blank lines (some files end with one) are skipped.
Malformed input raises BalanceBotError INVALID_REQUEST naming the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode

PASSABLE = frozenset(".G")
BLOCKED = frozenset("@OT")
_UNSUPPORTED = {"S": "swamp", "W": "water"}
_SCEN_FIELDS = 9


@dataclass(frozen=True, eq=False)
class GridMap:
    """A MovingAI map: ``free[row, col]`` is True where passable (row = y, col = x)."""

    name: str
    free: np.ndarray

    @property
    def height(self) -> int:
        return int(self.free.shape[0])

    @property
    def width(self) -> int:
        return int(self.free.shape[1])


@dataclass(frozen=True)
class ScenRow:
    """One benchmark query: cells as (x = column, y = row), optimal octile length in cells."""

    bucket: int
    map_name: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    optimal_length: float

    @property
    def start(self) -> tuple[int, int]:
        """The start as (row, col), the order the grid A* takes."""
        return (self.start_y, self.start_x)

    @property
    def goal(self) -> tuple[int, int]:
        """The goal as (row, col)."""
        return (self.goal_y, self.goal_x)


def _fail(path: Path | str, line: int, message: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, f"{path}:{line}: {message}", str(path))


def _lines(path: Path | str) -> list[str]:
    try:
        text = Path(path).read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot read {path}: {exc}", str(path)
        ) from exc
    return text.splitlines()  # splits on \n, \r\n and \r alike


def _header_int(path: Path | str, lines: list[str], line: int, key: str) -> int:
    parts = lines[line].split() if line < len(lines) else []
    if len(parts) != 2 or parts[0] != key or not parts[1].isdigit() or int(parts[1]) <= 0:
        raise _fail(path, line + 1, f"expected '{key} N' with N > 0")
    return int(parts[1])


def _map_row(path: Path | str, line: int, row: str, width: int) -> np.ndarray:
    if len(row) != width:
        raise _fail(path, line, f"row has {len(row)} characters, expected {width}")
    bad = set(row) - PASSABLE - BLOCKED
    if bad:
        ch = sorted(bad)[0]
        what = _UNSUPPORTED.get(ch, "an unknown terrain character")
        raise _fail(path, line, f"{ch!r} ({what}) is not supported by the octile move model")
    return np.frombuffer(row.encode("ascii"), np.uint8)


def read_map(path: Path | str) -> GridMap:
    """Parse a ``.map`` file into a :class:`GridMap`."""
    lines = _lines(path)
    if not lines or lines[0].split() != ["type", "octile"]:
        raise _fail(path, 1, "expected 'type octile'")
    height = _header_int(path, lines, 1, "height")
    width = _header_int(path, lines, 2, "width")
    if len(lines) < 4 or lines[3].strip() != "map":
        raise _fail(path, 4, "expected 'map'")
    body = lines[4:]
    while body and not body[-1].strip():
        body.pop()
    if len(body) != height:
        raise _fail(path, 5, f"{len(body)} map rows, expected {height}")
    chars = np.stack([_map_row(path, 5 + i, row, width) for i, row in enumerate(body)])
    free = (chars == ord(".")) | (chars == ord("G"))
    return GridMap(name=Path(path).name, free=free)


def _scen_row(path: Path | str, line: int, text: str) -> ScenRow:
    fields = text.split("\t")
    if len(fields) != _SCEN_FIELDS:
        raise _fail(path, line, f"{len(fields)} tab-separated fields, expected {_SCEN_FIELDS}")
    try:
        ints = [int(fields[i]) for i in (0, 2, 3, 4, 5, 6, 7)]
        length = float(fields[8])
    except ValueError as exc:
        raise _fail(path, line, f"bad number: {exc}") from exc
    if any(v < 0 for v in ints) or not length >= 0.0:
        raise _fail(path, line, "negative or invalid value")
    bucket, width, height, sx, sy, gx, gy = ints
    if not (sx < width and gx < width and sy < height and gy < height):
        raise _fail(path, line, "start or goal lies outside the stated map size")
    return ScenRow(bucket, fields[1], width, height, sx, sy, gx, gy, length)


def read_scen(path: Path | str) -> tuple[ScenRow, ...]:
    """Parse a ``.map.scen`` file (version 1) into its rows, in file order."""
    lines = _lines(path)
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise _fail(path, 1, "expected 'version 1'")
    return tuple(
        _scen_row(path, i + 1, text) for i, text in enumerate(lines) if i > 0 and text.strip()
    )
