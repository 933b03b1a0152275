"""The operator's commands to the robot: ``NS/robot/cmd_vel`` and ``NS/robot/estop``.

Pure (bytes in, values out). ``cmd_vel`` is ``{"version": 1, "linear": m/s, "angular": rad/s}``;
a payload that is not one reads as None (ignored and counted). Any message on the estop key
disarms: a malformed stop request is still one (docs/interface.md, "Velocity commands and estop").
"""

from __future__ import annotations

import json

from balancebot.interface.payload import versioned_numbers


def cmd_vel_message(linear: float, angular: float) -> dict:
    """The ``cmd_vel`` object for a set-point (m/s, rad/s)."""
    return {"version": 1, "linear": linear, "angular": angular}


def encode_cmd_vel(linear: float, angular: float) -> bytes:
    return json.dumps(cmd_vel_message(linear, angular)).encode()


def parse_cmd_vel(payload: bytes) -> tuple[float, float] | None:
    """(linear m/s, angular rad/s) of a ``cmd_vel`` payload, or None if it is not one."""
    read = versioned_numbers(payload, ("linear", "angular"))
    return None if read is None else (read[1][0], read[1][1])
