"""The controller process: a rig (simulated or the real robot), the mission runner and the
control loop on a Zenoh session, assembled from parsed options. ``balancebot control`` parses the
command line and calls :func:`run_controller`; this module holds everything after that.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.mission.guard import GuardModes, MissionGuard
from balancebot.controller.mission.options import TaskOptions, nominal_odometry
from balancebot.controller.mission.pose_score import estimator_stats, pose_source
from balancebot.controller.mission.report import MissionMetrics
from balancebot.controller.mission.runner import MissionRunner, MissionState
from balancebot.controller.node.loop import ControlLoop
from balancebot.controller.robot.metrics import RobotMetrics
from balancebot.controller.sim.mocap import MocapFaults, MocapStandIn
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import check_namespace
from balancebot.scenario.model import Scenario

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class NodeSetup:
    """How the controller process runs.

    plant: ``dynamic``, ``kinematic`` or ``robot``.
    rate: simulated seconds per wall second (0: as fast as possible); the robot runs at 1.
    max_time_s: seconds of driving (robot time) before it stops if not done; None: no limit.
    manual: no plan, ``cmd_vel`` only.
    listen: Zenoh endpoints it listens on (for the log line).
    namespace: the key-expression prefix.
    plan_timeout_s: seconds to get the plan.
    log_path: the MCAP telemetry log, or None.
    guard: the collision monitor's modes, for driving by hand and on the plan.
    mocap: the simulator's motion capture (published on NS/robot/mocap), or None.
    """

    plant: str
    rate: float
    max_time_s: float | None
    manual: bool
    listen: Sequence[str]
    namespace: str
    plan_timeout_s: float
    log_path: str | None
    guard: GuardModes = field(default_factory=GuardModes)
    mocap: MocapFaults | None = None


@dataclass
class ControllerRun:
    """A finished run of the controller process: what :meth:`summary` reports."""

    scenario: Scenario
    setup: NodeSetup
    loop: ControlLoop
    wall_s: float

    @property
    def failed(self) -> bool:
        """The mission did not succeed (a stop by signal is the user's, not a failure)."""
        return not self.loop.interrupted and not self.summary(tracker="")["ok"]

    def summary(self, *, tracker: str) -> dict:
        return summary(self.setup, self.scenario, self.loop, self.wall_s, tracker)


def run_controller(
    scenario: Scenario, options: TaskOptions, setup: NodeSetup, config, request: dict | None
) -> ControllerRun:
    """Drive ``scenario`` until the mission ends, a signal stops it or it fails; the motors are
    disarmed on every way out. A bad namespace is refused before anything is opened."""
    check_namespace(setup.namespace)
    rig = make_rig(setup.plant, scenario, options)
    # After RobotPlant: importing rcpy installs handlers of its own.
    stop = stop_on_signals(rig)
    runner = make_runner(rig, scenario, options, setup)
    metrics = make_metrics(setup.plant, scenario, runner)
    if options.world is not None and setup.plant != "robot":
        from balancebot.controller.sim.world import WorldEvents

        told = []  # the loop, once made: the simulator's events reach the controller too

        def changed(world: Scenario) -> None:
            metrics.world_changed(world)
            if told:
                told[0].world_is(world, "the world changed (a simulator event)")

        runner.world = WorldEvents(options.world, scenario, on_change=changed)
    request = with_battery(request, battery_reading(rig))
    loop = ControlLoop(
        rig=rig,
        runner=runner,
        metrics=metrics,
        rate=0.0 if setup.plant == "robot" else setup.rate,
        stop=stop,
        simulated=setup.plant != "robot",
        max_time_s=setup.max_time_s,
        scenario=scenario,
        mocap=None if setup.mocap is None else MocapStandIn(setup.mocap, options.seed),
    )
    if options.world is not None and setup.plant != "robot":
        told.append(loop)
    began = time.monotonic()
    try:
        loop.run(
            config=config,
            listen=setup.listen,
            namespace=setup.namespace,
            request=request,
            plan_timeout_s=setup.plan_timeout_s,
            log_path=setup.log_path,
        )
    finally:
        rig.plant.disarm()
        if hasattr(rig.plant, "close"):
            rig.plant.close()
    return ControllerRun(scenario, setup, loop, time.monotonic() - began)


def battery_reading(rig) -> float:
    """The voltage the robot reads at rest before it asks for a plan, V (NaN: none)."""
    plant = rig.plant
    volts = getattr(plant, "battery_voltage", None)  # the simulators
    if volts is None:
        volts = getattr(plant, "battery_v", math.nan)  # the robot: rcpy's ADC
    return float(volts)


def with_battery(request: dict | None, volts: float) -> dict | None:
    """``request`` asking for limits at ``volts`` (``options.battery_v``, docs/interface.md),
    unless it names a voltage already or the reading is missing or out of the wire's range
    (then the service assumes the nominal; the battery watch slows the trajectory if need be)."""
    from balancebot.controller.control.battery_watch import planning_voltage
    from balancebot.interface.plan import BATTERY_V_RANGE

    if request is None or "battery_v" in request.get("options", {}):
        return request
    lo, hi = BATTERY_V_RANGE
    if not (math.isfinite(volts) and lo <= volts <= hi):
        LOG.warning("battery reading %s V: the plan assumes the nominal voltage", volts)
        return request
    volts = planning_voltage(volts)
    return {**request, "options": {**request.get("options", {}), "battery_v": volts}}


def make_rig(plant_name: str, scenario: Scenario, options: TaskOptions):
    """The rig for ``plant_name``. The simulators are imported only here, so the controller on
    the robot never loads them (nor numba, their compiler)."""
    start = (scenario.start.x, scenario.start.y, scenario.start.theta)
    if plant_name == "robot":
        from balancebot.controller.robot.plant import RcpyUnavailable, RobotPlant
        from balancebot.controller.robot.rig import RobotRig

        try:
            plant = RobotPlant()
        except RcpyUnavailable as exc:
            raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, str(exc), "--plant") from None
        odometry = nominal_odometry(options.robot, options.heading)
        return RobotRig(
            plant,
            odometry,
            start_pose=start,
            estimator=FusedPose(),
            controller=options.controller,
        )
    from balancebot.controller.sim.rig import SimRig

    return SimRig(
        plant_name,
        options.profile,
        seed=options.seed,
        robot=options.robot,
        odometry=nominal_odometry(options.robot, options.heading),
        start_pose=start,
        record=False,
        estimator=FusedPose(),  # odometry alone until NS/robot/mocap brings poses
        controller=options.controller,
    )


def make_runner(rig, scenario: Scenario, options: TaskOptions, setup: NodeSetup) -> MissionRunner:
    """The mission runner of ``rig``. Its drive limits are the controller's own model's, the
    report's robot (:func:`balancebot.model.limits.derive_limits`), as on the board: a world
    file's robot is the simulator's truth, which the controller cannot know (with it, a replan
    timed for the nominal robot was refused as beyond a heavier world's limits)."""
    from balancebot.model.limits import derive_limits

    return MissionRunner(
        rig,
        options,
        manual=setup.manual,
        guard=MissionGuard(scenario, setup.guard),
        limits=derive_limits(),
    )


def make_metrics(plant_name: str, scenario: Scenario, runner: MissionRunner):
    """The summary's running totals: scored against the truth and the scenario's geometry on the
    simulators (shapely, laptop only); from odometry and plan progress on the robot."""
    return RobotMetrics(runner) if plant_name == "robot" else MissionMetrics(scenario)


def stop_on_signals(rig) -> threading.Event:
    """Set by the first SIGINT or SIGTERM; a second one disarms and ends the process at once."""
    stop = threading.Event()

    def handler(signum, _frame):
        if stop.is_set():
            rig.plant.disarm()
            os._exit(128 + signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def summary(setup: NodeSetup, scenario: Scenario, loop, wall_s: float, tracker: str) -> dict:
    """The mission's JSON summary: outcome, laps, lengths, clearance, pitch, drift, the plan."""
    runner, rig, plan = loop.runner, loop.rig, loop.plan
    started = runner.started_at
    end = runner.finished_at if runner.finished_at is not None else rig.t
    metrics = loop.metrics.summary()
    traj = None if plan is None else plan.get("trajectory")
    scored = runner.guard.summary(started, rig.dt)
    result = {
        "ok": False,
        "scenario": scenario.name,
        "plant": setup.plant,
        "planner": None if plan is None else plan.get("planner"),
        "tracker": tracker,
        "state": str(runner.state),
        "interrupted": loop.interrupted,
        "timed_out": loop.timed_out,
        "fell": runner.state == MissionState.FALLEN,
        "estopped": runner.state == MissionState.ESTOPPED,
        "laps_requested": scenario.laps,
        "laps_by_plan": runner.laps,
        "gates_by_plan": runner.gates_passed,
        **scored,
        "duration_s": 0.0 if started is None else end - started,
        # To the stop at the goal; driving by hand (no goal), the scorer's: to the first stop
        # after the last gate.
        "mission_time_s": _mission_time(runner) or scored.get("mission_time_s"),
        "planned_time_s": None if traj is None else traj.get("duration_s"),
        "objective": None if plan is None else plan.get("objective", "length"),
        "planned_length_m": None if plan is None else plan.get("length_m"),
        **metrics,
        "contact": loop.metrics.contact,
        **loop.pose_score.to_json(),
        "pose_source": pose_source(rig),
        "mocap": {**loop.mocap_stats, **estimator_stats(rig)},
        "realtime_factor": rig.realtime_factor,
        "sim_rate": rig.t / wall_s if wall_s > 0 else None,
        "telemetry_messages": loop.published,
        "loop": loop.timing.summary(),
        "replan": None if loop.replanner is None else loop.replanner.policy.log.summary(),
        "log": setup.log_path,
        "battery": None if runner.battery_watch is None else runner.battery_watch.summary(),
        "effort": None if runner.effort_watch is None else runner.effort_watch.summary(),
        "events": [] if runner.world is None else list(runner.world.applied),
        "plan": plan,
    }
    if setup.plant == "robot":
        result["odometry_drift_m"] = None
    result["ok"] = _succeeded(result, setup.manual, bool(scenario.gates), runner.at_goal)
    return result


def _mission_time(runner: MissionRunner) -> float | None:
    """Start of driving to the stop at the goal, s (None unless the mission got there)."""
    if runner.state != MissionState.DONE or runner.started_at is None:
        return None
    return runner.finished_at - runner.started_at


def _succeeded(result: dict, manual: bool, gates: bool, at_goal: bool = True) -> bool:
    """Every lap driven as observed (laps counted at the gates: the true path's on the
    simulators, the pose scorer's on the robot, never the plan's own progress), the goal
    reached (not a trajectory run out ``overtime_s`` short of it), with no fall, estop,
    contact, wrong-way pass (scored from the pose, docs/interface.md Gate scoring), time-out or
    interruption; by hand: no fall, estop, contact or wrong-way pass."""
    failed = result["fell"] or result["estopped"] or result["contact"]
    failed = failed or bool(result.get("wrong_way"))
    if manual:
        return not failed
    laps = result["laps_requested"] if gates else 0
    laps_done = result["laps_completed"] >= laps
    done = result["state"] == str(MissionState.DONE) and at_goal
    stopped = result["timed_out"] or result["interrupted"]
    return laps_done and done and not failed and not stopped
