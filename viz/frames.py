"""Telemetry (docs/interface.md, "Zenoh") as Foxglove's transforms, poses and log lines (JSON form).

``/tf`` carries ``world`` -> ``base_link`` at the true pose where there is one (the simulators)
and at the odometry pose otherwise (the real robot: one parent per frame, so the other pose is a
``PoseInFrame``); ``/robot/pose_odom`` is the odometry pose in ``world``. :class:`LogLines`
turns changes of the controller's state and message into ``foxglove.Log`` lines.
"""

from __future__ import annotations

import math

from balancebot.interface.topics import ROBOT_FRAME, WORLD_FRAME
from balancebot.viz.scene import pose, stamp

INFO, WARNING, ERROR = 2, 3, 4
"""foxglove.Log levels."""
LEVELS = {"holding": WARNING, "fallen": ERROR, "estopped": ERROR}
"""Controller states worse than INFO."""


def planar(value) -> tuple[float, float, float] | None:
    """(x, y, theta) of a telemetry pose, or None if it is missing or not finite."""
    if not isinstance(value, dict):
        return None
    try:
        xyt = tuple(float(value[k]) for k in ("x", "y", "theta"))
    except (KeyError, TypeError, ValueError):
        return None
    return xyt if all(math.isfinite(v) for v in xyt) else None


def is_telemetry(message) -> bool:
    """Whether ``message`` looks like a telemetry object worth drawing."""
    return (
        isinstance(message, dict)
        and message.get("version") == 1
        and planar(message.get("pose_odom")) is not None
    )


def transforms(telemetry: dict, ns: int) -> dict:
    """``foxglove.FrameTransforms``: ``world`` -> ``base_link`` at the true pose, or at the
    odometry pose when there is no truth."""
    x, y, theta = planar(telemetry.get("pose_true")) or planar(telemetry["pose_odom"])
    half = theta / 2.0
    return {
        "transforms": [
            {
                "timestamp": stamp(ns),
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": ROBOT_FRAME,
                "translation": {"x": x, "y": y, "z": 0.0},
                "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
            }
        ]
    }


def pose_odom(telemetry: dict, ns: int) -> dict:
    """``foxglove.PoseInFrame``: the odometry pose in ``world``."""
    x, y, theta = planar(telemetry["pose_odom"])
    return {"timestamp": stamp(ns), "frame_id": WORLD_FRAME, "pose": pose(x, y, 0.0, theta)}


def log_line(message: str, ns: int, level: int = INFO, name: str = "balancebot") -> dict:
    """``foxglove.Log``."""
    return {
        "timestamp": stamp(ns),
        "level": level,
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }


class LogLines:
    """Log lines for the changes of ``state`` and ``message`` between telemetry messages."""

    def __init__(self) -> None:
        self._state: str | None = None
        self._message: str | None = None

    def lines(self, telemetry: dict, ns: int) -> list[dict]:
        state, message = telemetry.get("state"), telemetry.get("message")
        out = []
        if isinstance(state, str) and state != self._state:
            self._state = state
            out.append(log_line(f"state: {state}", ns, LEVELS.get(state, INFO), "controller"))
        if isinstance(message, str) and message and message != self._message:
            self._message = message
            out.append(log_line(message, ns, LEVELS.get(state, INFO), "mission"))
        return out
