"""The mission state machine of ``balancebot control``: plan in, references out, one period a step.

Pure: no Zenoh, no clock of its own. The process feeds it the plan, the service's health, the
``cmd_vel`` set-points and the estop, each with the wall time ``now`` it happened at, and calls
:meth:`MissionRunner.step` once per control period; the runner steps the rig (any object with
``step(v_ref, omega_ref)``, ``pose``, ``t``, ``dt``, ``fallen``, ``controller`` and ``plant``,
like :class:`~balancebot.controller.sim.rig.SimRig`; a rig whose ``ready`` is False
is not yet balancing, and the plan waits for it).

States (:class:`MissionState`):

- ``waiting_for_plan``: no plan yet; the robot balances in place.
- ``driving``: the tracker (RTR or pursuit) follows the plan on the odometry pose.
- ``holding``: the planning service is lost; the robot balances in place at the pose it had
  then, and goes on driving (the tracker rebuilt from where it stands) when the service is back.
- ``manual``: ``cmd_vel`` set-points drive (:class:`Deadman`). With ``manual=True`` the whole
  run is; otherwise it is a take-over from any non-final state, released when the set-points
  stop for ``deadman_s``.
- ``released``: the robot stops and holds, never driving on by itself, until :meth:`resume`;
  then, once it has held ``release_hold_s``, it goes back to the state the take-over
  interrupted (``control`` in the telemetry says who drives: :attr:`control`).
- ``estopped``: the estop arrived; the cascade and the plant are disarmed at once. Final.
- ``fallen``: the robot fell. Final.
- ``done``: the tracker reached the last waypoint; the robot balances there.

Gates and laps are counted on the plan's progress: a gate is passed when the tracker reaches
its ``exit`` waypoint, and a lap ends with the pass of the last gate in the plan's order. A
runner given a :class:`~balancebot.controller.mission.guard.MissionGuard` also scores the gates
from the pose in every state (the telemetry's ``gates_passed`` and ``laps`` are then those, the
plan's are ``plan_gates_passed`` and ``plan_laps``) and passes every command, by hand or from
the tracker, through its collision monitor on the way to the cascade.
Every command, whoever made it, is clamped to the drive limits and slewed (``CommandBound``):
no change of state or resume steps the cascade's set-points. A re-arm mid-mission restarts the
robot's odometry at the start pose (``controller/robot/rig.py``): the mission starts over.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from balancebot.controller.control.battery_watch import BatteryWatch, battery_fields
from balancebot.controller.control.effort_watch import EffortWatch, effort_fields, trajectory_rate
from balancebot.controller.mission.command_bound import CommandBound, SlewRates
from balancebot.controller.mission.guard import guarded_step
from balancebot.controller.mission.holds import Deadman, PoseHold
from balancebot.controller.mission.options import TaskOptions, make_tracker
from balancebot.controller.mission.plan_intake import distinct_targets
from balancebot.controller.rig import Rig
from balancebot.controller.tracking.trajectory import TimedTrack, TrajectoryTracker, prepare_track
from balancebot.interface.plan import Waypoint
from balancebot.model.limits import MANUAL as MANUAL_CAPS
from balancebot.model.limits import DriveLimits, derive_limits


class MissionState(StrEnum):
    WAITING_FOR_PLAN = "waiting_for_plan"
    DRIVING = "driving"
    HOLDING = "holding"
    MANUAL = "manual"
    RELEASED = "released"
    ESTOPPED = "estopped"
    FALLEN = "fallen"
    DONE = "done"


FINAL_STATES = frozenset({MissionState.ESTOPPED, MissionState.FALLEN})
"""States the mission never leaves (``done`` is left for ``fallen`` if the robot falls there)."""


@dataclass(frozen=True)
class MissionParams:
    """Limits and timings of the mission.

    deadman_s: a manual set-point falls back to zero this long after the last message, s.
    max_linear: manual linear set-points are clamped to +-this, m/s (the drive limits' manual
        caps, :func:`balancebot.model.limits.manual_caps`).
    max_angular: manual turning set-points are clamped to +-this, rad/s (likewise).
    max_accel: slew limit of the linear reference, m/s^2.
    max_turn_accel: slew limit of the turning reference, rad/s^2.
    settle_s: simulated seconds the robot balances at the goal before the mission counts as
        finished (a fall then still counts).
    release_hold_s: seconds a released robot holds still at least before a resume takes it on.
    """

    deadman_s: float = 0.5
    max_linear: float = MANUAL_CAPS.linear
    max_angular: float = MANUAL_CAPS.angular
    max_accel: float = 1.0
    max_turn_accel: float = 10.0
    settle_s: float = 1.0
    release_hold_s: float = 1.0


class MissionRunner:
    """Drives ``rig`` through a plan, or by manual set-points; see the module docstring."""

    def __init__(
        self,
        rig: Rig,
        options: TaskOptions | None = None,
        params: MissionParams | None = None,
        *,
        manual: bool = False,
        guard=None,
        limits: DriveLimits | None = None,
    ):
        self.rig = rig
        self.guard = guard
        """A :class:`~balancebot.controller.mission.guard.MissionGuard`, or None."""
        self.options = options if options is not None else TaskOptions()
        self.params = params if params is not None else MissionParams()
        self.limits = limits if limits is not None else derive_limits(self.options.robot)
        self.deadman = Deadman(self.params.deadman_s)
        self.manual = manual
        self.state = MissionState.MANUAL if manual else MissionState.WAITING_FOR_PLAN
        self._resume = self.state  # the state a take-over interrupted, returned to on resume
        self.message = "manual driving" if manual else "waiting for the plan"
        self.waypoints: list[Waypoint] = []
        self.reached = 0
        """Plan waypoints passed so far (the start counts as passed)."""
        self.gates_passed = 0
        self.laps = 0
        self.lap_times: list[float] = []
        """Rig time at the end of each lap, s."""
        self.started_at: float | None = None
        """Rig time when driving began (None before)."""
        self.finished_at: float | None = None
        self.at_goal = True  # False: the trajectory ran out short of its goal (a failure)
        self._gates_per_lap = 0
        self._targets: Sequence[int] = []
        self._tracker = None
        self.track: TimedTrack | None = None  # the plan's trajectory, prepared for tracking
        self._tau = 0.0
        self._hold = PoseHold(self.options)
        p = self.params
        self._bound = CommandBound(self.limits, SlewRates(p.max_accel, p.max_turn_accel))
        self._rearmed = False
        self._service_alive = True
        self.battery_watch: BatteryWatch | None = None  # time-scales to the battery's limits
        self.effort_watch: EffortWatch | None = None  # ... and to the duty balancing has left
        self.world = None  # a simulator's WorldEvents (controller/sim/world.py) while driving

    # ----- inputs ------------------------------------------------------------------------------

    def set_plan(self, waypoints: Sequence[Waypoint], trajectory=None, limits=None) -> None:
        """The plan to drive (its first waypoint is the start), its timed trajectory if any
        (a ``TimedTrack`` prepared off the loop by ``plan_intake.prepare_plan``, or rows) and
        the ``DriveLimits`` it was timed for (the battery watch). Ignored once one is set."""
        if self.waypoints or len(waypoints) < 2:
            return
        self.waypoints = list(waypoints)
        if trajectory is not None and not isinstance(trajectory, TimedTrack):
            trajectory = prepare_track(trajectory, [(w.x, w.y) for w in self.waypoints[1:]])
        self.track = trajectory
        self.battery_watch = None if limits is None else BatteryWatch(limits)
        self.effort_watch = None if limits is None else EffortWatch()
        self.reached = 1
        if self.state == MissionState.WAITING_FOR_PLAN:
            self.message = "plan received: waiting for the robot to balance"
        gates = [w.gate for w in self.waypoints if w.kind == self._gate_kind]
        self._gates_per_lap = len(dict.fromkeys(gates))

    def adopt_plan(
        self,
        waypoints: Sequence[Waypoint],
        trajectory: TimedTrack | np.ndarray,
        tau: float,
        gates_done: int = 0,
    ) -> None:
        """A replan's plan (:mod:`.replan`), swapped in at this period boundary: its trajectory
        (a ``TimedTrack`` prepared off the loop, or rows) driven from reference time ``tau`` (its
        age) at full rate; gates and laps counted on.

        ``gates_done``: gates counted while the replan was out (its request's progress did not
        know them): the plan's first ``gates_done`` gate passes are behind the robot already
        and are not counted again."""
        self.waypoints, self.reached = list(waypoints), 1
        if gates_done > 0:
            passes = [i for i, w in enumerate(self.waypoints) if w.kind == self._gate_kind]
            if passes:
                self.reached = passes[min(gates_done, len(passes)) - 1] + 1
        if not isinstance(trajectory, TimedTrack):  # rows: prepared here (a short stop's)
            trajectory = prepare_track(trajectory, [(w.x, w.y) for w in self.waypoints[1:]])
        self.track = trajectory
        self._targets = range(1, len(self.waypoints))
        self._tracker = TrajectoryTracker(self.track, start_tau=tau)
        self._tau = max(tau, 1e-9)

    @property
    def trajectory(self) -> np.ndarray | None:
        """The timed trajectory's rows (t, x, y, theta, v, omega), if the plan has one."""
        return None if self.track is None else self.track.rows

    @property
    def tracker(self):
        """The tracker driving now (None before driving or after a hold)."""
        return self._tracker

    def service(self, alive: bool) -> None:
        """The planning service's health: lost -> hold in place; back -> drive on."""
        self._service_alive = alive
        if not alive and self.state == MissionState.DRIVING:
            self._enter_hold("planning service lost: holding position at ({:.2f}, {:.2f})")
        elif alive and self.state == MissionState.HOLDING:
            self.state = MissionState.DRIVING
            self.message = "planning service back: driving on"
            self._tracker = None

    def command(self, linear: float, angular: float, now: float) -> None:
        """A ``cmd_vel`` set-point (m/s, rad/s) received at ``now`` (s): the operator drives
        until ``deadman_s`` pass without one (for good with ``manual``)."""
        if self.state in FINAL_STATES or not (math.isfinite(linear) and math.isfinite(angular)):
            return
        p = self.params
        self.deadman.command(
            max(-p.max_linear, min(p.max_linear, linear)),
            max(-p.max_angular, min(p.max_angular, angular)),
            now,
        )
        if self.started_at is None and self._ready():
            self.started_at = self.rig.t  # driving by hand starts with the first command
        if self.state not in (MissionState.MANUAL, MissionState.RELEASED):
            self._resume = self.state
        if self.state != MissionState.MANUAL:
            self.state = MissionState.MANUAL
            self.message = "operator took over: cmd_vel drives until it stops"

    def resume(self) -> None:
        """``NS/robot/resume``: a released robot goes back once it has held ``release_hold_s``."""
        self._hold.resume_asked |= self.state == MissionState.RELEASED

    def estop(self, reason: str = "estop") -> None:
        """Disarm now: the cascade's duties are zero and the plant is disarmed at once."""
        if self.state in FINAL_STATES:
            return
        self.rig.controller.estop(reason)
        self.rig.plant.disarm()
        self.state = MissionState.ESTOPPED
        self.message = f"estopped: {reason}"
        self.finished_at = self.rig.t

    # ----- the period --------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """Nothing is left to do: estopped, fallen, or settled at the goal."""
        if self.state in FINAL_STATES:
            return True
        return self.state == MissionState.DONE and (
            self.rig.t - self.finished_at >= self.params.settle_s - 1e-9
        )

    @property
    def _gate_kind(self) -> str:
        """A timed plan marks its gates by their crossing (``cross``), a length plan by the
        exit point."""
        return "cross" if any(w.kind == "cross" for w in self.waypoints) else "exit"

    def step(self, now: float) -> tuple[float, float]:
        """One control period at wall time ``now`` (s); returns the references applied."""
        if self.state == MissionState.ESTOPPED:
            self.rig.step(0.0, 0.0)
            return 0.0, 0.0
        if self.world is not None and self.started_at is not None:
            self.world.update(self.rig, self.rig.t - self.started_at, self._path_ahead)
        v, omega = self._references(now)
        manual = self.state == MissionState.MANUAL
        ahead = self._tracker.ahead(self.rig.pose) if self._lean_applies() else None
        share = guarded_step(
            self.rig, self.guard, v, omega, manual=manual, pitch_offset=self._lean(), ahead=ahead
        )
        if ahead is not None:  # a trajectory tracker drove: its reference waits for the robot
            self._tracker.guard_share = share
        if self.rig.fallen and self.state != MissionState.FALLEN:
            self.state = MissionState.FALLEN
            self.message = "the robot fell"
            self.finished_at = self.rig.t
        return v, omega

    def _path_ahead(self) -> np.ndarray | None:
        """The path the trajectory tracker is about to drive from the true pose (4 s of it; a
        simulator's world puts an obstacle on it), or None."""
        tracker, truth = self._tracker, getattr(self.rig, "truth", None)
        if not hasattr(tracker, "ahead") or truth is None:
            return None
        return tracker.ahead((truth.x, truth.y, truth.theta), 4.0)

    def _references(self, now: float) -> tuple[float, float]:
        if not self._ready():
            # Not balancing yet (the robot waits for its arming gesture): references zero, and
            # the hold restarts wherever it is, so nothing winds up while it is carried about.
            self._hold = PoseHold(self.options)
            self._bound.reset()
            self._rearmed = self._rearmed or self._under_way()
            return 0.0, 0.0
        if self._rearmed:
            self._start_over()
        self._hand_over(now)
        if self.state == MissionState.WAITING_FOR_PLAN and self.waypoints:
            self._begin_driving()
        dt = self.rig.dt
        if self.state == MissionState.DRIVING:
            v, omega = self._drive(dt)
        elif self.state == MissionState.MANUAL:
            v, omega = self.deadman.setpoint(now)
        else:
            v, omega = self._hold.step(dt, self.rig.pose)
        return self._bound.step(dt, v, omega, self._bound.plan if self._lean_applies() else None)

    def _under_way(self) -> bool:  # a plan is being driven: a re-arm now must start it over
        idle = (*FINAL_STATES, MissionState.DONE, MissionState.WAITING_FOR_PLAN)
        return bool(self.waypoints) and self.started_at is not None and self.state not in idle

    def _start_over(self) -> None:
        """Re-armed at the start pose: counts void; in a take-over it holds until resumed."""
        taken = self.state in (MissionState.MANUAL, MissionState.RELEASED)
        self._rearmed = False
        self.reached, self.gates_passed, self.laps, self.lap_times = 1, 0, 0, []
        self._tracker, self._tau, self.finished_at = None, 0.0, None
        self.state = self._resume = MissionState.WAITING_FOR_PLAN
        if self.guard is not None:
            self.guard.restart()
        self._begin_driving("re-armed at the start pose: the plan starts over")
        if taken:
            self._enter_hold("re-armed at the start: holding at ({:.2f}, {:.2f}) until resumed")
            self.state, self._resume = MissionState.RELEASED, MissionState.DRIVING

    def _hand_over(self, now: float) -> None:
        """The take-over's ends: released when the set-points stop, back once told and held."""
        if self.state == MissionState.MANUAL and not self.manual and self.deadman.expired(now):
            self._enter_hold("operator released: holding at ({:.2f}, {:.2f}) until resumed")
            self.state = MissionState.RELEASED
        elif self.state == MissionState.RELEASED and self._hold.resumes(self.params.release_hold_s):
            self.state, self._tracker = self._resume, None  # driving rebuilds the tracker
            self.message = f"resumed after the take-over: back to {self.state}"

    @property
    def control(self) -> str:
        """Who sets the references: ``plan`` (the tracker), ``operator`` (``cmd_vel``), ``hold``
        (balancing in place: no plan yet, service lost, released, done) or ``off``."""
        if self.state in FINAL_STATES:
            return "off"
        return {MissionState.DRIVING: "plan", MissionState.MANUAL: "operator"}.get(
            self.state, "hold"
        )

    def _ready(self) -> bool:
        return bool(getattr(self.rig, "ready", True))

    def _begin_driving(self, message: str = "driving the plan") -> None:
        self.started_at = self.rig.t
        self.state = MissionState.DRIVING
        self.message = message
        if not self._service_alive:
            self._enter_hold("planning service lost: holding position at ({:.2f}, {:.2f})")

    def _enter_hold(self, template: str) -> None:
        pose = self.rig.pose
        self._hold = PoseHold(self.options)
        self.state = MissionState.HOLDING
        self.message = template.format(pose[0], pose[1])

    @property
    def _timed(self) -> bool:
        return isinstance(self._tracker, TrajectoryTracker)

    def _lean_applies(self) -> bool:
        """The trajectory tracker drives this period."""
        return self.state == MissionState.DRIVING and self._timed

    def _lean(self) -> float:
        """The trajectory tracker's lean feed-forward while it drives, else 0."""
        return self._tracker.pitch_offset if self._lean_applies() else 0.0

    def _build_tracker(self) -> None:
        """A tracker over the waypoints still ahead, from the current pose."""
        pose = self.rig.pose
        if self.options.tracker == "trajectory":
            if self.track is not None:
                self._build_trajectory_tracker(pose)
                return
            # A plan without timing (an older service): follow its waypoints smoothly instead.
            self.options = replace(self.options, tracker="pursuit")
            self.message = "the plan has no trajectory: driving its waypoints by pure pursuit"
        self._targets, points = distinct_targets(self.waypoints, self.reached, pose)
        self._tracker = make_tracker(self.options, points, pose) if points else None

    def _build_trajectory_tracker(self, pose: tuple[float, float, float]) -> None:
        """From its start the first time, else resumed from rest where the robot stands (a lap
        searched); on every waypoint's time, so it counts only what its reference passed."""
        if self._tau == 0.0:
            self._tracker = TrajectoryTracker(self.track)
        else:
            self._tracker = TrajectoryTracker.resumed_at(self.track, pose, self._tau)
        self._targets = range(1, len(self.waypoints))

    def _drive(self, dt: float) -> tuple[float, float]:
        if self._tracker is None:
            self._build_tracker()
        tracker = self._tracker
        if tracker is None or tracker.done:
            self._advance_to(len(self.waypoints))
            self._finish_plan()
            return self._hold.step(dt, self.rig.pose)
        if self._timed and self.battery_watch is not None:
            t = self.rig.t - (self.started_at or 0.0)
            tracker.rate_cap = trajectory_rate(t, self.rig, self.battery_watch, self.effort_watch)
        v, omega = tracker.step(dt, self.rig.pose)
        if self._timed:
            self._tau = max(self._tau, tracker.tau, 1e-9)
        if tracker.reached > 0:
            self._advance_to(self._targets[min(tracker.reached, len(self._targets)) - 1] + 1)
        if tracker.done:
            self._advance_to(len(self.waypoints))
            self._finish_plan()
            if self._timed and not tracker.at_goal:
                self.at_goal, self.message = False, "the trajectory ran out short of its goal"
        return v, omega

    def _advance_to(self, reached: int) -> None:
        """Count the gates whose exit lies among the newly passed waypoints."""
        kind = self._gate_kind
        for w in self.waypoints[self.reached : reached]:
            if w.kind != kind:
                continue
            self.gates_passed += 1
            if self._gates_per_lap and self.gates_passed % self._gates_per_lap == 0:
                self.laps += 1
                self.lap_times.append(self.rig.t)
        self.reached = max(self.reached, reached)

    def _finish_plan(self) -> None:
        self.state = MissionState.DONE
        self.message = "mission complete"
        self.finished_at = self.rig.t
        self._hold = PoseHold(self.options)

    def progress(self) -> dict:
        """The mission's progress for telemetry and summaries."""
        progress = {
            "waypoint": self.reached,
            "waypoints": len(self.waypoints),
            "gates_passed": self.gates_passed,
            "laps": self.laps,
            "plan_gates_passed": self.gates_passed,
            "plan_laps": self.laps,
            "control": self.control,
            "message": self.message,
            **battery_fields(self.battery_watch, getattr(self.rig, "battery_v", math.nan)),
            **effort_fields(self.effort_watch),
        }
        if self.guard is not None:
            progress.update(self.guard.progress(self.started_at))
        return progress
