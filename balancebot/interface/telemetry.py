"""The telemetry of ``NS/robot/telemetry``: its topic, JSON schema and encoding (docs/interface.md).

Pure. The controller publishes one object a period (25 Hz); the viewers, the MCAP log and the
demo's report read it. Non-finite numbers travel as null.
"""

from __future__ import annotations

from typing import Any

from balancebot.interface import strict_json, topics

TELEMETRY_TOPIC = topics.STATE
"""The telemetry objects' channel."""
SCHEMA_NAME = topics.STATE_SCHEMA

_NUMBER = {"type": ["number", "null"], "description": "null when not finite"}
_POSE = {
    "type": "object",
    "properties": {"x": _NUMBER, "y": _NUMBER, "theta": _NUMBER},
    "required": ["x", "y", "theta"],
}
TELEMETRY_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_NAME,
    "description": "BalanceBot telemetry (docs/interface.md, 'Zenoh'); SI units, radians",
    "type": "object",
    "properties": {
        "version": {"type": "integer", "const": 1},
        "t": {"type": "number", "description": "controller time, s"},
        "pose_odom": {**_POSE, "description": "odometry pose: m, m, rad"},
        "pose_true": {
            "anyOf": [_POSE, {"type": "null"}],
            "description": "simulator ground truth: m, m, rad; null on the real robot",
        },
        "pitch": {**_NUMBER, "description": "body pitch, rad (+ leaning forward)"},
        "v": {**_NUMBER, "description": "forward speed, m/s"},
        "omega": {**_NUMBER, "description": "yaw rate, rad/s"},
        "duty_left": {**_NUMBER, "description": "left PWM duty in [-1, 1]"},
        "duty_right": {**_NUMBER, "description": "right PWM duty in [-1, 1]"},
        "state": {"type": "string", "description": "controller state"},
        "replan": {
            "description": "replanning (a timed plan of a gate course), else null",
            "anyOf": [
                {
                    "type": "object",
                    "properties": {
                        "count": {"type": "integer", "description": "replans asked"},
                        "used": {"type": "integer", "description": "replans swapped in"},
                        "outstanding": {"type": "boolean"},
                        "last_reason": {"type": ["string", "null"]},
                        "last_error": {"type": ["string", "null"]},
                        "last_took_s": {**_NUMBER, "description": "the last answer's time, s"},
                        "last_lost_s": {
                            **_NUMBER,
                            "description": "time the last replanned event lost, s",
                        },
                        "lost_s": {
                            **_NUMBER,
                            "description": "time every replanned event lost, s",
                        },
                    },
                },
                {"type": "null"},
            ],
        },
    },
    "required": [
        "version",
        "t",
        "pose_odom",
        "pose_true",
        "pitch",
        "v",
        "omega",
        "duty_left",
        "duty_right",
        "state",
    ],
    "additionalProperties": True,
}


def encode_message(message: dict) -> bytes:
    """The UTF-8 JSON of ``message`` with non-finite numbers as null."""
    return strict_json.dumps(message).encode()
