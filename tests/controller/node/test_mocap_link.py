"""The controller's NS/robot/mocap link on loopback: clocks, the stand-in's publisher, bad input;
and, in virtual time, a capture host whose clock is seconds off the controller's."""

from __future__ import annotations

import json
import logging
import random
import threading
import time
from types import SimpleNamespace

import pytest
import zenoh
from zenoh_fixtures import loopback_endpoint, new_namespace

from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.node import mocap_link
from balancebot.controller.node.mocap_link import MocapLink
from balancebot.controller.sim.mocap import MocapFaults, MocapStandIn
from balancebot.interface.keys import mocap_key
from balancebot.interface.mocap import MocapSample, encode_mocap
from balancebot.transport import zconfig


class Estimator:
    def __init__(self) -> None:
        self.samples: list[MocapSample] = []

    def add(self, sample: MocapSample) -> bool:
        self.samples.append(sample)
        return True


def wait_for(condition, timeout: float = 20.0) -> None:
    event = threading.Event()
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        event.wait(0.01)


@pytest.fixture
def sessions():
    endpoint = loopback_endpoint()
    a = zenoh.open(zconfig.peer_config([], [endpoint]))
    b = zenoh.open(zconfig.peer_config([endpoint], []))
    yield a, b
    b.close()
    a.close()


def test_unix_stamps_are_mapped_to_the_robots_clock(sessions):
    controller, bridge = sessions
    ns = new_namespace()
    link = MocapLink(controller, ns, simulated=False)
    try:
        captured = time.time() - 0.02  # 20 ms ago, on the bridge's UNIX clock
        payload = encode_mocap(MocapSample(captured, 1.0, 2.0, 0.5))
        wait_for(lambda: bridge.put(mocap_key(ns), payload) or link.received > 0)
        rig = SimpleNamespace(t=50.0, estimator=Estimator())
        assert link.deliver(rig) >= 1
        sample = rig.estimator.samples[0]
        # 20 ms before the robot's now (50 s), give or take the time the test took.
        assert 49.9 < sample.t < 50.0 - 0.019
        assert (sample.x, sample.y, sample.theta) == (1.0, 2.0, 0.5)
        assert link.deliver(rig) == 0  # handed over once
    finally:
        link.close()


def test_bad_payloads_are_counted_and_dropped(sessions):
    controller, bridge = sessions
    ns = new_namespace()
    link = MocapLink(controller, ns, simulated=True)
    try:
        bad = json.dumps({"version": 1, "t": 0, "x": "far", "y": 0, "theta": 0})
        wait_for(lambda: bridge.put(mocap_key(ns), bad) or link.invalid > 0)
        rig = SimpleNamespace(t=1.0, estimator=Estimator())
        assert link.deliver(rig) == 0 and link.received == 0
    finally:
        link.close()


def test_the_stand_in_publishes_the_truth_and_the_link_hears_it_in_simulated_time(sessions):
    controller, viewer = sessions
    ns = new_namespace()
    heard = []
    subscriber = viewer.declare_subscriber(mocap_key(ns), heard.append)
    faults = MocapFaults(dropout_every_s=0.0, outlier_probability=0.0)
    link = MocapLink(controller, ns, simulated=True, standin=MocapStandIn(faults, seed=1))
    try:
        # Readiness: the viewer's subscriber hears the controller's session before the 100
        # samples go out (published earlier, they would be lost, not late).
        wait_for(lambda: controller.put(mocap_key(ns), b"probe") or len(heard) > 0)
        heard.clear()
        rig = SimpleNamespace(t=0.0, truth=None, estimator=Estimator())
        for k in range(100):
            rig.t = 3.0 + 0.01 * k
            rig.truth = SimpleNamespace(x=0.1 * rig.t, y=0.0, theta=0.0)
            link.capture(rig)
        wait_for(lambda: link.received >= 100 and len(heard) >= 100)
        link.deliver(rig)
        stamps = [s.t for s in rig.estimator.samples]
        assert min(stamps) >= 3.0 and max(stamps) <= rig.t - faults.latency_s + 1e-9
        assert all(abs(s.x - 0.1 * s.t) < 0.005 for s in rig.estimator.samples)
        assert link.stats()["captured"] >= link.received
    finally:
        subscriber.undeclare()
        link.close()


# --- two hosts, two clocks (issue 23) -----------------------------------------------------------

PERIOD_S = 0.01
EPOCH = 1_765_958_400.0
"""The controller host's wall clock when the rig's clock reads 0."""


class TwoHosts:
    """A robot driving straight at 0.5 m/s under a capture system on another host, in virtual
    time: the controller's wall clock (what ``time.time()`` says in the link) and the capture
    host's, ``skew`` seconds behind it. Odometry is exact; the fused estimate is real."""

    def __init__(self, session, monkeypatch, skew_s: float, seed: int = 3) -> None:
        self.wall = EPOCH
        self.skew_s = skew_s
        self.rng = random.Random(seed)
        monkeypatch.setattr(mocap_link, "time", SimpleNamespace(time=lambda: self.wall))
        self.link = MocapLink(session, new_namespace(), simulated=False)
        self.rig = SimpleNamespace(t=0.0, estimator=FusedPose())
        self.rig.estimator.reset((0.0, 0.0, 0.0), 0.0)

    def run(self, seconds: float) -> list[str]:
        """Periods of ``seconds``: a capture 20 to 40 ms old arrives each; the pose sources."""
        sources = []
        for _ in range(round(seconds / PERIOD_S)):
            self.rig.t += PERIOD_S
            self.wall += PERIOD_S
            self.rig.estimator.fusion.advance(self.rig.t, (0.5 * self.rig.t, 0.0, 0.0))
            age = self.rng.uniform(0.02, 0.04)
            captured = self.wall - age - self.skew_s  # on the capture host's clock
            pose = MocapSample(captured, 0.5 * (self.rig.t - age), 0.0, 0.0)
            payload = encode_mocap(pose)
            self.link._on_sample(
                SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda p=payload: p))
            )
            self.link.deliver(self.rig)
            sources.append(self.rig.estimator.source)
        return sources

    @property
    def stats(self) -> dict:
        return self.rig.estimator.stats()


@pytest.fixture
def lone_session():
    session = zenoh.open(zconfig.peer_config([], []))
    yield session
    session.close()


@pytest.mark.parametrize("skew_s", [5.0, -5.0])
def test_a_capture_host_5_s_off_is_fused_on_the_estimated_offset(lone_session, monkeypatch, skew_s):
    hosts = TwoHosts(lone_session, monkeypatch, skew_s)
    sources = hosts.run(3.0)
    stats = hosts.stats
    # Before issue 23, 5 s behind: every pose late, none fused; 5 s ahead: fused at the newest
    # state, the latency unaccounted for. Now: the offset is estimated and taken off.
    assert stats["late"] == 0 and stats["accepted"] >= 0.95 * len(sources), stats
    assert sources[-1] == "fused" and sources.count("fused") >= 0.95 * len(sources)
    offset = hosts.link.telemetry()["mocap_clock_offset_s"]
    assert skew_s + 0.02 <= offset <= skew_s + 0.021  # the skew plus the least latency seen
    assert hosts.link.stats()["clock_offset_s"] == offset and not hosts.link.fallen_back


def test_clocks_that_agree_are_left_alone(lone_session, monkeypatch):
    hosts = TwoHosts(lone_session, monkeypatch, 0.0)
    hosts.run(1.0)
    assert hosts.link.clock.correction_s() == 0.0  # 20 ms: latency, not skew
    assert hosts.stats["accepted"] >= 95


def test_a_clock_step_falls_back_to_odometry_visibly_and_recovers(
    lone_session, monkeypatch, caplog
):
    """The capture host's clock steps back 5 s (an NTP step): the running minimum still holds
    the old offset, so every pose maps 5 s too early and is late. The link warns and steers by
    odometry (``pose_source`` says so) until the old minima leave the window, then fuses."""
    hosts = TwoHosts(lone_session, monkeypatch, 0.0)
    assert hosts.run(1.0)[-1] == "fused"
    hosts.skew_s = 5.0
    with caplog.at_level(logging.WARNING, logger=mocap_link.__name__):
        stepped = hosts.run(2.0)
    assert hosts.link.fallen_back and hosts.link.fallbacks == 1
    assert "steering by odometry" in caplog.text
    assert stepped[-1] == "odometry" and stepped.count("odometry") > len(stepped) / 2
    hosts.run(mocap_link.CLOCK_WINDOW_S)  # the old offset ages out of the minimum
    assert not hosts.link.fallen_back and "arrive in time again" in caplog.text
    assert hosts.run(1.0)[-1] == "fused"
    assert 5.02 <= hosts.link.telemetry()["mocap_clock_offset_s"] <= 5.021
