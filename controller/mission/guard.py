"""The mission's guard: gates scored from the pose, and the collision monitor on every command.

Pure (no Zenoh). A :class:`MissionGuard` sits between whatever makes the velocity commands
(``cmd_vel`` by hand, or a tracker driving the plan) and the cascade: :meth:`~MissionGuard.filter`
passes each period's command through the collision monitor of the mode in force, and
:meth:`~MissionGuard.observe` scores the pose the period ended at
(:class:`~balancebot.controller.mission.gate_scoring.GateScorer`).

The monitor's obstacles follow the gate rule of docs/interface.md, "Scenario files" as the robot
scores it: the
posts, obstacles and walls always; the bar of every gate not yet passed in this lap, except
the next gate's, which is closed only from its exit side (it may be passed, but only in its
own direction).

Modes (``--guard``), per kind of driving:

- ``manual`` (``cmd_vel``): :data:`MANUAL_MONITOR`, a 3 cm stop margin;
- ``plan`` (a tracker): :data:`PLAN_MONITOR`, a last guard with a 1 cm margin, inside the
  plan's own clearance, so it does not slow a trajectory that keeps that clearance. The
  trajectory tracker hands it the path it is about to drive, which it sweeps instead of the
  commanded arc, against posts, obstacles and walls only (the gate bars are a rule the
  trajectory was verified against, not a thing to hit).

Each is ``on``, ``slow-only`` or ``off`` (``collision_monitor.GUARD_MODES``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balancebot.controller.mission.gate_scoring import Crossing, GateScorer
from balancebot.controller.tracking.collision_monitor import (
    GUARD_MODES,
    CollisionMonitor,
    MonitorParams,
    VelocityGuard,
)
from balancebot.controller.tracking.monitor_obstacles import monitor_obstacles
from balancebot.geometry.gates import make_gate
from balancebot.model import margins
from balancebot.scenario.model import Scenario

MANUAL_MONITOR = MonitorParams(stop_margin_m=0.03)
"""The monitor for driving by hand: stops 3 cm short of an obstacle."""
PLAN_MONITOR = MonitorParams(
    stop_margin_m=margins.PLAN_STOP_MARGIN_M,
    margin_floor_m=margins.STOP_MARGIN_FLOOR_M,
    margin_per_speed_s=margins.STOP_MARGIN_PER_SPEED_S,
)
"""The monitor for a tracker on the plan: a last guard, 1 cm short of an obstacle at speed and
less when creeping (``model/margins.py``: a gate narrower than 1 cm a side is passed slowly)."""
RECOVERY_MPS2 = 1.0
"""m/s² at which a speed the guard cut comes back (the runner's own slew limit)."""
STOPPED_SPEED = 0.05
"""m/s below which the robot counts as stopped, for the mission's end."""
DRIVING = ("manual", "plan")


@dataclass(frozen=True)
class GuardModes:
    """The guard's mode for each kind of driving: ``on``, ``slow-only`` or ``off``."""

    manual: str = "on"
    plan: str = "on"

    def __post_init__(self) -> None:
        for kind in DRIVING:
            if getattr(self, kind) not in GUARD_MODES:
                raise ValueError(
                    f"guard mode for {kind} must be one of {', '.join(GUARD_MODES)}, "
                    f"got {getattr(self, kind)!r}"
                )

    @classmethod
    def parse(cls, values: Sequence[str]) -> GuardModes:
        """From ``--guard`` values: ``MODE`` for both, or ``manual=MODE`` / ``plan=MODE``;
        later values win. Raises ValueError naming what is wrong."""
        modes = {"manual": "on", "plan": "on"}
        for value in values:
            kind, sep, mode = value.partition("=")
            if not sep:
                kind, mode = "", kind
            if kind and kind not in DRIVING:
                raise ValueError(
                    f"unknown kind of driving {kind!r} in {value!r}: use manual or plan"
                )
            if mode not in GUARD_MODES:
                raise ValueError(
                    f"unknown guard mode {mode!r}: use one of {', '.join(GUARD_MODES)}"
                )
            for k in (kind,) if kind else DRIVING:
                modes[k] = mode
        return cls(**modes)

    def to_json(self) -> dict:
        return {"manual": self.manual, "plan": self.plan}


def forward_speed(rig) -> float:
    """A rig's forward speed, m/s: the cascade's estimate (the kinematic plant has no cascade:
    its true speed)."""
    if rig.kind == "kinematic":
        return rig.truth.v
    return rig.controller.v


def guarded_step(
    rig,
    guard: MissionGuard | None,
    v: float,
    omega: float,
    *,
    manual: bool,
    pitch_offset: float = 0.0,
    ahead=None,
) -> float:
    """Step ``rig`` one period with ``(v, omega)`` through ``guard`` (None: straight to the
    cascade), and score the pose it got to. ``pitch_offset`` is the tracker's lean
    feed-forward (rad); a command the guard cuts drops it, since the lean was for the planned
    acceleration, not the braking the guard asks. ``ahead``: the path the tracker is about to
    drive (a trajectory's), checked instead of the commanded arc. Returns the share of the
    command's speed the guard let through (1: all of it; a trajectory tracker's reference
    slows by it, ``TrajectoryTracker.guard_share``)."""
    if guard is None:
        rig.step(v, omega, pitch_offset)
        return 1.0
    guarded_v, guarded_omega = guard.filter(rig.dt, rig.pose, v, omega, manual=manual, ahead=ahead)
    lean = pitch_offset if (guarded_v, guarded_omega) == (v, omega) else 0.0
    rig.step(guarded_v, guarded_omega, lean)
    guard.observe(rig.t, rig.pose, forward_speed(rig))
    return abs(guarded_v) / abs(v) if abs(v) > 0.0 else 1.0


class MissionGuard:
    """Gate scoring and the collision monitor for one mission on ``scenario``."""

    def __init__(
        self,
        scenario: Scenario,
        modes: GuardModes | None = None,
        *,
        manual: MonitorParams = MANUAL_MONITOR,
        plan: MonitorParams = PLAN_MONITOR,
    ) -> None:
        self.modes = modes if modes is not None else GuardModes()
        self.scenario = scenario
        self.scorer = GateScorer.for_scenario(scenario)
        obstacles = monitor_obstacles(scenario)
        self._guards = {
            kind: VelocityGuard(CollisionMonitor(obstacles, params), mode, RECOVERY_MPS2)
            for kind, params, mode in (
                ("manual", manual, self.modes.manual),
                ("plan", plan, self.modes.plan),
            )
        }
        self.kind = "plan"
        """The kind of driving of the last command filtered."""
        self.periods = {"slow": 0, "stop": 0}
        """Control periods in which the guard slowed or stopped the command."""
        self.stopped_at: float | None = None
        """When the robot first stood still after the mission's last gate, s."""
        self._monitor = self._guards["manual"].monitor
        self._gate_index = np.arange(len(self.scorer.gates))
        self._kept_open: set[int] = set()
        """Gates closed again by a new lap whose bar the footprint still overlaps: open until
        it is off them (the pass of a lap's last gate ends on its bar)."""

    def restart(self) -> None:
        """Score the mission from its start again (the robot was re-armed at the start pose:
        the jump there is no path driven)."""
        self.scorer = GateScorer.for_scenario(self.scenario)
        self.stopped_at = None
        self._kept_open = set()

    def update_world(self, scenario: Scenario) -> None:
        """The arena changed (docs/interface.md, "Arena updates"): the monitors see its
        obstacles and gates now, the scorer scores the gates where they are (its count goes on)."""
        obstacles = monitor_obstacles(scenario)
        for guard in self._guards.values():
            guard.monitor = CollisionMonitor(obstacles, guard.monitor.params)
        self._monitor = self._guards["manual"].monitor
        self.scorer.move_gates([make_gate(g, scenario.robot.radius) for g in scenario.gates])

    def path_clear(self, points) -> bool:
        """Whether the footprint along ``points`` ((n, 2) m) clears every post, obstacle and wall
        (bars open: a planned path may cross gates the rule opens on the way)."""
        bars = np.zeros(len(self.scorer.gates), dtype=bool)
        return bool(np.all(self._monitor.path_clearances(points, bars) > 0.0))

    def path_keeps_order(self, points) -> bool:
        """Whether the path ``points`` ((n, 2) m, from where the robot is) passes the gate due
        next, where it is now, before any other gate line, if it meets a gate line at all (a
        trajectory planned before a gate moved may pass beside it or cross another first).
        Scored on a copy of the scorer: the count is not touched."""
        import copy

        scorer = copy.deepcopy(self.scorer)
        if not scorer.gates:
            return True
        gate = scorer.gates[scorer.next_index]
        right, normal, tangent = (np.asarray(v) for v in (gate.right, gate.normal, gate.tangent))
        side = (np.asarray(points, dtype=float) - right) @ normal
        for k, (x, y) in enumerate(points):
            crossings = scorer.update(0.0, float(x), float(y))
            if crossings:
                return crossings[0].result == "counted"
            if k and side[k - 1] < 0.0 <= side[k]:  # across its line, in its direction...
                along = float((np.asarray((x, y)) - right) @ tangent)
                if not 0.0 <= along <= gate.width:  # ...beside its posts
                    return False
        return True

    @property
    def verdict(self):
        return self._guards[self.kind].verdict

    def bars_closed(self, x: float, y: float) -> np.ndarray:
        """Per gate, whether its bar is an obstacle now (see the module docstring)."""
        scorer = self.scorer
        closed = self._gate_index >= scorer.next_index  # passed this lap: open
        if len(closed):
            closed[scorer.next_index] = scorer.exit_side(scorer.next_index, x, y)
        if self._kept_open:
            on_bar = self._on_bars(x, y)
            self._kept_open = {i for i in self._kept_open if on_bar[i]}
            closed[list(self._kept_open)] = False
        return closed

    def _on_bars(self, x: float, y: float) -> np.ndarray:
        """Per gate, whether the footprint at ``(x, y)`` overlaps its bar."""
        lo = len(self._monitor.obstacles.circles)
        return self._monitor.clearances(x, y)[lo : lo + len(self.scorer.gates)] < 0.0

    def filter(
        self, dt: float, pose, v: float, omega: float, *, manual: bool, ahead=None
    ) -> tuple[float, float]:
        """The command to give the cascade for ``(v, omega)`` (m/s, rad/s) at ``pose``
        (``ahead``: the path about to be driven, if the tracker follows one)."""
        self.kind = "manual" if manual else "plan"
        guard = self._guards[self.kind]
        if guard.mode == "off":
            return v, omega
        bars = self.bars_closed(pose[0], pose[1])
        if ahead is not None:
            # A trajectory was verified against the gate rule when it was planned; a bar is no
            # physical thing to run into, and the path ahead crosses gates that the rule opens
            # on the way (or loops round a post to reach one). Posts, obstacles and walls stay.
            bars = np.zeros_like(bars)
        out = guard.step(dt, pose, v, omega, bars, ahead)
        if guard.verdict.state in self.periods:
            self.periods[guard.verdict.state] += 1
        return out

    def observe(self, t: float, pose, speed: float) -> list[Crossing]:
        """Score the pose a period ended at (time ``t``, s; forward speed, m/s)."""
        laps = self.scorer.laps
        crossings = self.scorer.update(t, pose[0], pose[1])
        if self.scorer.laps != laps:
            self._kept_open = set(np.nonzero(self._on_bars(pose[0], pose[1]))[0].tolist())
        if self.scorer.complete and self.stopped_at is None and abs(speed) < STOPPED_SPEED:
            self.stopped_at = t
        return crossings

    def mission_time(self, started_at: float | None) -> float | None:
        """Seconds from ``started_at`` to standing still after the last gate (None: not yet)."""
        if started_at is None or self.stopped_at is None:
            return None
        return self.stopped_at - started_at

    def progress(self, started_at: float | None) -> dict:
        """The scoring and guard fields of a telemetry message."""
        guard = self._guards[self.kind]
        verdict = guard.verdict.to_json() if guard.mode != "off" else _OFF
        return {
            **self.scorer.progress(started_at),
            "guard": {**verdict, "mode": guard.mode, "driving": self.kind},
        }

    def summary(self, started_at: float | None, dt: float) -> dict:
        """The scoring and guard fields of the mission's summary."""
        progress = self.scorer.progress(started_at)
        del progress["last_crossing"]
        return {
            **progress,
            "mission_time_s": self.mission_time(started_at),
            "crossings": [c.to_json() for c in self.scorer.crossings],
            "guard": {
                "modes": self.modes.to_json(),
                "slowed_s": self.periods["slow"] * dt,
                "stopped_s": self.periods["stop"] * dt,
            },
        }


_OFF = {"state": "clear", "obstacle": None, "clearance_m": None}
"""What an ``off`` guard reports: it never acts, and it measures nothing."""
