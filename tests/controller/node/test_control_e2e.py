"""``balancebot control`` end to end: real ``serve`` and ``control`` processes on loopback.

Every process runs in its own process group; each test checks that none of them (nor the
service's workers) outlives it. Readiness is always a reply or a telemetry message, never a
sleep: the helpers wait on a condition with a deadline.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from argparse import Namespace
from pathlib import Path

import pytest
import zenoh
from repo_paths import FAKE_RCPY, REPO

from balancebot.cli.control import request_for
from balancebot.controller.node.telemetry_log import read_telemetry
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.transport.planner_client import PlannerClient

ROOT = REPO
SCENARIO = "seed-gates-x10"


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def group_alive(pgid: int) -> bool:
    """Whether any process is still in process group ``pgid`` (zombies excepted)."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[2]) == pgid:
            return True
    return False


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


class Procs:
    """Started subprocesses (own process groups), killed at teardown if still running."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.started: list[subprocess.Popen] = []

    def start(self, *args: str, env: dict | None = None) -> subprocess.Popen:
        n = len(self.started)
        with open(self.tmp / f"{n}.out", "wb") as out, open(self.tmp / f"{n}.err", "wb") as err:
            proc = subprocess.Popen(
                [sys.executable, "-m", "balancebot.cli.main", *args],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                start_new_session=True,
                env={**os.environ, **(env or {})},
                cwd=ROOT,
            )
        self.started.append(proc)
        return proc

    def output(self, proc) -> tuple[str, str]:
        n = self.started.index(proc)
        return (self.tmp / f"{n}.out").read_text(), (self.tmp / f"{n}.err").read_text()

    def finish(self, proc, timeout: float = 60.0) -> int:
        return proc.wait(timeout)

    def signal(self, proc, sig: int) -> None:
        os.killpg(proc.pid, sig)

    def close(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        for proc in self.started:
            wait_until(lambda p=proc: not group_alive(p.pid), 10.0, f"process group {proc.pid}")


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.close()


class Listener:
    """A peer that records the controller's telemetry and can publish to it.

    It listens, and the controller connects to it: the link is then up before the controller
    publishes anything, however short its run.
    """

    def __init__(self, namespace: str) -> None:
        self.namespace = namespace
        self.endpoint = free_endpoint()
        self.session = zenoh.open(zconfig.peer_config([], [self.endpoint]))
        self.messages: list[dict] = []
        self._cond = threading.Condition()
        self._sub = self.session.declare_subscriber(f"{namespace}/robot/telemetry", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.messages.append(json.loads(sample.payload.to_bytes()))
            self._cond.notify_all()

    def wait_for(self, predicate, timeout: float = 30.0, since: int = 0) -> int:
        """Index of the first message from ``since`` on that satisfies ``predicate``."""
        found: list[int] = []

        def match() -> bool:
            for i in range(since, len(self.messages)):
                if predicate(self.messages[i]):
                    found.append(i)
                    return True
            return False

        with self._cond:
            if not self._cond.wait_for(match, timeout):
                last = self.messages[-1] if self.messages else None
                raise AssertionError(f"no such telemetry within {timeout} s; last: {last}")
        return found[0]

    def put(self, topic: str, obj: dict) -> None:
        self.session.put(f"{self.namespace}/robot/{topic}", json.dumps(obj))

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


@pytest.fixture
def listeners():
    opened: list[Listener] = []

    def open_listener(namespace):
        opened.append(Listener(namespace))
        return opened[-1]

    yield open_listener
    for listener in opened:
        listener.close()


def start_service(procs: Procs, endpoint: str, namespace: str) -> subprocess.Popen:
    proc = procs.start("serve", "--listen", endpoint, "--namespace", namespace, "--workers", "1")
    config = zconfig.peer_config([endpoint], [])
    with zenoh.open(config) as session:
        client = PlannerClient(session, namespace)
        try:
            client.wait_for_service(1, timeout=90.0)
        finally:
            client.close()
    return proc


def namespace() -> str:
    return f"test-control-{uuid.uuid4().hex[:8]}"


def control_args(ns: str, *extra: str, connect: tuple[str, ...] = ()) -> list[str]:
    args = ["control", *extra, "--namespace", ns, "--listen", free_endpoint()]
    for endpoint in connect:
        args += ["--connect", endpoint]
    return args


def summary_of(procs: Procs, proc) -> dict:
    out, err = procs.output(proc)
    assert "Traceback" not in err, err
    return json.loads(out)


def test_a_mission_completes_and_its_log_reads_back(procs, listeners, tmp_path):
    ns, service_ep = namespace(), free_endpoint()
    start_service(procs, service_ep, ns)
    log = tmp_path / "run.mcap"
    listener = listeners(ns)
    control = procs.start(
        *control_args(ns, SCENARIO, connect=(service_ep, listener.endpoint)),
        *("--plant", "kinematic", "--rate", "0", "--log", str(log), "--json"),
    )
    listener.wait_for(lambda m: m["state"] == "driving")
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert (summary["state"], summary["fell"], summary["interrupted"]) == ("done", False, False)
    assert summary["laps_completed"] == summary["laps_by_plan"] == 1
    assert summary["gates_passed"] == 4
    assert summary["min_clearance_m"] > 0.0
    assert summary["plan"]["waypoints"][0]["kind"] == "start"
    logged = read_telemetry(log)
    assert len(logged) == summary["telemetry_messages"]
    assert logged[-1]["state"] == "done"
    driving = [m["t"] for m in logged if m["state"] == "driving"]
    assert max(b - a for a, b in itertools.pairwise(driving)) <= 0.05  # >= 20 Hz
    # The service's error reply ends the run at once, as one line (here: a wall across the
    # arena between start and goal; the command line refuses a bad time limit itself).
    walled = tmp_path / "walled.yaml"
    walled.write_text(
        "version: 1\nname: walled\narena: {xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0}\n"
        "robot: {max_width: 0.2}\nstart: {x: -0.7, y: 0.0}\ngoal: {x: 0.7, y: 0.0}\n"
        "obstacles:\n  - polygon: [[-0.05, -1.0], [0.05, -1.0], [0.05, 1.0], [-0.05, 1.0]]\n"
    )
    refused = procs.start(
        *control_args(ns, str(walled), "--plant", "kinematic", connect=(service_ep,))
    )
    assert procs.finish(refused) == 2
    _, err = procs.output(refused)
    assert "NO_VALID_PATH" in err.strip().splitlines()[-1] and "Traceback" not in err


def test_the_simulated_capture_system_is_fused_over_zenoh(procs, listeners):
    ns, service_ep = namespace(), free_endpoint()
    start_service(procs, service_ep, ns)
    listener = listeners(ns)
    control = procs.start(
        *control_args(ns, SCENARIO, connect=(service_ep, listener.endpoint)),
        *("--plant", "kinematic", "--rate", "0", "--json"),
        *("--mocap", "120", "--mocap-dropout-every", "0", "--mocap-outliers", "0.01"),
    )
    listener.wait_for(lambda m: m["state"] == "driving" and m["pose_source"] == "fused")
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert summary["state"] == "done" and summary["pose_source"] == "fused"
    mocap = summary["mocap"]
    assert mocap["received"] > 100 and mocap["accepted"] > 0.9 * mocap["received"]
    assert mocap["rejected"] >= 1  # the outliers
    assert max(abs(v) for v in summary["mean_diff"].values()) < 0.005
    assert summary["final_pose_error_m"] < 0.01
    driving = [m for m in listener.messages if m["state"] == "driving"]
    assert {"pose", "pose_odom", "pose_source"} <= set(driving[-1])
    # Simulated stamps are the rig's own clock: no offset to estimate (docs/interface.md).
    assert driving[-1]["mocap_clock_offset_s"] is None and mocap["clock_offset_s"] is None
    assert mocap["fallbacks"] == 0


def test_deadman_then_estop_over_zenoh(procs, listeners, tmp_path):
    ns = namespace()
    log = tmp_path / "manual.mcap"
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, SCENARIO, "--manual", "--plant", "kinematic", connect=(listener.endpoint,)
        ),
        *("--log", str(log), "--json"),
    )
    listener.wait_for(lambda m: m["state"] == "manual")
    for _ in range(200):  # 10 Hz set-points until the robot drives at them
        listener.put("cmd_vel", {"version": 1, "linear": 0.3, "angular": 0.0})
        try:
            listener.wait_for(lambda m: m["v"] > 0.28, timeout=0.1)
            break
        except AssertionError:
            continue
    moving = listener.wait_for(lambda m: m["v"] > 0.28, timeout=0.1)
    # No zero command is ever sent: only the deadman can stop the robot.
    listener.wait_for(lambda m: abs(m["v"]) < 0.005, timeout=10.0, since=moving)
    assert control.poll() is None
    for _ in range(50):
        listener.put("estop", {"version": 1})
        try:
            listener.wait_for(lambda m: m["state"] == "estopped", timeout=0.2)
            break
        except AssertionError:
            continue
    assert procs.finish(control) == 3
    summary = summary_of(procs, control)
    assert summary["estopped"] and summary["state"] == "estopped"
    assert read_telemetry(log)[-1]["state"] == "estopped"


def test_service_lost_holds_then_resumes(procs, listeners, tmp_path):
    ns, service_ep = namespace(), free_endpoint()
    service = start_service(procs, service_ep, ns)
    log = tmp_path / "hold.mcap"
    listener = listeners(ns)
    control = procs.start(
        *control_args(ns, SCENARIO, connect=(service_ep, listener.endpoint)),
        *("--plant", "kinematic", "--laps", "3", "--log", str(log), "--json", "--rate", "3"),
    )
    # Held at 1.25 laps: a resume must not count the gates ahead as passed.
    listener.wait_for(lambda m: m["state"] == "driving")
    listener.wait_for(
        lambda m: m["gates_passed"] >= 5 and m["plan_gates_passed"] >= 5, timeout=30.0
    )
    procs.signal(service, signal.SIGKILL)
    service.wait()
    wait_until(lambda: not group_alive(service.pid), 10.0, "the service's workers to stop")
    held = listener.wait_for(lambda m: m["state"] == "holding", timeout=15.0)
    still = listener.wait_for(lambda m: abs(m["v"]) < 0.01, timeout=10.0, since=held)
    pose = listener.messages[still]["pose_odom"]
    start_service(procs, service_ep, ns)
    resumed = listener.wait_for(lambda m: m["state"] == "driving", timeout=60.0, since=still)
    holding = listener.messages[still:resumed]
    assert all(m["state"] == "holding" for m in holding)
    assert all(abs(m["pose_odom"]["x"] - pose["x"]) < 0.01 for m in holding)
    moving = listener.wait_for(lambda m: m["v"] > 0.1, timeout=10.0, since=resumed)
    # The plan counts no gate the robot has not passed (it may have passed one braking into
    # the hold, which its resumed reference then counts); main counted the next lap's.
    at_hold, going = listener.messages[still], listener.messages[moving]
    assert at_hold["plan_gates_passed"] <= going["plan_gates_passed"] <= at_hold["gates_passed"]
    assert going["plan_laps"] <= at_hold["laps"] and going["laps"] == at_hold["laps"]
    passed = at_hold["gates_passed"]
    listener.wait_for(lambda m: m["gates_passed"] > passed, timeout=20.0, since=moving)
    procs.signal(control, signal.SIGINT)
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert summary["interrupted"] and summary["state"] == "driving"
    # The plan counts a gate as its reference passes it, the pose as the robot does: together.
    assert abs(summary["gates_by_plan"] - summary["gates_passed"]) <= 1
    assert summary["laps_by_plan"] <= summary["laps"] + 1
    states = [m["state"] for m in read_telemetry(log)]
    assert states.index("holding") < len(states) - 1 - states[::-1].index("driving")


def test_the_log_survives_sigkill(procs, listeners, tmp_path):
    ns = namespace()
    log = tmp_path / "killed.mcap"
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, SCENARIO, "--manual", "--plant", "kinematic", connect=(listener.endpoint,)
        ),
        *("--log", str(log)),
    )
    first = listener.wait_for(lambda m: m["state"] == "manual")
    t0 = listener.messages[first]["t"]
    listener.wait_for(lambda m: m["t"] > t0 + 1.5, since=first)
    procs.signal(control, signal.SIGKILL)
    control.wait()
    logged = read_telemetry(log)
    assert logged and all(m["state"] == "manual" for m in logged)
    assert logged[-1]["t"] > t0 + 0.5  # at least one flush reached the disk before the kill


def test_no_service_is_one_clear_line(procs):
    control = procs.start(
        *control_args(namespace(), SCENARIO, connect=(free_endpoint(),)),
        *("--plant", "kinematic", "--plan-timeout", "2", "--json"),
    )
    assert procs.finish(control) == 2
    out, err = procs.output(control)
    lines = err.strip().splitlines()
    assert "no planning service answered" in lines[-1] and "Traceback" not in err
    assert json.loads(out)["error"]["code"] == "TIMEOUT"


def test_the_robot_plant_needs_rcpy(procs):
    control = procs.start(*control_args(namespace(), SCENARIO, "--manual", "--plant", "robot"))
    assert procs.finish(control) == 2
    _, err = procs.output(control)
    assert "rcpy" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_the_robot_plant_on_the_fake_rcpy_publishes_no_truth(procs, listeners):
    ns = namespace()
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, SCENARIO, "--manual", "--plant", "robot", "--json", connect=(listener.endpoint,)
        ),
        env={"PYTHONPATH": os.pathsep.join([str(FAKE_RCPY), os.environ.get("PYTHONPATH", "")])},
    )
    i = listener.wait_for(lambda m: m["state"] == "manual")
    message = listener.messages[i]
    assert message["pose_true"] is None and message["duty_left"] == 0.0
    procs.signal(control, signal.SIGTERM)
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert summary["interrupted"] and summary["odometry_drift_m"] is None


def test_a_shipped_scenario_goes_by_name_only_as_shipped():
    scenario = load_scenario(SCENARIO)
    args = Namespace(
        scenario=SCENARIO,
        laps=None,
        margin=0.0,
        planner="astar",
        time_limit=1.0,
        seed=0,
        objective="length",
    )
    assert request_for(args, scenario)["scenario_name"] == SCENARIO
    assert "clearance_m" not in request_for(args, scenario)["options"]
    request = request_for(replace_args(args, margin=0.05), scenario)
    assert request["scenario_name"] == SCENARIO
    assert request["options"]["clearance_m"] == pytest.approx(0.05)
    assert request_for(replace_args(args, laps=3), scenario)["scenario"]["laps"] == 3
    assert "scenario_name" in request_for(replace_args(args, laps=scenario.laps), scenario)


def replace_args(args: Namespace, **changes) -> Namespace:
    return Namespace(**{**vars(args), **changes})


def test_a_full_disk_stops_the_log_not_the_robot(procs, listeners):
    ns = namespace()
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, SCENARIO, "--manual", "--plant", "kinematic", connect=(listener.endpoint,)
        ),
        *("--log", "/dev/full", "--json"),
    )
    listener.wait_for(lambda m: m["state"] == "manual")
    wait_until(lambda: "logging stopped" in procs.output(control)[1], 30.0, "the log's failure")
    heard = len(listener.messages)
    listener.wait_for(lambda m: True, since=heard + 25)  # a second more of telemetry
    assert control.poll() is None
    procs.signal(control, signal.SIGINT)
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert summary["interrupted"] and summary["state"] == "manual"
    _, err = procs.output(control)
    said = [line for line in err.splitlines() if "/dev/full" in line]
    assert len(said) == 1 and "No space left" in said[0], err


@pytest.mark.parametrize("bad", ["bad/*", "a//b"])
def test_a_bad_namespace_is_refused_before_anything_opens(procs, tmp_path, bad):
    log = tmp_path / "never.mcap"
    control = procs.start(
        "control", SCENARIO, "--manual", "--plant", "kinematic", "--namespace", bad,
        *("--listen", "tcp/127.0.0.1:0", "--log", str(log), "--json"),
    )  # fmt: skip
    assert procs.finish(control, timeout=60.0) == 2
    out, err = procs.output(control)
    assert json.loads(out)["error"]["field"] == "--namespace" and "Traceback" not in err
    assert not log.exists()  # nothing opened, so nothing is left unfinalised
