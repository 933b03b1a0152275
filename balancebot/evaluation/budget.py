"""``balancebot bench control``: the real-time budget of what the robot runs each period.

The controller's own loop (:class:`~balancebot.controller.node.loop.ControlLoop`) runs the
robot's rig (:class:`~balancebot.controller.robot.rig.RobotRig`: cascade and odometry on the
real :class:`~balancebot.controller.robot.plant.RobotPlant`) on a stand-in cape
(:mod:`~balancebot.controller.robot.standin`), with the mission runner and its tracker driving
a square plan, telemetry encoded and published on Zenoh over loopback and written to an MCAP
log. The loop times each period (``controller/node/timing.py``): CPU time of the loop thread,
and wall time, both without the IMU read, where the robot waits for its DMP sample (and where
the stand-in steps its model; its CPU time is counted apart and taken off). Nothing is
compiled: the robot's install has no numba, and the run fails if anything outside it
(``controller/robot/install.py``) was imported.

Links (``link``): ``ok``, a router on loopback with a subscriber counting the telemetry;
``stalled``, the same router stopped with SIGSTOP once the first message has arrived, so the
TCP link fills and stops draining (a Wi-Fi link that died without closing); ``none``, no peer
at all. A stalled link must only drop telemetry, never slow the loop.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import zenoh

from balancebot.controller.mission.options import TaskOptions, nominal_odometry
from balancebot.controller.mission.runner import MissionRunner
from balancebot.controller.node.loop import ControlLoop
from balancebot.controller.node.timing import LoopTiming
from balancebot.controller.robot.install import foreign_modules
from balancebot.controller.robot.metrics import RobotMetrics
from balancebot.controller.robot.params import ArmingRule, RobotPlantParams
from balancebot.controller.robot.plant import RobotPlant
from balancebot.controller.robot.rig import RobotRig
from balancebot.controller.robot.standin import StandInCape
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.arrival import ArrivingPlan, circle_plan
from balancebot.interface.keys import telemetry_key
from balancebot.interface.plan import Waypoint
from balancebot.model.params import default_robot
from balancebot.transport import zconfig

LINKS = ("ok", "stalled", "none")
TRACKERS = ("rtr", "pursuit")
"""The trackers that drive a waypoint plan (the square has no timed trajectory to follow)."""
SQUARE_SIDE_M = 1.0
LAP_S = 12.0
"""Robot seconds RTR needs for one lap of the square at the default speed (a bound)."""
LINK_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class BudgetOptions:
    """What ``bench control`` runs.

    seconds: robot seconds of driving (after arming and calibration), s.
    link: ``ok``, ``stalled`` or ``none``.
    tracker: the mission's tracker. realtime: pace the stand-in at the DMP's 100 Hz (else as
    fast as the loop goes). log: write the MCAP telemetry log (to a temporary file).
    plan_laps: instead of the square, a timed plan of this many laps arrives through the plan
    fetch once the robot balances (:mod:`balancebot.evaluation.arrival`), driven by the
    trajectory tracker.
    controller: the balance controller, ``cascade`` or ``lqr``.
    """

    seconds: float = 30.0
    link: str = "ok"
    tracker: str = "rtr"
    realtime: bool = False
    log: bool = True
    plan_laps: int | None = None
    controller: str = "cascade"


def percentiles(values: list[float]) -> dict:
    """Median, p99 (nearest rank) and max of ``values``, in milliseconds."""
    ordered = sorted(values)
    rank = max(0, math.ceil(0.99 * len(ordered)) - 1)
    return {
        "median": statistics.median(ordered) * 1e3,
        "p99": ordered[rank] * 1e3,
        "max": ordered[-1] * 1e3,
    }


def square_plan(laps: int) -> list:
    """A plan of ``laps`` counter-clockwise 1 m squares from the origin."""
    corners = [(SQUARE_SIDE_M, 0.0), (SQUARE_SIDE_M, SQUARE_SIDE_M), (0.0, SQUARE_SIDE_M)]
    points = [(0.0, 0.0)] + [*corners, (0.0, 0.0)] * laps
    return [Waypoint(float(x), float(y), "turn") for x, y in points]


def run_budget(options: BudgetOptions) -> dict:
    """Run the robot's loop for ``options.seconds`` of driving; the ``--json`` object."""
    if options.link not in LINKS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"unknown link {options.link!r}: use one of {LINKS}", "link"
        )
    namespace = f"bench-control-{uuid.uuid4().hex[:8]}"
    with _link(options.link, namespace) as (config, counter, stall):
        loop = _build_loop(options)
        log_dir = tempfile.TemporaryDirectory(prefix="bench-control-")
        with log_dir:
            log_path = str(Path(log_dir.name) / "telemetry.mcap") if options.log else None
            stall.arm(loop)
            try:
                loop.run(
                    config=config,
                    listen=[],
                    namespace=namespace,
                    request=None if options.plan_laps is None else {"version": 1},
                    plan_timeout_s=LINK_TIMEOUT_S,
                    log_path=log_path,
                )
            finally:
                loop.rig.plant.close()
        received = counter.count
    return _report(options, loop, received, stall.stalled_at)


def _build_loop(options: BudgetOptions) -> ControlLoop:
    robot = default_robot()
    # The stand-in is held upright for the arming gesture: no need to lay it down first.
    params = RobotPlantParams(arming=ArmingRule(tip_first=False))
    cape = StandInCape(robot, params, realtime=options.realtime)
    plant = RobotPlant(params, rcpy=cape.modules())
    rig = RobotRig(plant, nominal_odometry(robot, "gyro"), controller=options.controller)
    tracker = options.tracker if options.plan_laps is None else "trajectory"
    task = TaskOptions(tracker=tracker, heading="gyro", robot=robot, controller=options.controller)
    runner = MissionRunner(rig, task)
    planner = None
    if options.plan_laps is None:
        runner.set_plan(square_plan(laps=math.ceil(options.seconds / LAP_S) + 1))
    else:
        planner = ArrivingPlan(circle_plan(options.plan_laps, runner.limits), lambda: rig.ready)
    return ControlLoop(
        planner=planner,
        rig=rig,
        runner=runner,
        metrics=RobotMetrics(runner),
        rate=0.0,
        stop=threading.Event(),
        simulated=False,
        max_time_s=options.seconds,
        timing=LoopTiming(rig.dt, 1.0, record=True, excluded_cpu=lambda: cape.model_cpu_s),
    )


def _report(options: BudgetOptions, loop: ControlLoop, received: int, stalled_at) -> dict:
    samples = loop.timing.samples or []
    if not samples:
        raise BalanceBotError.of(ErrorCode.INTERNAL, "the loop ran no period")
    foreign = foreign_modules()
    runner = loop.runner
    result = {
        "ok": not foreign and not runner.rig.fallen,
        "period_cpu_ms": percentiles([cpu for cpu, _ in samples]),
        "period_wall_ms": percentiles([wall for _, wall in samples]),
        "periods": len(samples),
        "link": options.link,
        "tracker": runner.options.tracker,
        "controller": options.controller,
        "realtime": options.realtime,
        "log": options.log,
        "telemetry": {"published": loop.published, "received": received},
        "missed_periods": loop.timing.missed,
        "state": str(runner.state),
        "fell": runner.rig.fallen,
        "driven_length_m": loop.metrics.driven_length_m,
        "laptop_imports": foreign,
        "python": sys.version.split()[0],
        "machine": os.uname().machine,
    }
    if options.plan_laps is not None:
        result["plan_arrival"] = _arrival(options.plan_laps, loop, samples)
    if stalled_at is not None:
        stalled = samples[stalled_at:]
        result["stalled"] = {
            "periods": len(stalled),
            "period_cpu_ms": percentiles([cpu for cpu, _ in stalled]) if stalled else None,
            "period_wall_ms": percentiles([wall for _, wall in stalled]) if stalled else None,
        }
    return result


def _arrival(laps: int, loop: ControlLoop, samples: list) -> dict:
    """The period the plan arrived in (its CPU and wall time, ms), and the worst CPU and wall
    time from the half second before it (the fetch's thread reads the reply then) to a second
    after (the tracker's first periods)."""
    k = loop.plan_period
    track = loop.runner.track
    arrived = samples[k] if k is not None and k < len(samples) else None
    around = samples[max(0, k - 50) : k + 100] if arrived is not None else []
    return {
        "laps": laps,
        "rows": None if track is None else len(track.t),
        "period_cpu_ms": None if arrived is None else arrived[0] * 1e3,
        "period_wall_ms": None if arrived is None else arrived[1] * 1e3,
        "around_max_cpu_ms": max((c for c, _ in around), default=0.0) * 1e3,
        "around_max_wall_ms": max((w for _, w in around), default=0.0) * 1e3,
    }


class _Counter:
    """Counts telemetry messages a subscriber receives."""

    def __init__(self) -> None:
        self.count = 0
        self.first = threading.Event()

    def __call__(self, _sample) -> None:
        self.count += 1
        self.first.set()


class _Stall:
    """Stops the router with SIGSTOP once the first telemetry message got through."""

    def __init__(self, router: subprocess.Popen | None, counter: _Counter) -> None:
        self.router = router
        self.counter = counter
        self.stalled_at: int | None = None
        """Periods run when the router was stopped (None: never stopped)."""
        self._thread: threading.Thread | None = None

    def arm(self, loop: ControlLoop) -> None:
        if self.router is None:
            return

        def stall() -> None:
            if self.counter.first.wait(LINK_TIMEOUT_S) and not loop.stop.is_set():
                os.kill(self.router.pid, signal.SIGSTOP)
                self.stalled_at = len(loop.timing.samples or ())

        self._thread = threading.Thread(target=stall, name="stall", daemon=True)
        self._thread.start()

    def release(self) -> None:
        if self.router is not None and self.stalled_at is not None:
            os.kill(self.router.pid, signal.SIGCONT)
            self.router = None


@contextmanager
def _link(link: str, namespace: str) -> Iterator[tuple[zenoh.Config, _Counter, _Stall]]:
    """The controller's Zenoh config for ``link``, the subscriber's counter and the stall."""
    counter = _Counter()
    if link == "none":
        yield zconfig.peer_config([], None), counter, _Stall(None, counter)
        return
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = _start_router(endpoint)
    stall = _Stall(router if link == "stalled" else None, counter)
    try:
        with zenoh.open(zconfig.build_config(mode="client", connect=[endpoint])) as session:
            subscriber = session.declare_subscriber(telemetry_key(namespace), counter)
            try:
                yield zconfig.peer_config([endpoint], None), counter, stall
            finally:
                stall.release()
                subscriber.undeclare()
    finally:
        stall.release()
        router.send_signal(signal.SIGINT)
        try:
            router.wait(10.0)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start_router(endpoint: str) -> subprocess.Popen:
    router = subprocess.Popen(
        [sys.executable, "-m", "balancebot.cli.main", "router", "--listen", endpoint],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = router.stderr.readline()
    if "routing on" not in line:
        router.kill()
        router.wait()
        raise BalanceBotError.of(ErrorCode.INTERNAL, f"the router did not start: {line.strip()}")
    threading.Thread(target=router.stderr.read, daemon=True).start()  # keep its pipe drained
    return router
