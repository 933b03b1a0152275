"""The console changes the arena (``balancebot viz --allow-arena``, docs/interface.md): its
``POST /api/arena`` goes out through the viewer's own Zenoh session on NS/arena/update, is
refused (403) without the right and (400, naming the field) when it is not a valid change.
Loopback only; readiness from callbacks, never from sleeping."""

from __future__ import annotations

import http.client
import json
import threading

import pytest
import zenoh

from balancebot.controller.node.plan_share import plan_message
from balancebot.interface.keys import robot_plan_key
from balancebot.scenario.arena_update import arena_key, decode_update
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.viz.console import ARENA_OFF, Broadcast, ConsoleServer
from balancebot.viz.edge import ViewerEdge

NS = "viz-arena-test"
WAIT_S = 10.0
BOX = {"id": "box", "circle": {"center": [0.5, -0.7], "radius": 0.1}}


def call(port: int, path: str, body: dict) -> tuple[int, dict]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("POST", path, json.dumps(body), {"Content-Type": "application/json"})
    reply = conn.getresponse()
    data = json.loads(reply.read())
    conn.close()
    return reply.status, data


@pytest.fixture
def viewer_and_robot(request):
    """A viewer's edge with the arena right, its console, and a stand-in controller (a
    subscriber of NS/arena/update, unless ``request.param`` is False) that has shared task4's
    world on NS/robot/plan."""
    config = zconfig.reporting_locators(zconfig.peer_config([], ["tcp/127.0.0.1:0"]))
    viewer_session = zenoh.open(config)
    (endpoint,) = zconfig.listening_locators(viewer_session)
    robot = zenoh.open(zconfig.peer_config([endpoint], []))
    heard, heard_any = [], threading.Event()
    shown, shown_any = [], threading.Event()
    planned = threading.Event()
    subscriber = robot.declare_subscriber(
        arena_key(NS) if getattr(request, "param", True) else f"{NS}/elsewhere",
        lambda s: heard.append(decode_update(s.payload.to_bytes())) or heard_any.set(),
    )
    edge = ViewerEdge(
        viewer_session,
        NS,
        lambda m: None,
        lambda m: planned.set(),
        allow_arena=True,
        on_arena=lambda snapshots: shown.append(snapshots) or shown_any.set(),
    )
    console = ConsoleServer(
        "127.0.0.1", 0, bus=Broadcast(), commands=edge, token=None, status=dict, allow_arena=True
    )
    scenario = load_scenario("task4-gates-3laps")
    publisher = robot.declare_publisher(robot_plan_key(NS))
    matched = threading.Event()
    listener = publisher.declare_matching_listener(lambda s: s.matching and matched.set())
    if publisher.matching_status.matching:
        matched.set()
    assert matched.wait(WAIT_S)
    publisher.put(json.dumps(plan_message(scenario, None)))
    assert planned.wait(WAIT_S)
    try:
        yield console, edge, (heard, heard_any), (shown, shown_any)
    finally:
        console.close()
        edge.close()
        listener.undeclare()
        subscriber.undeclare()
        robot.close()
        viewer_session.close()


def test_the_console_puts_an_obstacle_down_through_the_viewers_session(viewer_and_robot):
    console, _, (heard, heard_any), (shown, shown_any) = viewer_and_robot
    status, reply = call(console.port, "/api/arena", {"add": [BOX]})
    assert (status, reply["delivered"]) == (200, True), reply
    assert heard_any.wait(WAIT_S)
    (update,) = heard
    assert (update.scenario, [k for k, _ in update.add]) == ("task4-gates-3laps", ["box"])
    # The viewer hears its own update too: the console lists what is down, by id.
    assert shown_any.wait(WAIT_S)
    assert [o["id"] for o in shown[-1][0]["add"]] == ["box"]
    # The next change is newer, whatever the clock says.
    shown_any.clear()
    status, reply = call(console.port, "/api/arena", {"remove": ["box"]})
    assert status == 200 and reply["update"]["seq"] > update.seq
    assert shown_any.wait(WAIT_S) and shown[-1][0]["add"] == []


@pytest.mark.parametrize("viewer_and_robot", [False], indirect=True)
def test_a_change_nobody_else_hears_is_not_delivered(viewer_and_robot):
    # The viewer follows the updates itself: its own subscriber is no one to deliver to.
    console, _, _, (shown, _) = viewer_and_robot
    status, reply = call(console.port, "/api/arena", {"add": [BOX]})
    assert (status, reply["delivered"]) == (503, False)
    assert shown == []


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (
            {"add": [{"id": "x", "circle": {"center": [0, 0], "radius": -1}}]},
            "add[0].circle.radius",
        ),
        ({"gates": [{"name": "g1", "left": [0, 0]}]}, "gates[0].right"),
        ({"seq": 3}, "seq"),
    ],
)
def test_a_bad_change_is_refused_naming_its_field(viewer_and_robot, change, field):
    console, *_ = viewer_and_robot
    status, reply = call(console.port, "/api/arena", change)
    assert (status, reply["field"]) == (400, field), reply


def test_without_the_right_the_console_refuses_to_change_the_arena():
    class Commands:
        def arena(self, change):
            raise AssertionError("must not be called")

    console = ConsoleServer(
        "127.0.0.1", 0, bus=Broadcast(), commands=Commands(), token=None, status=dict
    )
    try:
        status, reply = call(console.port, "/api/arena", {"add": [BOX]})
        assert (status, reply["error"]) == (403, ARENA_OFF)
    finally:
        console.close()
