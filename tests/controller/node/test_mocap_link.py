"""The controller's NS/robot/mocap link on loopback: clocks, the stand-in's publisher, bad input."""

from __future__ import annotations

import json
import threading
import time
from types import SimpleNamespace

import pytest
import zenoh
from zenoh_fixtures import loopback_endpoint, new_namespace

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
