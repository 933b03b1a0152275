"""The live view's topics and their schema names: one table for the viewer and the telemetry log.

Topics follow Foxglove's conventions (a leading ``/``, frames ``world`` -> ``base_link``) and use
its well-known schemas, JSON encoded, so one Foxglove layout draws a live run and its MCAP log.
The telemetry object itself goes on ``/robot/state`` under the project's own schema name.
"""

from __future__ import annotations

import json

ARENA = "/arena"
PLAN = "/plan"
TF = "/tf"
POSE_ODOM = "/robot/pose_odom"
STATE = "/robot/state"
LOG = "/log"

WORLD_FRAME = "world"
ROBOT_FRAME = "base_link"

STATE_SCHEMA = "balancebot.Telemetry"
SCHEMAS: dict[str, str] = {
    ARENA: "foxglove.SceneUpdate",
    PLAN: "foxglove.SceneUpdate",
    TF: "foxglove.FrameTransforms",
    POSE_ODOM: "foxglove.PoseInFrame",
    STATE: STATE_SCHEMA,
    LOG: "foxglove.Log",
}
"""Topic -> schema name, in the order a layout lists them."""


def minimal_schema(name: str) -> dict:
    """The JSON Schema a channel of a well-known type carries: Foxglove picks its decoder by
    the schema's name (its title), so the body needs no field list."""
    return {"title": name, "type": "object"}


def schema_bytes(name: str) -> bytes:
    return json.dumps(minimal_schema(name)).encode()
