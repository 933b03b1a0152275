"""``NS/robot/mocap`` on the wire (docs/interface.md, "External pose"): an external pose, encoded
and checked.

``{"version": 1, "t": seconds, "x": m, "y": m, "theta": rad, "frame": "world"}``. ``t`` is the
capture time: UNIX seconds from ``balancebot mocap`` (a real capture system), simulated seconds
from the simulator's stand-in. Pure (bytes in, values out), shared by the bridge, the stand-in's
publisher and the controller's subscriber.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from balancebot.geometry.angles import wrap_angle
from balancebot.interface.payload import versioned_numbers

FRAME = "world"
MAX_PAYLOAD = 4096
"""Bytes: a pose is under 200; anything much larger is not one and is not parsed."""


@dataclass(frozen=True)
class MocapSample:
    """One external pose: capture time ``t`` (s, the controller's clock), x, y (m), theta (rad)."""

    t: float
    x: float
    y: float
    theta: float


def encode_mocap(sample: MocapSample) -> bytes:
    """The payload of one pose (heading wrapped to [-pi, pi))."""
    message = {
        "version": 1,
        "t": sample.t,
        "x": sample.x,
        "y": sample.y,
        "theta": wrap_angle(sample.theta),
        "frame": FRAME,
    }
    return json.dumps(message, allow_nan=False).encode()


def parse_mocap(payload: bytes) -> MocapSample | None:
    """The pose of a ``NS/robot/mocap`` payload, or None if it is not a valid one (wrong
    version or frame, a missing or non-finite number, not JSON, too large)."""
    if len(payload) > MAX_PAYLOAD:
        return None
    read = versioned_numbers(payload, ("t", "x", "y", "theta"))
    if read is None or read[0].get("frame", FRAME) != FRAME:
        return None
    return MocapSample(*read[1])
