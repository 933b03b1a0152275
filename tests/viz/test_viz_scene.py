"""The arena and plan scenes, the telemetry frames and the stream, checked against the SDK.

Oracle: every JSON object is rebuilt as the foxglove-sdk's own typed message (an unknown field
name or a wrong type raises) and encoded, so the field names and types are Foxglove's.
"""

from __future__ import annotations

import math

import foxglove.messages as fm
import pytest

from balancebot.interface.topics import ARENA, LOG, PLAN, POSE_ODOM, SCHEMAS, STATE, TF
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.resolved import resolved
from balancebot.viz import scene
from balancebot.viz.frames import LogLines, pose_odom, transforms
from balancebot.viz.stream import FoxgloveStream, decode_plan_message, open_gates

CLASSES = {
    "pose": fm.Pose,
    "position": fm.Vector3,
    "translation": fm.Vector3,
    "size": fm.Vector3,
    "orientation": fm.Quaternion,
    "rotation": fm.Quaternion,
    "color": fm.Color,
    "colors": fm.Color,
    "points": fm.Point3,
    "timestamp": fm.Timestamp,
    "lifetime": fm.Duration,
    "entities": fm.SceneEntity,
    "deletions": fm.SceneEntityDeletion,
    "arrows": fm.ArrowPrimitive,
    "cylinders": fm.CylinderPrimitive,
    "lines": fm.LinePrimitive,
    "texts": fm.TextPrimitive,
    "metadata": fm.KeyValuePair,
    "transforms": fm.FrameTransform,
}
ENUMS = {
    (fm.LinePrimitive, "type"): fm.LinePrimitiveLineType,
    (fm.SceneEntityDeletion, "type"): fm.SceneEntityDeletionType,
    (fm.Log, "level"): fm.LogLevel,
}


def enum_member(kind, value: int):
    members = [getattr(kind, n) for n in dir(kind) if not n.startswith("_")]
    (member,) = [m for m in members if isinstance(m, kind) and int(m) == value]
    return member


def typed(cls, data: dict):
    """``data`` as the SDK's ``cls``: nested objects by field name, enums by value."""
    kwargs = {}
    for key, value in data.items():
        if (cls, key) in ENUMS:
            kwargs[key] = enum_member(ENUMS[(cls, key)], value)
        elif key in CLASSES and isinstance(value, list):
            kwargs[key] = [typed(CLASSES[key], v) for v in value]
        elif key in CLASSES:
            kwargs[key] = typed(CLASSES[key], value)
        else:
            kwargs[key] = value
    return cls(**kwargs)


def encodes_as(cls, data: dict) -> bytes:
    return typed(cls, data).encode()


SCHEMA_CLASSES = {
    "foxglove.SceneUpdate": fm.SceneUpdate,
    "foxglove.FrameTransforms": fm.FrameTransforms,
    "foxglove.PoseInFrame": fm.PoseInFrame,
    "foxglove.Log": fm.Log,
}


@pytest.fixture(scope="module")
def cluttered() -> dict:
    return resolved(load_scenario("cluttered-field"))


def telemetry(t=0.0, truth=True, passed=0, state="driving", message="driving the plan"):
    return {
        "version": 1,
        "t": t,
        "pose_odom": {"x": 0.1, "y": 0.2, "theta": 0.5},
        "pose_true": {"x": 0.15, "y": 0.25, "theta": math.pi / 2} if truth else None,
        "pitch": 0.01,
        "v": 0.3,
        "omega": 0.1,
        "duty_left": 0.2,
        "duty_right": 0.2,
        "state": state,
        "gates_passed": passed,
        "message": message,
    }


def test_the_arena_has_every_wall_post_gate_and_obstacle(cluttered):
    update = scene.arena_scene(cluttered, open_gates=1, ns=5_000_000_123)
    encodes_as(fm.SceneUpdate, update)
    ids = [e["id"] for e in update["entities"]]
    gates = [g["name"] for g in cluttered["gates"]]
    assert ids[0] == "arena" and ids[-1] == "robot"
    assert [i for i in ids if i.startswith("gate/")] == [f"gate/{n}" for n in gates]
    assert sum(i.startswith("obstacle/") for i in ids) == len(cluttered["obstacles"])
    first, second = [e for e in update["entities"] if e["id"].startswith("gate/")][:2]
    assert len(first["cylinders"]) == 2  # both posts
    assert first["lines"][0]["color"] == scene.color(scene.OPEN)
    assert second["lines"][0]["color"] == scene.color(scene.CLOSED)
    assert first["texts"][0]["text"].startswith("1 ")
    assert update["entities"][0]["timestamp"] == {"sec": 5, "nsec": 123}


def test_every_colour_is_opaque_enough_and_every_quaternion_unit(cluttered):
    update = scene.arena_scene(cluttered, 0, 0)

    def walk(obj):
        if isinstance(obj, dict):
            if set(obj) == {"r", "g", "b", "a"}:
                assert obj["a"] > 0.0
            if set(obj) == {"x", "y", "z", "w"}:
                assert math.isclose(math.hypot(*obj.values()), 1.0)
            for value in obj.values():
                walk(value)
        elif isinstance(obj, list):
            for value in obj:
                walk(value)

    walk(update)


def test_a_gate_arrow_points_along_its_normal(cluttered):
    update = scene.arena_scene(cluttered, 0, 0)
    gate = cluttered["gates"][0]
    entity = next(e for e in update["entities"] if e["id"] == f"gate/{gate['name']}")
    q = entity["arrows"][0]["pose"]["orientation"]
    heading = 2.0 * math.atan2(q["z"], q["w"])
    assert math.isclose(math.cos(heading), gate["normal"][0], abs_tol=1e-9)
    assert math.isclose(math.sin(heading), gate["normal"][1], abs_tol=1e-9)


def timed_plan(n: int) -> dict:
    samples = [
        [0.01 * i, 0.01 * i, 0.0, 0.0, math.sin(math.pi * i / (n - 1)), 0.0] for i in range(n)
    ]
    return {
        "waypoints": [{"x": 0.0, "y": 0.0}, {"x": 1.0, "y": 0.0}],
        "trajectory": {"columns": ["t", "x", "y", "theta", "v", "omega"], "samples": samples},
    }


def test_a_timed_plan_is_coloured_by_speed():
    update = scene.plan_scene(timed_plan(101), 0)
    encodes_as(fm.SceneUpdate, update)
    path = update["entities"][0]["lines"][0]
    assert len(path["colors"]) == len(path["points"]) == 101
    slow, fast = path["colors"][0], path["colors"][50]  # v = 0 at the ends, 1 in the middle
    assert slow["b"] > slow["r"] and fast["r"] > fast["b"]


def test_a_long_trajectory_is_thinned_to_its_cap_and_keeps_its_end():
    plan = timed_plan(3 * scene.MAX_PLAN_POINTS + 7)
    points = scene.trajectory_xyv(plan)
    assert len(points) <= scene.MAX_PLAN_POINTS + 1
    last = plan["trajectory"]["samples"][-1]
    assert points[-1][:2] == (last[1], last[2])


def test_an_untimed_plan_is_its_waypoints_and_no_plan_deletes_it():
    plan = {"waypoints": [{"x": 0.0, "y": 0.0}, {"x": 1.0, "y": 2.0}, {"x": 3.0, "y": 0.5}]}
    path = scene.plan_scene(plan, 0)["entities"][0]["lines"][0]
    assert [(p["x"], p["y"]) for p in path["points"]] == [(0.0, 0.0), (1.0, 2.0), (3.0, 0.5)]
    assert path["colors"] == []
    deleted = scene.plan_scene(None, 0)
    encodes_as(fm.SceneUpdate, deleted)
    assert deleted["deletions"][0]["id"] == "plan" and deleted["entities"] == []
    broken = {"waypoints": [], "trajectory": {"columns": ["t"], "samples": [[0.0]]}}
    assert scene.trajectory_xyv(broken) == []


@pytest.mark.parametrize("f", [0.0, 0.25, 0.5, 0.75, 1.0])
def test_the_speed_colour_map_is_continuous_and_in_range(f):
    r, g, b, a = scene.speed_color(f, 1.0)
    below = scene.speed_color(max(0.0, f - 1e-6), 1.0)
    assert all(0.0 <= c <= 1.0 for c in (r, g, b)) and a == 1.0
    assert max(abs(x - y) for x, y in zip((r, g, b, a), below, strict=True)) < 1e-4


def test_the_transform_is_the_true_pose_and_else_the_odometry():
    with_truth = transforms(telemetry(), 7)["transforms"][0]
    encodes_as(fm.FrameTransforms, transforms(telemetry(), 7))
    assert (with_truth["parent_frame_id"], with_truth["child_frame_id"]) == ("world", "base_link")
    assert with_truth["translation"]["x"] == 0.15
    assert math.isclose(
        2 * math.atan2(with_truth["rotation"]["z"], with_truth["rotation"]["w"]), math.pi / 2
    )
    without = transforms(telemetry(truth=False), 7)["transforms"][0]
    assert without["translation"]["x"] == 0.1
    odom = pose_odom(telemetry(), 7)
    encodes_as(fm.PoseInFrame, odom)
    assert odom["frame_id"] == "world" and odom["pose"]["position"]["y"] == 0.2


def test_log_lines_come_on_changes_only():
    lines = LogLines()
    first = lines.lines(telemetry(), 0)
    assert [line["message"] for line in first] == ["state: driving", "driving the plan"]
    for line in first:
        encodes_as(fm.Log, line)
    assert lines.lines(telemetry(t=1.0), 1) == []
    (fallen, why) = lines.lines(telemetry(state="fallen", message="the robot fell"), 2)
    assert fallen["level"] == why["level"] == 4


def share(scenario: dict, plan: dict | None) -> dict:
    return {"version": 1, "plan": plan, "scenario": scenario}


def test_the_stream_sends_each_topic_and_the_arena_again_when_a_gate_opens(cluttered):
    stream = FoxgloveStream()
    assert stream.on_telemetry({"version": 1, "state": "x"}, 0) == []  # not telemetry
    plan = {"planner": "astar", "length_m": 3.2, "waypoints": [{"x": 0.0, "y": 0.0}]}
    sent = stream.on_plan(share(cluttered, plan), 1)
    assert [topic for topic, _ in sent] == [ARENA, PLAN, LOG]
    assert "plan by astar, 3.20 m" in sent[-1][1]["message"]
    first = stream.on_telemetry(telemetry(passed=0), 2)
    assert [topic for topic, _ in first] == [TF, POSE_ODOM, STATE, LOG, LOG]
    assert [topic for topic, _ in stream.on_telemetry(telemetry(passed=0), 3)][-1] == STATE
    opened = stream.on_telemetry(telemetry(passed=1), 4)
    assert opened[-1][0] == ARENA
    gate = next(e for e in opened[-1][1]["entities"] if e["id"].startswith("gate/"))
    assert gate["metadata"] == [{"key": "state", "value": "open"}]
    assert [topic for topic, _ in stream.scenes(5)] == [ARENA, PLAN]
    for topic, message in sent + first + opened:
        if topic != STATE:
            encodes_as(SCHEMA_CLASSES[SCHEMAS[topic]], message)


def test_gates_close_again_after_a_lap():
    assert [open_gates({"gates_passed": n}, 4) for n in (0, 3, 4, 5)] == [0, 3, 0, 1]
    assert open_gates({"gates_passed": True}, 4) == open_gates({}, 4) == 0
    assert open_gates({"gates_passed": 3}, 0) == 0


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b"[]",
        b'{"version": 2, "scenario": {}}',
        b'{"version": 1}',
        b'{"version": 1, "scenario": {}, "plan": [1]}',
        b"\xff",
    ],
)
def test_a_bad_plan_message_is_ignored(payload):
    assert decode_plan_message(payload) is None


def test_a_good_plan_message_decodes():
    assert decode_plan_message(b'{"version": 1, "scenario": {"a": 1}, "plan": null}') == {
        "version": 1,
        "scenario": {"a": 1},
        "plan": None,
    }
