"""When to replan: the controller's side of plans from a state (docs/interface.md, "Plan
request": ``state``, ``progress``).

Pure: no Zenoh, no clock of its own; the runner feeds it what it observes each period and asks
:meth:`ReplanPolicy.due` whether to send a replan now, and why. A replan is due

- at once when the trajectory became invalid (``invalidate``: the world changed under it, the
  limits changed), or after a hold, a take-over or a re-arm (``after_interruption``);
- when the robot strays: cross-track error above ``stray_m`` or time behind its reference
  above ``behind_s``, and only again once it has come back under half of each (hysteresis: a
  robot at the threshold does not replan over and over);

never more often than ``min_interval_s`` (at most 2 a second by default) and never while one
is out (``sent`` .. ``answered``). :class:`ReplanLog` keeps what the summary reports: each
replan's reason, when it was asked, how long it took and whether it was used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplanParams:
    """Thresholds of :class:`ReplanPolicy`.

    stray_m: cross-track error beyond which the robot has strayed, m.
    behind_s: reference time lost beyond which the robot has strayed, s.
    rearm_fraction: the robot must come back under this fraction of both thresholds before
        straying can trigger again (hysteresis).
    min_interval_s: the least time between two replans asked, s (0.5: at most 2 a second).
    """

    stray_m: float = 0.15
    behind_s: float = 1.0
    rearm_fraction: float = 0.5
    min_interval_s: float = 0.5


@dataclass
class ReplanRecord:
    """One replan: why, when it was asked (robot time, s), how long its answer took (s; None
    while out), whether its plan was used (None while out) and the time its event lost (s: how
    much later the mission is due to end with the plan swapped in than it was before the
    event; None unless used)."""

    reason: str
    asked_at: float
    took_s: float | None = None
    used: bool | None = None
    lost_s: float | None = None

    def to_json(self) -> dict:
        return {
            "reason": self.reason,
            "asked_at": self.asked_at,
            "took_s": self.took_s,
            "used": self.used,
            "lost_s": self.lost_s,
        }


@dataclass
class ReplanLog:
    """Every replan of a run, for the summary: count, time each took, reasons."""

    records: list[ReplanRecord] = field(default_factory=list)

    def summary(self) -> dict:
        took = [r.took_s for r in self.records if r.took_s is not None]
        return {
            "replans": len(self.records),
            "replans_used": sum(1 for r in self.records if r.used),
            "replan_took_s": took,
            "replan_reasons": [r.reason for r in self.records],
            "replan_lost_s": [r.lost_s for r in self.records if r.lost_s is not None],
        }


MAX_FRUITLESS = 3
"""Replans for straying in a row that pass no gate after which straying asks for no more
until a gate is passed (a robot stuck behind an obstacle would otherwise replan for ever)."""
BLOCKED_LOOK_S = 2.0
"""Seconds of the trajectory ahead checked against a changed arena."""
ORDER_LOOK_S = 5.0
"""Seconds of the trajectory ahead checked, when the arena changes, for passing the next gate
where it is now."""
RETRY_S = 2.0
"""Seconds a robot stopped on its path waits after a refused replan before it asks again."""
CHECK_PERIOD_S = 0.1
"""Seconds between two checks of the trajectory ahead while a replan is out."""
STOP_DECEL_MPS2 = 0.6
"""Braking of a stop on the path when there is room, m/s^2 (gentle: the balancer must lean
back first); harder, up to the drive limits' braking, when the way is blocked sooner."""
STOP_LAG_S = 0.3
"""Seconds of driving on at speed a stop allows for before its braking takes hold (the
balancer leans back first)."""
STOP_SHORT_M = 0.05
"""How far short of the first blocked point a stop on the path ends, m."""


def blocked_at(points: np.ndarray, clear) -> float:
    """Distance along ``points`` ((n, 2) m) to the first one whose footprint is not clear
    (``clear(points) -> bool``), m; infinite when every one is."""
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return float("inf")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    for k, p in enumerate(points):
        if not clear(p[None, :]):
            return float(s[k])
    return float("inf")


def stop_decel(v0: float, room_m: float, most: float) -> float:
    """Braking, m/s^2, to stop from ``v0`` m/s within ``room_m`` m of path (less the lag and
    the margin): :data:`STOP_DECEL_MPS2` when that fits, harder when it must be, never more
    than ``most`` (the drive limits' braking)."""
    room = room_m - v0 * STOP_LAG_S - STOP_SHORT_M
    if v0 <= 0.0 or not np.isfinite(room):
        return STOP_DECEL_MPS2
    need = v0**2 / (2.0 * max(room, 0.02))
    return float(min(max(STOP_DECEL_MPS2, need), most))


STOP_HOLD_S = 10.0
"""Seconds a stop on the path stands at its end, waiting for a replan."""


def stop_on_path(rows: np.ndarray, tau: float, v0: float, decel: float, dt: float) -> np.ndarray:
    """Rows (t, x, y, theta, v, omega) braking from ``v0`` m/s at ``decel`` m/s^2 along the
    path of trajectory ``rows`` from its time ``tau``, then standing :data:`STOP_HOLD_S`."""
    t = rows[:, 0] - rows[0, 0]
    i = min(int(np.searchsorted(t, tau)), len(rows) - 1)
    xy, theta = rows[i:, 1:3], np.unwrap(rows[i:, 3])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    brake_s = v0 / decel if v0 > 0.0 else 0.0
    tk = np.arange(0.0, brake_s + dt, dt)
    along = np.minimum(v0 * tk - 0.5 * decel * tk**2, s[-1])
    v = np.maximum(v0 - decel * tk, 0.0)
    v[-1] = 0.0
    x, y = np.interp(along, s, xy[:, 0]), np.interp(along, s, xy[:, 1])
    th = np.interp(along, s, theta)
    omega = np.gradient(th, dt) if len(th) > 1 else np.zeros(1)
    omega[-1] = 0.0
    stand = np.arange(1, int(STOP_HOLD_S / dt) + 1)
    moving = np.column_stack([tk, x, y, th, v, omega])
    still = np.column_stack(
        [
            tk[-1] + stand * dt,
            *[np.full(len(stand), c) for c in (x[-1], y[-1], th[-1], 0.0, 0.0)],
        ]
    )
    return np.vstack([moving, still])


class ReplanPolicy:
    """Decides when a replan is due (module docstring)."""

    def __init__(self, params: ReplanParams | None = None) -> None:
        self.params = params if params is not None else ReplanParams()
        self.log = ReplanLog()
        self._pending: str | None = None  # an event's reason waiting for the throttle
        self._armed = True
        self._last_asked = -float("inf")
        self._out: ReplanRecord | None = None

    @property
    def outstanding(self) -> bool:
        """A replan was sent and has not been answered yet."""
        return self._out is not None

    def invalidate(self, reason: str) -> None:
        """The trajectory is no longer valid (the world or the limits changed): replan."""
        self._pending = reason

    def after_interruption(self, what: str) -> None:
        """A hold, a take-over or a re-arm ended: replan from where the robot is."""
        self._pending = f"after {what}"

    def due(self, t: float, cross_track_m: float, behind_s: float) -> str | None:
        """The reason to send a replan now (robot time ``t``, s), or None."""
        p = self.params
        strayed = abs(cross_track_m) > p.stray_m or behind_s > p.behind_s
        back = (
            abs(cross_track_m) < p.rearm_fraction * p.stray_m
            and behind_s < p.rearm_fraction * p.behind_s
        )
        if back:
            self._armed = True
        reason = self._pending
        if reason is None and strayed and self._armed:
            reason = (
                f"strayed {abs(cross_track_m):.2f} m off the trajectory"
                if abs(cross_track_m) > p.stray_m
                else f"{behind_s:.1f} s behind the trajectory"
            )
        if reason is None or self.outstanding or t - self._last_asked < p.min_interval_s:
            return None
        return reason

    def sent(self, t: float, reason: str) -> None:
        """The replan for ``reason`` went out at robot time ``t``."""
        self._pending = None
        self._armed = False
        self._last_asked = t
        self._out = ReplanRecord(reason, t)
        self.log.records.append(self._out)

    def retry_after(self, t: float, delay_s: float, reason: str) -> None:
        """Ask again for ``reason`` once ``delay_s`` have passed since robot time ``t``."""
        self._pending = reason
        self._last_asked = t + delay_s - self.params.min_interval_s

    def skip(self, t: float) -> None:
        """A replan that was due is not asked (at robot time ``t``): throttled and re-armed
        as if it had been."""
        self._pending, self._armed, self._last_asked = None, False, t

    def answered(self, t: float, used: bool, lost_s: float | None = None) -> None:
        """The replan's answer came at robot time ``t``; ``used``: its plan was swapped in;
        ``lost_s``: the time its event lost (:class:`ReplanRecord`)."""
        if self._out is None:
            return
        self._out.took_s = t - self._out.asked_at
        self._out.used = used
        self._out.lost_s = lost_s
        self._out = None


class Replanner:
    """Asks for replans for a :class:`~balancebot.controller.mission.runner.MissionRunner`
    when its :class:`ReplanPolicy` says so, and swaps each answer in at a period boundary.

    ``base`` is the mission's plan request (a replan adds ``state`` and ``progress`` to it);
    ``ask(request, now)`` starts one and returns an object whose ``poll(now)`` gives the plan
    once it has come, None meanwhile, or raises BalanceBotError (the node's ``PlanFetch``).
    The node's fetch gives it prepared off the loop, on its own thread
    (:class:`~balancebot.controller.mission.plan_intake.PreparedPlan`: decoded, checked against
    the drive limits, its track's lookups built); a plain plan object is prepared here. The swap
    itself costs the period a tracker's construction only, whatever the plan's length.
    While a replan is out the robot drives on its current trajectory. ``gates`` and ``laps``
    are the scenario's: the progress sent is the runner's gate count.
    """

    def __init__(
        self,
        runner,
        base: dict,
        ask,
        gates: int,
        laps: int,
        policy=None,
        say=None,
        on_adopt=None,
        scenario=None,
    ) -> None:
        self.runner = runner
        self.scenario = scenario
        """The scenario as planned first (:meth:`world_is` tells the service what differs)."""
        self.on_adopt = on_adopt
        """Called with each plan swapped in (the node shares it with the viewers)."""
        self.say = say if say is not None else _log.info
        """Where the replans are told (the node: stderr)."""
        self.base = {**base, "objective": "time"}
        self.ask = ask
        self.gates, self.laps = gates, laps
        self.policy = policy if policy is not None else ReplanPolicy()
        self.last_reason: str | None = None
        self.last_error: str | None = None
        self._fetch = None
        self._asked_at = 0.0
        self._asked_now = 0.0  # the clock of ``now`` (wall time in the node) at the ask
        self._took = 0.0  # that clock's time the answer took
        self._checked_at = -float("inf")
        self._gates_at_ask = 0
        self._previous = runner.state
        self._ready = True
        self._tracker = None
        self._since = 0.0
        self._answer = None  # a replan's (plan, decoded, trajectory) not swapped in yet
        self._gates_at_stray, self._fruitless = -1, 0
        self._stop: tuple[tuple[float, float, float], float] | None = None
        """A stop on the path: its end pose and the robot time it comes to rest there; the
        replan is asked from there, at rest, and swapped in once the robot stands."""
        self._due_end: float | None = None
        """Robot time the mission is due to end: the first plan's end, then each swapped-in
        replan's (what each event lost is the difference)."""

    def step(self, now: float) -> None:
        """Once a period, before the runner's step: note interruptions, take an answer, ask."""
        from balancebot.controller.mission.runner import MissionState

        runner, rig = self.runner, self.runner.rig
        state, ready = runner.state, bool(getattr(rig, "ready", True))
        if state == MissionState.DRIVING and self._previous in _INTERRUPTIONS:
            self.policy.after_interruption(_INTERRUPTIONS[self._previous])
        if ready and not self._ready and runner.started_at is not None:
            self.policy.after_interruption("re-arm")
        self._previous, self._ready = state, ready
        if self._due_end is None and runner.started_at is not None:
            rows = getattr(runner, "trajectory", None)
            if rows is not None and len(rows):
                self._due_end = runner.started_at + float(rows[-1, 0] - rows[0, 0])
        if self._fetch is not None:
            self._take(now)
            return
        tracker = runner.tracker
        if state != MissionState.DRIVING or not hasattr(tracker, "cross_track_m"):
            return
        if tracker is not self._tracker:
            self._tracker, self._since = tracker, rig.t - tracker.tau
        behind = (rig.t - self._since) - tracker.tau
        reason = self.policy.due(rig.t, tracker.cross_track_m, behind)
        if reason is None:
            return
        strayed = reason.startswith(("strayed", f"{behind:.1f} s behind"))
        if strayed and self.passed() == self._gates_at_stray:
            self._fruitless += 1
        elif strayed:
            self._gates_at_stray, self._fruitless = self.passed(), 0
        if strayed and self._fruitless >= MAX_FRUITLESS:
            if self._fruitless == MAX_FRUITLESS:
                self.say(f"{MAX_FRUITLESS} replans passed no gate: no more until one is passed")
                self._fruitless += 1
            self.policy.skip(rig.t)
            return
        self._send(now, reason)

    def world_is(self, world, reason: str) -> None:
        """The arena is ``world`` now: the replans carry the obstacles and the moved gates the
        controller knows of (the service may not know them), and one is due."""
        original = self.scenario
        known = world.to_mapping()["obstacles"][len(original.obstacles) :]
        gates = [
            {"name": g.name, "left": list(g.left), "right": list(g.right)}
            for g, old in zip(world.gates, original.gates, strict=True)
            if g != old
        ]
        self.base = {**self.base, "obstacles": known, "gates": gates}
        self.world_changed(reason)

    def world_changed(self, reason: str) -> None:
        """The arena changed: replan, and if the trajectory ahead now runs into something,
        brake to rest along it (and stand) until the replan comes."""
        self.policy.invalidate(reason)
        self._brake_if_blocked(reason, order=True)

    def _gate_look(self, tracker) -> np.ndarray:
        """The trajectory's positions for :data:`ORDER_LOOK_S` ahead, about 5 cm apart."""
        points = tracker.ahead(self.runner.rig.pose, ORDER_LOOK_S)
        return points[:: max(1, len(points) // int(ORDER_LOOK_S * 40))]

    def _stand(self, t: float) -> None:
        """Stand where the stop on the path ends, for another :data:`STOP_HOLD_S`, and ask
        again from there in :data:`RETRY_S` (a refusal while stopped)."""
        from balancebot.interface.plan import Waypoint

        runner = self.runner
        end, rest = self._stop
        if runner.trajectory is not None and t >= rest:  # at rest: a fresh stand from here
            rows = stop_on_path(runner.trajectory[-2:], 0.0, 0.0, STOP_DECEL_MPS2, runner.rig.dt)
            runner.adopt_plan([Waypoint(*end[:2], kind="start"), Waypoint(*end[:2])], rows, 0.0)
            self._tracker = None
            self._stop = (end, t)
        self.policy.retry_after(t, RETRY_S, "after a refusal: asking again from the stop")

    def _keep_clear(self, t: float) -> None:
        """While a replan is out, every :data:`CHECK_PERIOD_S`: the trajectory driven is still
        valid against the world known now, else the robot brakes along it."""
        if self._stop is not None or t - self._checked_at < CHECK_PERIOD_S - 1e-9:
            return
        self._checked_at = t
        reason = "the trajectory ahead runs into the arena as it is now"
        if self._brake_if_blocked(reason):
            # The replan out starts where the robot was, not where it stops: ask again.
            self._fetch = None
            self.policy.answered(t, used=False)
            self.policy.invalidate(reason)

    def _brake_if_blocked(self, reason: str, order: bool = False) -> bool:
        """If the trajectory ahead runs into the arena known now (``order``: or no longer
        passes the next gate where it is now, before any other, within
        :data:`ORDER_LOOK_S`): brake to rest along it, in the room there is, and stand (True)."""
        runner = self.runner
        tracker = runner.tracker
        if runner.guard is None or not hasattr(tracker, "ahead") or runner.trajectory is None:
            return False
        ahead = tracker.ahead(runner.rig.pose, BLOCKED_LOOK_S)
        clear = runner.guard.path_clear(ahead)
        if clear and (not order or runner.guard.path_keeps_order(self._gate_look(tracker))):
            return False
        if clear:
            reason = f"{reason}; the trajectory no longer passes the next gate where it is"
        from balancebot.interface.plan import Waypoint

        v = max(0.0, float(getattr(runner.rig, "speed", 0.0) or 0.0))
        decel = stop_decel(v, blocked_at(ahead, runner.guard.path_clear), runner.limits.decel_mps2)
        rows = stop_on_path(runner.trajectory, tracker.tau, v, decel, runner.rig.dt)
        ends = [Waypoint(*rows[0, 1:3], kind="start"), Waypoint(*rows[-1, 1:3])]
        runner.adopt_plan(ends, rows, tau=0.0)
        rest = float(rows[np.flatnonzero(rows[:, 4] > 0.0)[-1] + 1, 0]) if v > 0.0 else 0.0
        end = (float(rows[-1, 1]), float(rows[-1, 2]), float(rows[-1, 3]))
        self._stop = (end, runner.rig.t + rest)
        self._tracker = None
        self.say(
            f"the way ahead is blocked ({reason}): stopping on it at {decel:.2f} m/s^2 "
            "until the replan comes"
        )
        return True

    def passed(self) -> int:
        """Gates passed so far as the robot scores them from its pose at the gates where they
        are now (the guard's scorer); the plan's own count without a guard. A moved gate the
        old plan's reference had crossed already is not passed: the replan must go through it
        where it is now."""
        scorer = getattr(getattr(self.runner, "guard", None), "scorer", None)
        return self.runner.gates_passed if scorer is None else scorer.gates_passed

    def _passed_at_stop(self) -> int:
        """Gates passed once the robot stands where its stop on the path ends: the guard's
        count, and the gate lines the way there crosses (scored on a copy of the guard's
        scorer, from where the robot is to the stop's end: a short stretch along the path)."""
        import copy

        scorer = getattr(getattr(self.runner, "guard", None), "scorer", None)
        if scorer is None:
            return self.passed()
        ahead = copy.deepcopy(scorer)
        x, y = self._stop[0][:2]
        ahead.update(self._stop[1], x, y)
        return ahead.gates_passed

    def request(self) -> dict:
        """The replan request for where the robot is now."""
        rig = self.runner.rig
        x, y, theta = rig.pose
        v = max(0.0, float(getattr(rig, "speed", 0.0) or 0.0))
        if self._stop is not None:  # stopping: the replan starts where the stop ends, at rest
            (x, y, theta), v = self._stop[0], 0.0
        passed = self.passed() if self._stop is None else self._passed_at_stop()
        lap, gate = divmod(passed, max(1, self.gates))
        if lap >= self.laps:
            lap, gate = self.laps - 1, self.gates
        return {
            **self.base,
            "state": {"x": x, "y": y, "theta": theta, "v": v},
            "progress": {"next_gate": gate, "lap": lap + 1},
        }

    @property
    def out_since(self) -> tuple[float, float] | None:
        """While a replan is out: the robot time and the ``now`` it was asked at (a simulator
        faster than the wall clock waits on the answer: ``controller/node/loop.py``)."""
        if self._fetch is None or self._answer is not None:
            return None
        return self._asked_at, self._asked_now

    def _send(self, now: float, reason: str) -> None:
        self._fetch = self.ask(self.request(), now)
        self._asked_at, self._asked_now = self.runner.rig.t, now
        self._gates_at_ask = self.passed()
        self.policy.sent(self._asked_at, reason)
        self.last_reason = reason
        self.say(f"replanning: {reason}")

    def _take(self, now: float) -> None:
        from balancebot.controller.mission.plan_intake import PreparedPlan, prepare_plan
        from balancebot.controller.mission.runner import MissionState
        from balancebot.errors import BalanceBotError

        runner, t = self.runner, self.runner.rig.t
        if self._answer is None:
            try:
                plan = self._fetch.poll(now)
                if plan is not None and not isinstance(plan, PreparedPlan):
                    plan = prepare_plan(plan, runner.limits)  # an in-process answer
                self._answer = plan
                self._took = now - self._asked_now
            except BalanceBotError as exc:
                self._fetch = None
                self.last_error = f"{exc.code}: {exc.message}"
                self.policy.answered(t, used=False)
                if self._stop is not None:
                    # Stopped because the way ahead was blocked: the robot stands (a stop when
                    # no way exists) and asks again from where it stands.
                    self._stand(t)
                    self.say(f"the replan was refused ({self.last_error}); standing, asking again")
                    return
                self.say(f"the replan was refused ({self.last_error}); driving on")
                return
        if self._answer is None:
            self._keep_clear(t)
            return
        if t - self._asked_at < self._took - 1e-9:
            return  # the robot lives the replan's latency as the clock of ``now`` took it
        if self._stop is not None and t < self._stop[1]:
            return  # swapped in once the robot stands where the replan starts
        prepared, at_rest = self._answer, self._stop is not None
        self._fetch, self._stop, self._answer = None, None, None
        used = runner.state == MissionState.DRIVING and prepared.track is not None
        lost = None
        if used:
            age = 0.0 if at_rest else t - self._asked_at
            # Gates passed while the replan was out are behind its plan's start already.
            done = self.passed() - self._gates_at_ask
            runner.adopt_plan(prepared.waypoints, prepared.track, tau=age, gates_done=done)
            self._tracker = None
            duration = getattr(prepared.track, "duration", None)
            if duration is not None:
                end = t + duration - age
                if self._due_end is not None:
                    lost = end - self._due_end
                self._due_end = end
            if self.on_adopt is not None:
                self.on_adopt(prepared.plan)
        self.policy.answered(t, used=used, lost_s=lost)
        self.say(f"replan {'driven' if used else 'not used'} after {t - self._asked_at:.2f} s")

    def telemetry(self) -> dict:
        """What the telemetry says of replanning: count, outstanding, the last reason, and
        how long the last answered one took, what its event lost and what all lost."""
        records = self.policy.log.records
        answered = [r for r in records if r.took_s is not None]
        last = answered[-1] if answered else None
        return {
            "count": len(records),
            "used": sum(1 for r in records if r.used),
            "outstanding": self.policy.outstanding,
            "last_reason": self.last_reason,
            "last_error": self.last_error,
            "last_took_s": None if last is None else last.took_s,
            "last_lost_s": None if last is None else last.lost_s,
            "lost_s": sum(r.lost_s for r in records if r.lost_s is not None),
        }


_INTERRUPTIONS = {"holding": "hold", "released": "take-over", "manual": "take-over"}
"""States whose end back into driving asks for a replan, and what to call them."""
