"""Faults: planning workers and instances killed mid-query, the router restarted, the controller
losing its service, its sensors (NaN, silence), the robot tipping over, the estop.

The Zenoh tests run real processes on loopback behind ``balancebot router`` (a port chosen at run
time): a planning service with two workers (the fake planner of fake_planners.py, which plans
real scenarios with the real planner) and ``balancebot control`` on the dynamic simulator. Each
test has a cluster of its own, since most of them kill a part of it: none depends on another's
order or outcome, and ``-k`` selects any. They wait on messages (telemetry, health replies, a
log file's growth), never on the clock. The sensor, tip-over and estop
tests of the control loop itself run in this process, on the simulator and on the fake rcpy.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import replace
from pathlib import Path

import pytest
import zenoh
from repo_paths import FAKE_RCPY
from service_helpers import fake, wait_gone, wait_health
from zenoh_fixtures import ServiceProcess, loopback_endpoint, new_namespace, start_service

from balancebot.controller.control.cascade import ControllerState
from balancebot.controller.mission.runner import FINAL_STATES, MissionRunner, MissionState
from balancebot.controller.node.telemetry_log import read_telemetry
from balancebot.controller.sim.rig import SimRig
from balancebot.errors import BalanceBotError
from balancebot.evaluation.tasks import TaskOptions
from balancebot.interface import plan_request
from balancebot.interface.plan import Waypoint
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient

WAIT_S = 60.0
HOLD_S = 1.5
"""Robot time the controller is watched holding its position without a service, s."""
HOLD_RADIUS_M = 0.05
"""How far the robot may wander over the last half second of that, m."""


def xy(message: dict) -> tuple[float, float]:
    return message["pose_true"]["x"], message["pose_true"]["y"]


class Router:
    """``balancebot router`` on one loopback endpoint, which can be killed and started again."""

    def __init__(self) -> None:
        self.endpoint = loopback_endpoint()
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        command = [sys.executable, "-m", "balancebot.cli.main", "router", "--listen", self.endpoint]
        self.proc = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        line = self.proc.stderr.readline()
        assert "routing on" in line, line + self.proc.stderr.read()

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.proc.stderr.close()

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGINT)
        assert self.proc.wait(30) == 0
        self.proc.stderr.close()


class Telemetry:
    """Every NS/robot/telemetry message heard, decoded, with a condition to wait on."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self.messages: list[dict] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(f"{namespace}/robot/telemetry", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.messages.append(json.loads(sample.payload.to_bytes()))
            self._cond.notify_all()

    def wait_for(self, predicate, what: str, after: int = 0) -> int:
        """The index of the first message from ``after`` on for which ``predicate`` holds."""
        with self._cond:
            found = self._cond.wait_for(
                lambda: any(predicate(m) for m in self.messages[after:]), WAIT_S
            )
            assert found, f"no telemetry with {what}; last: {self.messages[-1:]}"
            return next(i for i in range(after, len(self.messages)) if predicate(self.messages[i]))

    def state(self, state: str, after: int = 0) -> int:
        return self.wait_for(lambda m: m["state"] == state, f"state {state}", after)

    def close(self) -> None:
        self._sub.undeclare()


class Cluster:
    """A router, a client in a namespace of its own, and the current planning service."""

    def __init__(self) -> None:
        self.router = Router()
        config = zconfig.build_config(mode="client", connect=[self.router.endpoint])
        self.client = PlannerClient(config, new_namespace())
        self.service = self.start_service()

    def start_service(self, expect_instances: int = 1) -> ServiceProcess:
        return start_service(
            self.router.endpoint,
            self.client.namespace,
            self.client,
            workers=2,
            expect_instances=expect_instances,
        )

    def kill_service(self) -> None:
        os.kill(self.service.proc.pid, signal.SIGKILL)
        self.service.proc.wait()
        wait_gone(self.service.health["worker_pids"])


@pytest.fixture
def cluster():
    world = Cluster()
    yield world
    try:
        status = world.service.stop()
    finally:
        world.client.close()
        world.router.stop()
    assert status == 0, world.service.stderr()


@pytest.fixture
def controller(cluster):
    """``balancebot control`` driving seed-gates-x10 for many laps, and its telemetry."""
    telemetry = Telemetry(cluster.client.session, cluster.client.namespace)
    log = Path(tempfile.mkstemp(prefix="control-", suffix=".log")[1])
    command = [sys.executable, "-m", "balancebot.cli.main", "control", "seed-gates-x10"]
    command += ["--connect", cluster.router.endpoint, "--listen", "tcp/127.0.0.1:0"]
    command += ["--namespace", cluster.client.namespace, "--laps", "50", "--json"]
    # The summary (with the whole plan) goes to a file: a pipe would fill and block the exit.
    with tempfile.TemporaryFile() as out, log.open("wb") as err:
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=out, stderr=err)
        proc.out = out
        telemetry.state("driving")
        yield proc, telemetry
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(30)
    telemetry.close()


# --- the planning service ------------------------------------------------------------------------


def test_a_worker_killed_mid_query_gives_an_error_within_the_timeout(cluster):
    client, pid = cluster.client, cluster.service.proc.pid
    wait_health(client, pid, lambda h: h["ready"] == 2)
    with tempfile.TemporaryDirectory() as folder:
        handles = [client.plan(fake("hold", time_limit_s=20.0, dir=folder)) for _ in range(2)]
        # Each busy worker marks its arrival with a file named by its pid.
        wait_health(client, pid, lambda h: len(list(Path(folder).glob("arrived-*"))) == 2)
        victim = int(sorted(Path(folder).glob("arrived-*"))[0].name.split("-")[1])
        os.kill(victim, signal.SIGKILL)
        # The killed worker's query ends (answered) while the other one is still held.
        wait_health(client, pid, lambda h: any(x.done() for x in handles))
        first = _outcome(next(h for h in handles if h.done()))
        Path(folder, "release").touch()
        outcomes = [_outcome(h) for h in handles]
    assert first == "INTERNAL" and sorted(outcomes) == ["INTERNAL", "ok"], outcomes
    after = wait_health(client, pid, lambda h: h["ready"] == 2)["worker_pids"]
    assert victim not in after
    assert client.plan(fake("echo")).result()["scenario"] == "fake-echo"


def _outcome(handle) -> str:
    try:
        handle.result()
    except NoReply:
        return "no reply"
    except BalanceBotError as exc:
        return str(exc.code)
    return "ok"


def test_an_instance_killed_mid_query_is_answered_by_another(cluster):
    client = cluster.client
    other = cluster.start_service(expect_instances=2)
    try:
        with tempfile.TemporaryDirectory() as folder:
            handles = [client.plan(fake("hold", time_limit_s=20.0, dir=folder)) for _ in range(2)]
            victim = next(h for h in handles if h.instance == other.instance)
            wait_health(client, other.proc.pid, lambda h: h["busy"] == 1)
            os.kill(other.proc.pid, signal.SIGKILL)
            other.proc.wait()
            # Zenoh closes the dead instance's query at once; the client asks the other one.
            wait_health(client, cluster.service.proc.pid, lambda h: h["busy"] == 2)
            Path(folder, "release").touch()
            assert [_outcome(h) for h in handles] == ["ok", "ok"]
        assert victim.asked == (other.instance, cluster.service.instance)
        wait_gone(other.health["worker_pids"])
    finally:
        other.stop()


# --- the controller and the network ------------------------------------------------------------


def test_the_controller_holds_in_place_without_its_service_and_drives_on(cluster, controller):
    _, telemetry = controller
    cluster.kill_service()
    held = telemetry.state("holding")
    t_held = telemetry.messages[held]["t"]
    # HOLD_S of robot time holding, then the service comes back.
    end = telemetry.wait_for(lambda m: m["t"] >= t_held + HOLD_S, "the hold's end", held)
    holding = telemetry.messages[held : end + 1]
    assert all(m["state"] == "holding" for m in holding)
    assert max(abs(m["pitch"]) for m in holding) < 0.2
    # It may roll on a little while it brakes; then it stands still.
    settled = [xy(m) for m in holding if m["t"] >= t_held + HOLD_S - 0.5]
    assert max(math.dist(p, settled[0]) for p in settled) <= HOLD_RADIUS_M
    assert math.dist(settled[-1], xy(holding[0])) <= 0.3
    cluster.service = cluster.start_service()
    telemetry.state("driving", after=end)


def test_a_restarted_router_is_rejoined_by_service_controller_and_client(cluster, controller):
    proc, telemetry = controller
    client = cluster.client
    cluster.router.kill()
    cluster.router.start()
    # The client reconnects to its configured endpoint on its own: telemetry flows again...
    heard = len(telemetry.messages)
    telemetry.wait_for(lambda m: True, "telemetry after the restart", after=heard)
    # ... and the service is found again, by its liveliness token and its health reply.
    wait_health(client, cluster.service.proc.pid, lambda h: h["ready"] == 2)
    assert client.selector.wait_until(lambda ids: cluster.service.instance in ids, WAIT_S)
    plan = client.plan(plan_request.build_request("seed-gates-x10", time_limit_s=5.0)).result()
    assert plan["scenario"] == "seed-gates-x10"
    last = telemetry.messages[-1]
    assert last["state"] in ("driving", "holding") and proc.poll() is None
    telemetry.state("driving", after=heard)


def test_the_estop_disarms_the_controller_process(cluster, controller):
    proc, telemetry = controller
    heard = len(telemetry.messages)
    cluster.client.session.put(f"{cluster.client.namespace}/robot/estop", b'{"version": 1}')
    stopped = telemetry.messages[telemetry.state("estopped", after=heard)]
    assert (stopped["duty_left"], stopped["duty_right"]) == (0.0, 0.0)
    assert stopped["controller"] == "disarmed"
    assert proc.wait(WAIT_S) == 3
    proc.out.seek(0)
    summary = json.loads(proc.out.read())
    assert summary["estopped"] is True and summary["state"] == "estopped"


def _grown(path: Path, times: int) -> None:
    """Wait until ``path`` has grown ``times`` times (each growth a flush of the log)."""
    size, seen = path.stat().st_size if path.exists() else 0, 0
    deadline = threading.Event()
    timer = threading.Timer(WAIT_S, deadline.set)
    timer.start()
    try:
        while seen < times:
            assert not deadline.wait(0.01), f"{path} grew {seen} of {times} times"
            now = path.stat().st_size if path.exists() else 0
            seen, size = seen + (now > size), max(now, size)
    finally:
        timer.cancel()


def test_the_telemetry_log_survives_a_sigkill_of_the_controller(cluster, tmp_path):
    """``balancebot control --log``, killed with SIGKILL: the MCAP file reads back, with every
    message flushed before the kill (a message heard, then three flushes, is on disk)."""
    namespace = new_namespace()
    telemetry = Telemetry(cluster.client.session, namespace)
    path = tmp_path / "killed.mcap"
    command = [sys.executable, "-m", "balancebot.cli.main", "control", "seed-gates-x10"]
    command += ["--manual", "--connect", cluster.router.endpoint, "--listen", "tcp/127.0.0.1:0"]
    command += ["--namespace", namespace, "--log", str(path)]
    proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    try:
        heard = telemetry.wait_for(lambda m: m["t"] >= 2.0, "2 s of robot time")
        t_mark = telemetry.messages[heard]["t"]
        _grown(path, 3)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        telemetry.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    logged = read_telemetry(path)
    times = [m["t"] for m in logged]
    # 25 Hz of robot time from the first message on, with no gap, past the message heard.
    assert times == sorted(times) and max(b - a for a, b in itertools.pairwise(times)) <= 0.1
    assert times[-1] >= t_mark, f"last logged t {times[-1]:.2f} s, heard {t_mark:.2f} s"


# --- the control loop's own safety, in this process -----------------------------------------------

AHEAD = [Waypoint(0.0, 0.0, "start"), Waypoint(1.0, 0.0, "goal")]


def driving_runner() -> tuple[SimRig, MissionRunner]:
    """A dynamic rig driving a 1 m straight plan, a quarter second in."""
    options = TaskOptions()
    rig = SimRig("dynamic", options.profile, seed=0, robot=options.robot, record=False)
    rig.start()
    runner = MissionRunner(rig, options)
    runner.set_plan(AHEAD)
    for i in range(25):
        runner.step(i * rig.dt)
    assert runner.state == MissionState.DRIVING and rig.controller.state == ControllerState.ARMED
    return rig, runner


@pytest.mark.parametrize("field", ["pitch_raw", "gyro_pitch", "gyro_yaw"])
def test_a_non_finite_sensor_sample_disarms_the_mission(field):
    rig, runner = driving_runner()
    step = rig.plant.step

    def broken(*args):
        return replace(step(*args), **{field: math.nan})

    rig.plant.step = broken
    for i in range(2):
        runner.step(1.0 + i * rig.dt)
    assert rig.controller.state == ControllerState.DISARMED
    assert rig.controller.duty.left == rig.controller.duty.right == 0.0
    assert not rig.plant.armed
    assert runner.state in FINAL_STATES


def test_a_tip_over_disarms_the_mission():
    rig, runner = driving_runner()
    rig.plant.push(dpitch_rate=15.0)  # a kick no balancer recovers from (8 rad/s it does)
    for i in range(200):
        runner.step(1.0 + i * rig.dt)
        if runner.state == MissionState.FALLEN:
            break
    assert runner.state == MissionState.FALLEN
    runner.step(3.0)
    assert not rig.plant.armed and rig.plant.drive_torques() == (0.0, 0.0)


def test_an_estop_disarms_the_mission_at_once():
    rig, runner = driving_runner()
    runner.estop("test")
    assert runner.state == MissionState.ESTOPPED and not rig.plant.armed
    runner.command(0.5, 0.0, 2.0)  # set-points after the estop change nothing
    runner.step(2.0)
    assert runner.state == MissionState.ESTOPPED
    assert rig.controller.duty.left == rig.controller.duty.right == 0.0


SILENCE_LIMIT_S = 10.0
"""Wall time the test waits for the motors to be freed after the IMU goes silent: the watchdog
frees them after ten control periods (0.1 s); the rest is room for a loaded machine. Without a
watchdog they are never freed (the IMU read blocks until the test resumes it)."""


@pytest.fixture
def rcpy(monkeypatch):
    def purge():
        for name in [n for n in sys.modules if n == "rcpy" or n.startswith("rcpy.")]:
            del sys.modules[name]

    purge()
    monkeypatch.syspath_prepend(str(FAKE_RCPY))
    import rcpy

    yield rcpy
    purge()


def test_a_silent_imu_frees_the_motors(rcpy):
    """The IMU stops answering mid-drive (a loose cable): the motors must not keep their last
    duty. ``RobotPlant.step`` blocks on the DMP read, so only a watchdog can notice."""
    from rcpy import _board
    from rcpy._board import ImuSample

    from balancebot.controller.control.odometry import OdometryParams
    from balancebot.controller.robot.params import ArmingRule, RobotPlantParams
    from balancebot.controller.robot.plant import RobotPlant
    from balancebot.controller.robot.rig import RobotRig

    silent, resume = threading.Event(), threading.Event()

    def script(t: float) -> ImuSample:
        if t > 2.0:
            silent.set()
            resume.wait(WAIT_S)
        return ImuSample(tb=(math.pi - 0.02, 0.0, 0.0))

    _board.BOARD.imu_script = script
    params = RobotPlantParams(arming=ArmingRule(tip_first=False, saturation_time=math.inf))
    rig = RobotRig(RobotPlant(params), OdometryParams())
    rig.start()
    driver = threading.Thread(target=lambda: [rig.step(0.3, 0.0) for _ in range(400)], daemon=True)
    driver.start()
    try:
        assert silent.wait(WAIT_S), "the IMU script never went silent"
        driven = [ch for ch in _board.CHANNELS if _board.BOARD.mode[ch] == "duty"]
        assert driven and any(_board.BOARD.duty[ch] != 0.0 for ch in driven)
        assert _wait_free(_board.BOARD, driven, SILENCE_LIMIT_S), (
            f"the motors kept duties {[_board.BOARD.duty[ch] for ch in driven]} through "
            f"{SILENCE_LIMIT_S} s of IMU silence"
        )
    finally:
        resume.set()
        driver.join(WAIT_S)


def _wait_free(board, channels, limit_s: float) -> bool:
    """Whether every channel is in free spin (or at zero duty) within ``limit_s`` seconds."""
    expired = threading.Event()
    timer = threading.Timer(limit_s, expired.set)
    timer.start()
    try:
        while True:
            if all(board.mode[ch] != "duty" or board.duty[ch] == 0.0 for ch in channels):
                return True
            if expired.wait(0.005):
                return False
    finally:
        timer.cancel()
