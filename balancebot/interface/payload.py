"""Reading the small JSON messages of the robot's keys (``cmd_vel``, ``mocap``): pure.

Each is a JSON object with ``"version": 1`` and a few finite numbers. A payload that is not
one (not UTF-8 or JSON, not an object, another version, a number missing, non-finite or a
boolean) reads as None: subscribers ignore it and count it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence


def versioned_numbers(payload: bytes, keys: Sequence[str]) -> tuple[dict, tuple[float, ...]] | None:
    """The object of a version-1 payload and its numbers at ``keys``, or None."""
    try:
        data = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or data.get("version") != 1:
        return None
    values = [data.get(key) for key in keys]
    if not all(_finite_number(v) for v in values):
        return None
    return data, tuple(float(v) for v in values)


def _finite_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
