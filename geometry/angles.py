"""Angles: the one wrap to the interface's range (docs/interface.md: headings in [-pi, pi)).

Pure Python, no geometry library: the robot's light install imports it too.
"""

from __future__ import annotations

import math


def wrap_angle(angle: float) -> float:
    """``angle`` in radians wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
