"""What an eavesdropper on the robot's link sees: a recording relay between ``balancebot control``
and the secured router (configs/zenoh-secure/, TLS) keeps every byte of a whole mission - the
plan that came down, the telemetry that went up - and finds none of it in clear. The same relay
on a plain ``tcp/`` link does find the same kind of message: the search can fail.
"""

from __future__ import annotations

import json
import tempfile
import threading

import pytest
import zenoh
from fault_relay import FaultRelay
from secure_network import (
    NS,
    SECURE,
    TELEMETRY,
    WAIT_S,
    SecureRouter,
    identity_config,
    line_scenario,
    make_home,
    start_child,
    stop_child,
)
from zenoh_fixtures import free_port

from balancebot.interface.telemetry import encode_message
from balancebot.transport import zconfig
from balancebot.transport.planner_client import PlannerClient

RECORD_BYTES = 16 * 2**20
CLEAR_MARKS = (b'"pose_odom"', b'"waypoints"', b'"version"', b'"state"', f"{NS}/robot".encode())
"""Bytes every telemetry message or plan reply holds in clear: keys of their JSON, the key
expression's prefix."""


def in_clear(recorded: bytes) -> list[bytes]:
    return [mark for mark in CLEAR_MARKS if mark in recorded]


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """A secured router and a planning service, in a folder with the certificates."""
    home = make_home(tmp_path_factory.mktemp("wire"))
    line_scenario(home, 1.0)
    router = SecureRouter(home)
    args = ["serve", "--mode", "client", "--zenoh-config", str(SECURE / "service.json5")]
    service = start_child(home, [*args, "--connect", router.endpoint], home / "serve.log")
    operator = zenoh.open(identity_config(home, "operator", router.endpoint))
    PlannerClient(operator, NS).wait_for_service(1, WAIT_S)
    # A viewer, or the controller would have no reason to send its telemetry.
    heard = []
    viewer = operator.declare_subscriber(TELEMETRY, lambda s: heard.append(s.payload.to_bytes()))
    yield home, router, heard
    viewer.undeclare()
    operator.close()
    assert stop_child(service) == 0, (home / "serve.log").read_text()
    router.stop()


def test_a_mission_over_tls_shows_nothing_in_clear(secure):
    home, router, heard = secure
    relay = FaultRelay(router.port, scheme="tls", record_bytes=RECORD_BYTES)
    try:
        args = ["control", "line.yaml", "--zenoh-config", str(SECURE / "controller.json5")]
        args += ["--connect", relay.endpoint, "--rate", "0", "--json"]
        with tempfile.TemporaryFile() as out:
            proc = start_child(home, args, home / "control.log", stdout=out)
            assert proc.wait(WAIT_S) == 0, (home / "control.log").read_text()
            out.seek(0)
            summary = json.loads(out.read())
        up, down = relay.recorded("up"), relay.recorded("down")
    finally:
        relay.close()
    # The whole mission went through the relay: the plan down, the telemetry up (and on to the
    # viewer, in clear there).
    assert summary["state"] == "done"
    assert len(down) > len(json.dumps(summary["plan"]))
    assert len(heard) >= 20 and all(b'"pose_odom"' in m for m in heard)
    assert len(up) > sum(map(len, heard))
    assert len(up) < RECORD_BYTES and len(down) < RECORD_BYTES  # all of it was recorded
    assert up[:1] == b"\x16" and down[:1] == b"\x16"  # a TLS handshake record opens each way
    assert in_clear(up) == [] and in_clear(down) == []


def test_the_same_relay_on_plain_tcp_sees_the_telemetry():
    """The positive control: two plain peers, one put of a telemetry-shaped message."""
    port = free_port()
    listener = zenoh.open(zconfig.peer_config([], [f"tcp/127.0.0.1:{port}"]))
    relay = FaultRelay(port, record_bytes=RECORD_BYTES)
    talker = zenoh.open(zconfig.peer_config([relay.endpoint], []))
    arrived = threading.Event()
    try:
        sub = listener.declare_subscriber(TELEMETRY, lambda _sample: arrived.set())
        telemetry = {"version": 1, "t": 0.0, "pose_odom": {"x": 0.0}, "state": "driving"}
        plan = {"version": 1, "ok": True, "plan": {"waypoints": []}}
        for _ in range(int(WAIT_S / 0.1)):  # until the talker's link is up and they arrive
            talker.put(TELEMETRY, encode_message(telemetry) + encode_message(plan))
            if arrived.wait(0.1):
                break
        assert arrived.is_set()
        sub.undeclare()
    finally:
        talker.close()
        relay.close()
        listener.close()
    assert in_clear(relay.recorded("up") + relay.recorded("down")) == list(CLEAR_MARKS)
