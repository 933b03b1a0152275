"""``balancebot mocap`` on the motioncapture library's own mock system, and over Zenoh."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading

import pytest
import zenoh
from repo_paths import REPO
from zenoh_fixtures import loopback_endpoint, new_namespace

from balancebot.errors import BalanceBotError
from balancebot.interface.keys import mocap_key
from balancebot.interface.mocap import parse_mocap
from balancebot.mocap.bridge import Bridge, BridgeSetup, connect, run_bridge
from balancebot.mocap.frames import FrameConversion
from balancebot.transport import zconfig

motioncapture = pytest.importorskip("motioncapture")

# A quarter turn about z: the body faces the capture's +y.
BODY = "bot(1.5,-0.5,0.2,0.7071068,0,0,0.7071068)"


def mock_setup(**changes) -> BridgeSetup:
    options = {"rigid_bodies": BODY, "frequency": "200"}
    options.update(changes.pop("options", {}))
    fields = {"system": "mock", "host": "localhost", "body": "bot", **changes}
    return BridgeSetup(options=tuple(options.items()), **fields)


class Clock:
    def __init__(self, step: float = 0.005) -> None:
        self.t, self.step = 1000.0, step

    def __call__(self) -> float:
        self.t += self.step
        return self.t


def test_the_mock_body_is_converted_stamped_and_rate_limited():
    setup = mock_setup(
        conversion=FrameConversion(origin=(1.0, 0.0), yaw_offset=math.pi / 2),
        rate_hz=50.0,
        latency_s=0.004,
    )
    sent = []
    bridge = Bridge(connect(setup), sent.append, setup, clock=Clock(0.005))
    samples = [bridge.step() for _ in range(40)]
    assert bridge.stats.frames == 40 and bridge.stats.missing == 0
    # 40 frames 5 ms apart at 50 Hz: every fourth one.
    assert len(sent) == bridge.stats.published == 10
    first = parse_mocap(sent[0])
    # (1.5, -0.5) minus the origin, turned a quarter turn: (0.5, 0.5); heading pi/2 + pi/2.
    assert (first.x, first.y) == pytest.approx((0.5, 0.5), abs=1e-6)
    assert abs(abs(first.theta) - math.pi) < 1e-6
    assert first.t == pytest.approx(1000.005 - 0.004)
    assert samples[0] is not None and samples[1] is None


def test_frames_without_the_body_or_with_a_lost_one_publish_nothing():
    for body, rigid_bodies in (("robot", BODY), ("bot", "bot(nan,0,0,1,0,0,0)")):
        setup = mock_setup(body=body, options={"rigid_bodies": rigid_bodies})
        sent = []
        bridge = Bridge(connect(setup), sent.append, setup)
        for _ in range(5):
            assert bridge.step() is None
        assert sent == [] and bridge.stats.missing == 5
        assert bridge.stats.bodies == ("bot",)


def test_raw_mode_shows_the_mapped_pose_and_publishes_nothing():
    setup = mock_setup(raw=True, conversion=FrameConversion(origin=(9.0, 9.0)))
    shown, sent = [], []
    bridge = Bridge(connect(setup), sent.append, setup, clock=Clock(0.3), show=shown.append)
    for _ in range(4):
        bridge.step()
    assert sent == []
    assert len(shown) == 2  # twice a second
    assert "x +1.5000" in shown[0] and "y -0.5000" in shown[0]


def test_unknown_systems_and_a_missing_library_are_clear_errors(monkeypatch):
    with pytest.raises(BalanceBotError, match="unknown capture system"):
        connect(mock_setup(system="kinect"))
    monkeypatch.setitem(sys.modules, "motioncapture", None)
    with pytest.raises(BalanceBotError, match="pip install"):
        connect(mock_setup())


def test_the_bridge_publishes_on_zenoh():
    ns, endpoint = new_namespace(), loopback_endpoint()
    received, got = [], threading.Event()

    def on_sample(sample):
        received.append(parse_mocap(sample.payload.to_bytes()))
        if len(received) >= 5:
            got.set()

    with zenoh.open(zconfig.peer_config([], [endpoint])) as listener:
        subscriber = listener.declare_subscriber(mocap_key(ns), on_sample)
        stop = threading.Event()
        result = {}
        bridge = threading.Thread(
            target=lambda: result.update(
                stats=run_bridge(mock_setup(), zconfig.peer_config([endpoint]), ns, stop)
            )
        )
        bridge.start()
        try:
            assert got.wait(30.0), "no pose arrived"
        finally:
            stop.set()
            bridge.join(30.0)
        subscriber.undeclare()
    assert not bridge.is_alive()
    assert all(s is not None and (s.x, s.y) == pytest.approx((1.5, -0.5)) for s in received)
    assert result["stats"].published >= 5


def balancebot_mocap(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "balancebot.cli.main", "mocap", "--system", "mock"]
    return subprocess.run(
        [*command, *args, "--json"], capture_output=True, text=True, timeout=60, cwd=REPO
    )


def test_the_command_line_bridges_the_mock_and_refuses_bad_options():
    ns, endpoint = new_namespace(), loopback_endpoint()
    with zenoh.open(zconfig.peer_config([], [endpoint])) as listener:
        received = []
        subscriber = listener.declare_subscriber(mocap_key(ns), received.append)
        run = balancebot_mocap(
            *("--body", "bot", "--option", f"rigid_bodies={BODY}", "--duration", "1.0"),
            *("--connect", endpoint, "--namespace", ns),
        )
        subscriber.undeclare()
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["ok"] and summary["published"] > 10 and summary["bodies"] == ["bot"]
    assert received, "the listener heard nothing"
    for bad, field in (
        (["--option", "rigid_bodies"], "--option"),
        (["--axes", "x,q"], "--axes"),
        (["--rate", "nan"], "--rate"),
    ):
        run = balancebot_mocap(*bad)
        assert run.returncode == 2 and "Traceback" not in run.stderr
        assert json.loads(run.stdout)["error"]["field"] == field
