"""The loop of ``balancebot control``: one control period per pass, paced, on a Zenoh session.

Each pass takes the inputs (estop first, then the latest ``cmd_vel``, the plan when it comes,
the service's health), steps the :class:`MissionRunner`, records the metrics and publishes the
telemetry when it is due. A simulated robot waits, unstepped, until the plan arrives (so the run
does not depend on how long the service took), and then runs ``rate`` simulated seconds per wall
second; the real robot is paced by its IMU. On the way out, normal or not, the last telemetry
message is published, the log finalised and the session closed, each even if another failed
(a log that fails, disk full, is said once and stops; the loop never stops for it). Around each
period the :class:`~balancebot.controller.node.mocap_link.MocapLink` hands the external poses
that arrived to the rig's estimator, and (``mocap``, a simulated plant) publishes the
stand-in's captures. While a replan is out a simulated robot keeps to the wall clock
(:meth:`ControlLoop._lockstep`), so a replan's latency costs it what it costs the robot.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading
import time
from pathlib import Path

import zenoh

from balancebot.controller.mission.plan_intake import PreparedPlan, prepare_plan
from balancebot.controller.mission.pose_score import PoseScore
from balancebot.controller.mission.replan import Replanner
from balancebot.controller.mission.report import telemetry_message
from balancebot.controller.mission.runner import MissionState
from balancebot.controller.node.link import READ_SWITCH_S, ControlLink, HealthMonitor, PlanFetch
from balancebot.controller.node.mocap_link import MocapLink
from balancebot.controller.node.plan_share import PlanShare
from balancebot.controller.node.telemetry_log import TelemetryLog
from balancebot.controller.node.timing import LoopTiming
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import telemetry_key
from balancebot.interface.telemetry import encode_message
from balancebot.scenario.arena_update import ArenaState
from balancebot.transport import zconfig

TELEMETRY_PERIOD_S = 0.04
"""Telemetry goes out when this much wall time or robot time has passed (25 Hz in each)."""
IDLE_WAIT_S = 0.01
"""Seconds between passes while a simulated robot waits for its plan."""
MAX_LAG_S = 0.25
"""A loop this far behind its pace starts afresh from now instead of sprinting to catch up."""
REPLAN_TIMEOUT_S = 2.0
"""Seconds a replan may take, retries included, before it counts as refused (driving on)."""
REST_REPLAN_TIMEOUT_S = 10.0
"""The same for a replan asked at rest (the robot stands on its stop while it waits)."""

logger = logging.getLogger(__name__)


class Pace:
    """Holds robot time to ``rate`` simulated seconds per wall second (0: never waits)."""

    def __init__(self, rate: float, stop) -> None:
        self.rate = rate
        self.stop = stop
        self._anchor: tuple[float, float] | None = None

    def reset(self) -> None:
        self._anchor = None

    def wait(self, t: float) -> None:
        if self.rate <= 0.0:
            return
        now = time.monotonic()
        if self._anchor is None:
            self._anchor = (now, t)
            return
        delay = self._anchor[0] + (t - self._anchor[1]) / self.rate - now
        if delay > 0.0:
            self.stop.wait(delay)
        elif delay < -MAX_LAG_S:
            self._anchor = (now, t)


class ControlLoop:
    """Runs the mission of ``runner`` on ``rig`` until it is finished or ``stop`` is set."""

    def __init__(
        self,
        *,
        rig,
        runner,
        metrics,
        rate: float,
        stop,
        simulated: bool,
        max_time_s: float | None = None,
        scenario=None,
        mocap=None,
        timing: LoopTiming | None = None,
        planner=None,
    ) -> None:
        self.rig = rig
        self.planner = planner
        """The planning service's client; None: the link's (a stand-in for benchmarks)."""
        self.plan_period: int | None = None
        """The recorded period (``timing.samples`` index) in which the plan arrived."""
        self.scenario = scenario
        """The Scenario driven, shared with viewers on NS/robot/plan (None: not shared)."""
        self._share: PlanShare | None = None
        self.mocap = mocap
        """The simulator's capture stand-in, or None."""
        self.pose_score = PoseScore()
        self.mocap_stats: dict = {}
        self.max_time_s = max_time_s
        self.runner = runner
        self.metrics = metrics
        self.stop = stop
        self.simulated = simulated
        self.pace = Pace(rate, stop)
        # The robot is paced by its DMP at one robot second per wall second.
        self.timing = timing or LoopTiming(rig.dt, rate if simulated else 1.0)
        self.plan: dict | None = None
        self.interrupted = False
        self.timed_out = False
        self.published = 0
        self._monitor: HealthMonitor | None = None
        self._last_wall = -float("inf")
        self._last_t = -float("inf")
        self._said = ""
        self._references = (0.0, 0.0)
        self._published_state = None
        self.replanner = None
        """The :class:`~balancebot.controller.mission.replan.Replanner` of a timed gate plan."""
        self._request = None
        self.arena = ArenaState()
        """The arena updates of this scenario heard on NS/arena/update."""
        self._mocap_link: MocapLink | None = None

    def run(
        self, *, config, listen, namespace: str, request, plan_timeout_s: float, log_path
    ) -> None:
        # Every resource is closed on every way out, each even if closing another failed.
        with contextlib.ExitStack() as resources:
            log = _open_log(log_path, namespace)
            if log is not None:
                resources.callback(log.close)
            session = zconfig.open_session(config, what="the controller's Zenoh session")
            resources.callback(_close, session)
            link = ControlLink(session, namespace)
            resources.callback(link.close)
            if self.scenario is not None:
                self._share = PlanShare(session, namespace, self.scenario, log)
                resources.callback(self._share.close)
            mocap = MocapLink(session, namespace, simulated=self.simulated, standin=self.mocap)
            resources.callback(mocap.close)
            self._mocap_link = mocap
            logger.info(
                f"balancebot control: telemetry on {telemetry_key(namespace)} "
                f"(listen: {', '.join(listen) or 'Zenoh default'}; "
                f"connect: {', '.join(zconfig.endpoints(config, 'connect')) or 'none'})"
            )
            try:
                fetch = None
                self._request = request
                if request is not None:
                    where = ", ".join(zconfig.endpoints(config, "connect")) or "no endpoint"
                    fetch = PlanFetch(
                        self.planner or link.planner(),
                        request,
                        plan_timeout_s,
                        time.monotonic(),
                        where,
                        prepare=self.prepare,
                    )
                self._drive(link, log, fetch, mocap)
            finally:
                # The last message first: stopping the health thread may wait for its query.
                self._publish(link, log, force=True)
                self.mocap_stats = mocap.stats()
                if self._monitor is not None:
                    self._monitor.stop()
                self.published = link.published

    def _drive(self, link: ControlLink, log, fetch: PlanFetch | None, mocap: MocapLink) -> None:
        runner, rig = self.runner, self.rig
        rig.start()
        while not self.stop.is_set():
            now = time.monotonic()
            self.timing.begin(rig.t)
            fetch = self._inputs(link, fetch, now)
            self._say()
            if (
                self.simulated
                and self.plan is None
                and runner.state == MissionState.WAITING_FOR_PLAN
            ):
                self._publish(link, log)
                self.pace.reset()
                self.timing.reset()
                self.stop.wait(IDLE_WAIT_S)
                continue
            mocap.deliver(rig)
            self._references = runner.step(now)
            mocap.capture(rig)
            self.metrics.add(rig)
            self.pose_score.add_rig(rig)
            self._publish(link, log)
            self._timed()
            self._lockstep()
            if runner.finished:
                self._say()
                return
            if self._out_of_time():
                self.timed_out = True
                logger.info(
                    f"balancebot control: no end after {self.max_time_s:g} s of driving; stopping"
                )
                return
            self.pace.wait(rig.t)
        self.interrupted = True
        logger.info("balancebot control: stopping")

    def _lockstep(self) -> None:
        """While a replan is out, a simulated robot lives no more robot time than the wall
        time that has passed since it was asked: a simulator faster than real time (``--rate``
        above 1, or 0) waits for the answer as a real robot would drive on meanwhile, at one
        robot second per wall second (and the Replanner swaps an answer in no sooner, in robot
        time, than it took in wall time). Without it a replan costs the simulated robot
        ``rate`` times what it costs the robot. The pace and the timing start afresh after."""
        out = None if self.replanner is None else self.replanner.out_since
        if not self.simulated or out is None:
            return
        asked_t, asked_wall = out
        ahead = (self.rig.t - asked_t) - (time.monotonic() - asked_wall)
        if ahead > 0.0:
            self.stop.wait(ahead)
            self.pace.reset()
            self.timing.reset()

    def _timed(self) -> None:
        self.timing.end(self.rig.plant)
        warning = self.timing.warning()
        if warning is not None:
            logger.info(f"balancebot control: {warning}")

    def _out_of_time(self) -> bool:
        started = self.runner.started_at
        return (
            self.max_time_s is not None
            and started is not None
            and self.rig.t - started > self.max_time_s
        )

    def _inputs(self, link: ControlLink, fetch: PlanFetch | None, now: float):
        runner = self.runner
        if link.inbox.estop.is_set():
            runner.estop("estop received")
        command = link.inbox.take_command()
        if command is not None:
            runner.command(*command)
        if link.inbox.take_resume():
            runner.resume()
        if fetch is not None and not runner.waypoints:  # also while an operator has taken over
            plan = fetch.poll(now)
            if plan is not None:
                self._got_plan(link, plan, fetch.attempts)
                fetch = None
        if self._monitor is not None:
            runner.service(self._monitor.alive)
        self._arena_updates(link)
        if self.replanner is not None:
            self.replanner.step(now)
        return fetch

    def _arena_updates(self, link: ControlLink) -> None:
        """Arena updates of our scenario (NS/arena/update)."""
        name = None if self.scenario is None else self.scenario.name
        changed = [u for u in link.inbox.take_arena() if u.scenario == name]
        if not any([self.arena.apply(u) for u in changed]):
            return
        try:
            world = self.arena.world(self.scenario)
        except BalanceBotError as exc:
            logger.warning("balancebot control: an arena update was refused: %s", exc.message)
            return
        self.world_is(world, f"the arena changed (update {self.arena.seq})")
        if hasattr(self.metrics, "world_changed"):  # the simulators score against the truth
            self.metrics.world_changed(world)

    def world_is(self, world, reason: str) -> None:
        """The controller learns the arena is ``world`` now (an arena update, or the
        simulator's own event, as if published): the guard sees it, the viewers get it on
        NS/robot/plan, and the mission replans (its trajectory was planned without it)."""
        logger.info("balancebot control: %s", reason)
        if self.runner.guard is not None:
            self.runner.guard.update_world(world)
        if self._share is not None:
            self._share.scenario = world
            self.share_soon(self._share.message.get("plan"))
        if self.replanner is not None:
            self.replanner.world_is(world, reason)

    def share_soon(self, plan: dict | None) -> None:
        """Share ``plan`` with the viewers and the log off the loop (encoding a plan grows with
        it): on a thread of its own, the interpreter handed back as a plan fetch's reading does."""
        if self._share is None:
            return
        share, t = self._share, self.rig.t

        def publish() -> None:
            interval = sys.getswitchinterval()
            sys.setswitchinterval(READ_SWITCH_S)
            try:
                share.publish(plan, t)
            finally:
                sys.setswitchinterval(interval)

        threading.Thread(target=publish, name="plan-share", daemon=True).start()

    def prepare(self, plan: dict) -> PreparedPlan:
        """A plan as it arrives, on the plan fetch's thread (all of this grows with the plan,
        none of it may cost the loop a period): decoded, checked against the robot's limits,
        prepared for the tracker, then shared with viewers and the log."""
        prepared = prepare_plan(plan, self.runner.limits)
        if self._share is not None:
            self._share.publish(plan, max(0.0, self.rig.t))
        return prepared

    def _got_plan(self, link: ControlLink, prepared: PreparedPlan, attempts: int) -> None:
        self.plan = plan = prepared.plan
        self.plan_period = len(self.timing.samples or ())
        self.runner.set_plan(prepared.waypoints, prepared.track, prepared.limits)
        logger.info(
            f"balancebot control: plan by {plan.get('planner')}: {plan.get('length_m', 0):.2f} m, "
            f"{len(plan['waypoints'])} waypoints (request {attempts})"
        )
        self._monitor = HealthMonitor(self.planner or link.planner())
        self.replanner = make_replanner(self, link)

    def _say(self) -> None:
        message = self.runner.message
        if message != self._said:
            self._said = message
            logger.info(f"balancebot control: {message}")

    def _publish(self, link: ControlLink, log, force: bool = False) -> None:
        """The telemetry, when it is due or the mission's state has changed (an estop or a
        hold is told at once, not up to a period later)."""
        now, t = time.monotonic(), self.rig.t
        period = TELEMETRY_PERIOD_S - 1e-9
        due = now - self._last_wall >= period or t - self._last_t >= period
        if not (due or force or self.runner.state != self._published_state):
            return
        self._last_wall, self._last_t = now, t
        self._published_state = self.runner.state
        message = telemetry_message(self.rig, self.runner, self.metrics)
        message.update(link_fields(link, self._references, now))
        message["loop"] = self.timing.telemetry()
        if self.replanner is not None:
            message["replan"] = self.replanner.telemetry()
        if self._mocap_link is not None:
            message.update(self._mocap_link.telemetry())
        link.publish(encode_message(message))
        if log is not None:
            log.write(message, max(0.0, t))


def make_replanner(loop: ControlLoop, link: ControlLink):
    """A Replanner for a timed plan of a gate course driven by the trajectory tracker, asking
    the service over ``link``; None otherwise (docs/interface.md, "Plan request": state)."""
    scenario, request, runner = loop.scenario, loop._request, loop.runner
    timed = runner.trajectory is not None and runner.options.tracker == "trajectory"
    if scenario is None or request is None or not timed or not scenario.gates:
        return None
    if scenario.waypoints:
        return None

    def ask(replan: dict, now: float) -> PlanFetch:  # prepared on the fetch's thread
        def prepare(plan: dict) -> PreparedPlan:
            return prepare_plan(plan, runner.limits)

        # A robot at rest (stopped where the way was blocked) stands while it waits: no hurry.
        at_rest = replan["state"].get("v", 0.0) <= 0.0
        timeout = REST_REPLAN_TIMEOUT_S if at_rest else REPLAN_TIMEOUT_S
        return PlanFetch(link.planner(), replan, timeout, now, "a replan", prepare)

    def say(message: str) -> None:
        logger.info("balancebot control: %s", message)

    def adopted(plan: dict) -> None:  # the viewers draw the trajectory now driven
        loop.share_soon(plan)

    return Replanner(
        runner,
        request,
        ask,
        len(scenario.gates),
        scenario.laps,
        say=say,
        on_adopt=adopted,
        scenario=scenario,
    )


def link_fields(link: ControlLink, references: tuple[float, float], now: float) -> dict:
    """What the process adds to the mission's telemetry: when the message was made (``stamp``,
    Unix time, s), how old the last ``cmd_vel`` is (``cmd_vel_age_s``, s; None before the
    first), and the references the last period applied (``v_ref`` m/s, ``omega_ref`` rad/s),
    so a viewer sees what the link delivers and what the deadman did."""
    arrived = link.inbox.last_command_at
    return {
        "stamp": time.time(),
        "cmd_vel_age_s": None if arrived is None else now - arrived,
        "v_ref": references[0],
        "omega_ref": references[1],
    }


def _close(session) -> None:
    try:
        session.close()
    except zenoh.ZError as exc:
        # A link that stopped draining (a stalled Wi-Fi link) makes the close time out; the run
        # itself is over and the motors are already free, so this is no failure of the run.
        logger.info(f"balancebot control: the Zenoh session did not close cleanly ({exc})")


def _open_log(path, namespace: str) -> TelemetryLog | None:
    if path is None:
        return None

    def failed(exc: OSError) -> None:  # said once; the robot balances on without its log
        reason = exc.strerror or str(exc)
        logger.info(
            f"balancebot control: the log {path} failed ({reason}): logging stopped, driving on"
        )

    try:
        return TelemetryLog(Path(path), namespace=namespace, on_error=failed)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write the log {path}: {exc.strerror}", "--log"
        ) from None
