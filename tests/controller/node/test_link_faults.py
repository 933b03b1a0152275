"""The robot's Wi-Fi, faulted: latency and jitter, a bandwidth cap, a stall, resets and a
partition that heals, between the controller and the router everything else uses.

The secured network of configs/zenoh-secure/ (TLS, access control) on loopback: a router, a
planning service, and the test's own ``teleop`` and ``operator`` sessions on the router's side;
``balancebot control`` on the dynamic simulator (real time, ``--rate 1``) reaches the router
only through a :class:`~fault_relay.FaultRelay`. What the controller did is read back from its
own MCAP log (``--log``), which the link cannot touch: each message has the robot time, the wall
``stamp``, the age of the last ``cmd_vel`` and the references the period applied. The bounds
are generous for a loaded machine; the measured figures are printed (``pytest -s``) and listed
in docs/security.md.
"""

from __future__ import annotations

import itertools
import json
import tempfile
import threading
import time
from pathlib import Path

import pytest
import zenoh
from fault_relay import FaultRelay
from link_checks import between, deadman_stop, drift, figure, last_arrival, loop_timing
from secure_network import (
    CMD_VEL,
    ESTOP,
    NS,
    SECURE,
    TELEMETRY,
    WAIT_S,
    SecureRouter,
    identity_config,
    line_scenario,
    make_home,
    rss_bytes,
    start_child,
    stop_child,
)

from balancebot.controller.node.telemetry_log import read_telemetry
from balancebot.transport.planner_client import PlannerClient

SPEED = 0.3
"""m/s the test drives at by cmd_vel."""
CMD_PERIOD_S = 0.05
DEADMAN_S = 0.5
"""The controller's deadman (MissionParams.deadman_s)."""
SLACK_S = 0.15
"""Room for a loaded machine on every wall-clock bound."""
MAX_GAP_S = 0.25
"""Longest the loop may go without a logged message (it logs at 25 Hz: 0.04 s)."""


class Watch:
    """The telemetry the operator hears (through the relay and the router), with arrival times."""

    def __init__(self, session: zenoh.Session) -> None:
        self.messages: list[dict] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(TELEMETRY, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        message = json.loads(sample.payload.to_bytes())
        message["received"] = time.time()
        with self._cond:
            self.messages.append(message)
            self._cond.notify_all()

    def wait_for(self, predicate, what: str, after: float = 0.0) -> dict:
        """The first message received after ``after`` (wall time) for which ``predicate`` holds."""

        def found():
            return next((m for m in self.messages if m["received"] > after and predicate(m)), None)

        with self._cond:
            assert self._cond.wait_for(lambda: found() is not None, WAIT_S), f"no telemetry {what}"
            return found()

    def close(self) -> None:
        self._sub.undeclare()


class Driver:
    """``cmd_vel`` from the teleop session every CMD_PERIOD_S while on."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.last_sent: float | None = None
        self._on = threading.Event()
        self._quit = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        payload = json.dumps({"version": 1, "linear": SPEED, "angular": 0.0}).encode()
        while not self._quit.is_set():
            if self._on.is_set():
                self.session.put(CMD_VEL, payload)
                self.last_sent = time.time()
            self._quit.wait(CMD_PERIOD_S)

    def drive(self, on: bool = True) -> None:
        self._on.set() if on else self._on.clear()

    def close(self) -> None:
        self._quit.set()
        self._thread.join(5)


class Network:
    """The router, the service and the router-side sessions, in a folder with the certificates."""

    def __init__(self, home: Path) -> None:
        self.home = make_home(home)
        line_scenario(home, 2.5)
        self.router = SecureRouter(home)
        self.sessions = {
            who: zenoh.open(identity_config(home, who, self.router.endpoint))
            for who in ("teleop", "operator")
        }
        args = ["serve", "--mode", "client", "--zenoh-config", str(SECURE / "service.json5")]
        args += ["--connect", self.router.endpoint, "--workers", "1"]
        self.service = start_child(home, args, home / "serve.log")
        self.planner = PlannerClient(self.sessions["operator"], NS)
        self.planner.wait_for_service(1, WAIT_S)

    def close(self) -> None:
        self.planner.close()
        assert stop_child(self.service) == 0, (self.home / "serve.log").read_text()
        for session in self.sessions.values():
            session.close()
        self.router.stop()


@pytest.fixture(scope="module")
def network():
    with tempfile.TemporaryDirectory(prefix="link-faults-") as home:
        world = Network(Path(home))
        yield world
        world.close()


class Controller:
    """``balancebot control`` connected through ``relay``, with its log and its telemetry."""

    def __init__(self, network: Network, relay: FaultRelay, *args: str) -> None:
        self.home = network.home
        self.log = Path(tempfile.mkstemp(prefix="control-", suffix=".mcap", dir=self.home)[1])
        self.out = self.log.with_suffix(".json")
        command = ["control", *args, "--zenoh-config", str(SECURE / "controller.json5")]
        command += ["--connect", relay.endpoint, "--log", str(self.log), "--json"]
        self.stderr = self.log.with_suffix(".stderr")
        with self.out.open("wb") as out:  # the summary holds the plan: no pipe to fill
            self.proc = start_child(self.home, command, self.stderr, stdout=out)
        self.watch = Watch(network.sessions["operator"])

    def logged(self) -> list[dict]:
        """The log so far (the controller flushes it every 0.5 s)."""
        return read_telemetry(self.log)

    def logged_until(self, stamp: float) -> list[dict]:
        """The log, once it holds a message stamped after ``stamp`` (wall time)."""
        deadline = time.monotonic() + WAIT_S
        while True:
            messages = self.logged() if self.log.stat().st_size else []
            if messages and messages[-1]["stamp"] >= stamp:
                return messages
            assert self.proc.poll() is None or messages, self.stderr.read_text()
            assert time.monotonic() < deadline, f"the log never reached {stamp}"
            time.sleep(0.1)

    def summary(self) -> dict:
        return json.loads(self.out.read_text())

    def close(self) -> int:
        status = stop_child(self.proc)
        self.watch.close()
        return status


@pytest.fixture
def relay(network):
    link = FaultRelay(network.router.port, scheme="tls", seed=1)
    yield link
    link.close()


@pytest.fixture
def manual(network, relay):
    """A controller in manual mode behind ``relay``, balancing, heard by the operator, and a
    teleop driver."""
    controller = Controller(network, relay, "line.yaml", "--manual")
    driver = Driver(network.sessions["teleop"])
    try:
        controller.watch.wait_for(lambda m: m["state"] == "manual", "from the controller")
        yield controller, driver
    finally:
        driver.close()
        controller.close()


def drive_then(driver: Driver, controller: Controller, seconds: float) -> None:
    """Drive until the controller has obeyed (the operator hears v_ref at the command) and
    ``seconds`` more."""
    driver.drive()
    controller.watch.wait_for(lambda m: m["v_ref"] >= SPEED - 1e-6, "driving at the command")
    time.sleep(seconds)


def check_loop(fault: str, window: list[dict]) -> None:
    timing = loop_timing(window)
    figure(
        fault,
        loop_max_gap_s=timing.max_gap_s,
        loop_max_slip_s=timing.max_slip_s,
        rate=timing.rate,
        max_abs_pitch=timing.max_abs_pitch,
    )
    assert not timing.fell
    assert timing.max_gap_s <= MAX_GAP_S and timing.max_slip_s <= MAX_GAP_S
    assert timing.rate >= 0.85
    # Well inside the 0.85 rad tip-over: a hold brakes from the trajectory's 1.3 m/s, leaning
    # back up to the velocity loop's 0.35 rad set-point limit.
    assert timing.max_abs_pitch < 0.45


def check_deadman(fault: str, messages: list[dict]) -> None:
    arrived = last_arrival(messages)
    stop = deadman_stop(messages, SPEED, arrived)
    figure(
        fault,
        deadman_engaged_s=stop.engaged_s,
        deadman_ref_zero_s=stop.zero_s,
        robot_stopped_s=stop.stopped_s,
    )
    # Engaged within the deadman and a control period of the last arrival.
    assert stop.engaged_s <= DEADMAN_S + 0.01 + SLACK_S
    # The reference then brakes at the slew limit (1 m/s^2) to zero.
    assert stop.zero_s <= DEADMAN_S + SPEED / 1.0 + 0.04 + SLACK_S


# --- faults while driving by hand -----------------------------------------------------------


def test_latency_and_jitter(manual, relay):
    controller, driver = manual
    relay.set(latency_s=0.15, jitter_s=0.03)
    began = time.time()
    drive_then(driver, controller, 1.0)
    driver.drive(False)
    ended = driver.last_sent
    messages = controller.logged_until(ended + 2.0)
    check_loop("latency 150+-30 ms", between(messages, began, ended + 2.0))
    arrived = last_arrival(messages)
    figure("latency 150+-30 ms", last_cmd_vel_delay_s=arrived - ended)
    assert arrived - ended >= 0.15 - 0.03 - 0.01  # the relay did delay it
    check_deadman("latency 150+-30 ms", messages)


def test_a_bandwidth_cap_below_the_telemetry_rate(manual, relay):
    controller, driver = manual
    began = time.time()
    relay.set(bandwidth_bps=4000.0)
    rss_before = rss_bytes(controller.proc.pid)
    driver.drive()
    time.sleep(4.0)
    driver.drive(False)
    ended = driver.last_sent
    messages = controller.logged_until(ended + 2.0)
    rss_after = rss_bytes(controller.proc.pid)
    check_loop("bandwidth 4 kB/s", between(messages, began, ended + 2.0))
    check_deadman("bandwidth 4 kB/s", messages)
    produced = len(between(messages, began, ended))
    heard = [m for m in controller.watch.messages if began <= m["stamp"] <= ended]
    age = max((m["received"] - m["stamp"] for m in heard), default=float("nan"))
    figure(
        "bandwidth 4 kB/s",
        telemetry_heard=len(heard),
        telemetry_made=produced,
        max_telemetry_age_s=age,
        rss_growth_mb=(rss_after - rss_before) / 2**20,
    )
    assert rss_after - rss_before < 16 * 2**20


def test_a_stall(manual, relay):
    controller, driver = manual
    began = time.time()
    drive_then(driver, controller, 0.5)
    relay.stall()
    stalled = time.time()
    time.sleep(2.0)
    relay.stall(False)
    resumed = time.time()
    messages = controller.logged_until(resumed)
    during = between(messages, stalled, resumed)
    check_loop("stall 2 s", between(messages, began, resumed))
    check_deadman("stall 2 s", during)
    # cmd_vel sent during the stall arrives after it: the robot obeys again.
    controller.watch.wait_for(lambda m: m["v_ref"] >= SPEED - 1e-6, "driving again", resumed)
    driver.drive(False)


def test_resets(manual, relay):
    controller, driver = manual
    began = time.time()
    drive_then(driver, controller, 0.5)
    connections = relay.accepted
    assert relay.reset() >= 2
    reset_at = time.time()
    back = controller.watch.wait_for(lambda m: True, "after the reset", reset_at)
    obeys = controller.watch.wait_for(lambda m: m["v_ref"] >= SPEED - 1e-6, "driving", reset_at)
    driver.drive(False)
    messages = controller.logged_until(obeys["stamp"])
    figure(
        "reset", reconnected_s=back["received"] - reset_at, obeys_again_s=obeys["stamp"] - reset_at
    )
    assert relay.accepted > connections
    check_loop("reset", between(messages, began, obeys["stamp"]))
    gap = between(messages, reset_at, obeys["stamp"])
    if any(m["cmd_vel_age_s"] > DEADMAN_S for m in gap):  # the reconnection outlasted it
        check_deadman("reset", gap)


def test_an_estop_sent_during_latency_disarms_in_time(network, relay):
    latency, jitter = 0.2, 0.02
    controller = Controller(network, relay, "line.yaml", "--manual")
    try:
        controller.watch.wait_for(lambda m: m["state"] == "manual", "from the controller")
        relay.set(latency_s=latency, jitter_s=jitter)
        sent = time.time()
        network.sessions["operator"].put(ESTOP, b'{"version": 1}')
        assert controller.proc.wait(WAIT_S) == 3
        stopped = next(m for m in controller.logged() if m["state"] == "estopped")
        delay = stopped["stamp"] - sent
        figure("estop under latency 200+-20 ms", estop_to_disarm_s=delay)
        assert stopped["controller"] == "disarmed"
        assert (stopped["duty_left"], stopped["duty_right"]) == (0.0, 0.0)
        assert latency - jitter - 0.01 <= delay <= latency + jitter + 0.05 + SLACK_S
    finally:
        controller.close()


# --- a partition during a mission -----------------------------------------------------------

PARTITION_S = 5.0
"""Longer than the controller's lease (3 s, controller.json5): the session is lost for good."""


def test_a_partition_during_a_mission_holds_and_heals(network, relay):
    controller = Controller(network, relay, "line.yaml")
    try:
        controller.watch.wait_for(lambda m: m["state"] == "driving" and m["t"] >= 1.0, "driving")
        connections = relay.accepted
        relay.partition()
        cut = time.time()
        rss = [rss_bytes(controller.proc.pid)]
        while time.time() < cut + PARTITION_S:
            time.sleep(0.25)
            rss.append(rss_bytes(controller.proc.pid))
        relay.heal()
        healed = time.time()
        back = controller.watch.wait_for(lambda m: True, "after the heal", healed)
        assert controller.proc.wait(WAIT_S) == 0, controller.stderr.read_text()
        summary, messages = controller.summary(), controller.logged()
    finally:
        controller.close()
    held = next(m for m in between(messages, cut, healed) if m["state"] == "holding")
    holding = [m for m in between(messages, held["stamp"], healed)]
    driving = next(m for m in messages if m["stamp"] > healed and m["state"] == "driving")
    # Settled once it has braked to a stop (from the trajectory's speed, over a second).
    stopped = next(m["stamp"] for m in holding if abs(m["v"]) < 0.05)
    settled = [m for m in holding if m["stamp"] >= stopped]
    heard = [m for m in controller.watch.messages if cut <= m["stamp"] <= healed]
    times = [m["t"] for m in messages]
    figure(
        "partition 5 s",
        hold_after_s=held["stamp"] - cut,
        reconnected_after_heal_s=back["received"] - healed,
        driving_after_heal_s=driving["stamp"] - healed,
        hold_drift_m=drift(settled),
        rss_growth_mb=(max(rss) - rss[0]) / 2**20,
        telemetry_heard_of_partition=len(heard),
        telemetry_made_in_partition=len(between(messages, cut, healed)),
        log_max_t_gap_s=max(b - a for a, b in itertools.pairwise(times)),
    )
    # It holds (the service is lost to it) within the health check's timeout and period.
    assert held["stamp"] - cut <= 1.0 + 0.5 + 0.04 + SLACK_S + 0.5
    assert all(m["state"] == "holding" for m in holding)
    assert drift(settled) <= 0.05
    assert max(rss) - rss[0] < 16 * 2**20
    # The link was lost and opened anew; the mission then finished.
    assert relay.accepted > connections
    assert summary["state"] == "done" and not summary["fell"]
    # The telemetry of the partition was dropped, not queued for the heal.
    assert len(heard) <= 5
    # The log has every period, partition or not: 25 Hz of robot time, start to end.
    assert max(b - a for a, b in itertools.pairwise(times)) <= 0.04 + 1e-6
    assert messages[-1]["state"] == "done"
    check_loop("partition 5 s", between(messages, cut - 1.0, healed + 1.0))
