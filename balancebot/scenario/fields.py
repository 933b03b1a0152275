"""Typed field readers that collect problems instead of stopping at the first one.

Each reader returns the parsed value, or None after recording a :class:`Problem` with the
field's path, so one pass over a document reports everything that is wrong with it.
"""

from __future__ import annotations

import math
import reprlib
from dataclasses import dataclass, field

from balancebot.errors import ErrorCode, Problem


class _ShortRepr(reprlib.Repr):
    """``repr`` cut short at every level: a value built in Python may share its lists, so its
    full repr can be exponentially longer than its size in memory."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel = 3
        self.maxdict = self.maxlist = self.maxtuple = self.maxset = 4
        self.maxstring = self.maxother = self.maxlong = 40

    def repr_int(self, x: int, level: int) -> str:
        # repr of an int over 4300 digits raises; its size is what the user needs to see.
        if x.bit_length() > 128:
            return f"<integer of {x.bit_length()} bits>"
        return super().repr_int(x, level)


_SHORT = _ShortRepr()


def describe(value: object) -> str:
    """A short, safe rendering of a bad value for an error message."""
    text = _SHORT.repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def as_float(value: int | float) -> float:
    """The value as a float; an integer too large for one becomes infinity (not finite)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


@dataclass
class Problems:
    """Collects problems while a document is read."""

    items: list[Problem] = field(default_factory=list)

    def add(
        self, field_path: str | None, message: str, code: ErrorCode = ErrorCode.INVALID_SCENARIO
    ) -> None:
        self.items.append(Problem(code, message, field_path))

    def mapping(
        self,
        path: str,
        value: object,
        *,
        required: tuple[str, ...] = (),
        optional: tuple[str, ...] = (),
    ) -> dict | None:
        """A mapping with exactly these keys: unknown keys and missing required ones are errors."""
        if not isinstance(value, dict):
            self.add(path, f"expected a mapping, got {describe(value)}")
            return None
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                shown = ", ".join(sorted(allowed))
                self.add(_join(path, str(key)), f"unknown key {key!r} (allowed: {shown})")
        for key in required:
            if key not in value:
                self.add(_join(path, key), "required key is missing")
        return value

    def number(
        self, path: str, value: object, *, minimum: float | None = None, strictly: bool = False
    ) -> float | None:
        """A finite number, optionally bounded below (``strictly`` excludes the bound)."""
        if not is_number(value):
            self.add(path, f"expected a number, got {describe(value)}")
            return None
        number = as_float(value)
        if not math.isfinite(number):
            self.add(path, f"expected a finite number, got {describe(value)}")
            return None
        if minimum is not None and (number < minimum or (strictly and number == minimum)):
            relation = "greater than" if strictly else "at least"
            self.add(path, f"must be {relation} {minimum:g}, got {number:g}")
            return None
        return number

    def integer(self, path: str, value: object, *, minimum: int) -> int | None:
        if isinstance(value, bool) or not isinstance(value, int):
            self.add(path, f"expected a whole number, got {describe(value)}")
            return None
        if value < minimum:
            self.add(path, f"must be at least {minimum}, got {value}")
            return None
        return value

    def point(self, path: str, value: object) -> tuple[float, float] | None:
        """An ``[x, y]`` pair of finite numbers."""
        ok = (
            isinstance(value, list | tuple) and len(value) == 2 and all(is_number(v) for v in value)
        )
        if not ok:
            self.add(path, f"expected [x, y] numbers, got {describe(value)}")
            return None
        x, y = as_float(value[0]), as_float(value[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            self.add(path, f"expected finite [x, y], got {describe(value)}")
            return None
        return (x, y)

    def text(self, path: str, value: object, *, max_length: int = 200) -> str | None:
        if not isinstance(value, str):
            self.add(path, f"expected a string, got {describe(value)}")
            return None
        if len(value) > max_length:
            self.add(path, f"longer than {max_length} characters", ErrorCode.LIMIT_EXCEEDED)
            return None
        return value

    def sequence(self, path: str, value: object, *, limit: int) -> list | None:
        if not isinstance(value, list):
            self.add(path, f"expected a list, got {describe(value)}")
            return None
        if len(value) > limit:
            self.add(
                path,
                f"has {len(value)} entries; at most {limit} are allowed",
                ErrorCode.LIMIT_EXCEEDED,
            )
            return None
        return value


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key
