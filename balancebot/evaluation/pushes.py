"""Pushes on the dynamic simulator: the largest survived, recovery times, the ROB550 hold test,
and the velocity step. Both balance controllers (``cascade``, ``lqr``) run under the same rig.

Every run: the robot is calibrated, then holds its mark (the start pose), balances ``LEAD_S``
and is pushed with :meth:`~balancebot.controller.sim.dynamic_plant.DynamicPlant.apply_push`.
How it holds (``hold``, ``HOLDS``): ``pose``, the runner's
:class:`~balancebot.controller.mission.holds.PoseHold` (the gain profile's position and
heading loops feed ``v_ref, omega_ref`` to the balance controller, as ``balancebot control``
does when it holds); ``zero``, references zero, so the controller holds by itself (the LQR's
integral action on position does; the cascade does not hold a position at all); ``auto``,
``zero`` for the LQR and ``pose`` for the cascade (an outer position loop on top of the LQR's
own fights it: the reference it integrates overshoots the mark).

- :func:`push_response`: one push, recorded ``record_s``. ``pitch_recovery_s``: the last time
  |pitch| is above ``PITCH_BAND`` rad; ``position_recovery_s``: the last time the distance from
  the mark is above ``POSITION_BAND`` m (infinite if it still is at the end, or after a fall).
- :func:`largest_push`: bisection on the impulse between 0 and ``upper`` until the bracket is
  ``tolerance`` N s wide; the largest impulse known survived (no fall within ``record_s``).
- :func:`run_hold`: ROB550's hold test. Pushes come at random, ``rate`` per second on average
  (seeded; ``schedule``, ``SCHEDULES``: ``paced``, gaps uniform between 0.5 and 1.5 times the
  mean gap, as a person pushing now and then; ``poisson``, exponential gaps, which also brings
  bursts of two to four pushes within a second, together a shove of 1 N s or more), each of
  an impulse uniform in ``impulse_range`` N s, a direction
  uniform in [0, 2 pi) and at ``height_m``; scored by the largest true distance from the mark,
  whether it stayed within ``limit_m`` (10 cm) without falling, and the time off balance
  (|pitch| above ``OFF_BALANCE_RAD``).
- :func:`velocity_step`: ``v_ref`` steps from 0 to ``speed`` (no tracker); overshoot of the
  true speed past its final value (mean of the last 0.5 s) as a fraction of it, settling time
  to within 2 % of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.mission.holds import PoseHold
from balancebot.controller.mission.options import TaskOptions
from balancebot.controller.sim.rig import SimRig
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.params import RobotParams

LEAD_S = 1.0
PITCH_BAND = 0.01
"""rad: the pitch has recovered once it stays within this."""
POSITION_BAND = 0.01
"""m: the position has recovered once it stays this near the mark."""
OFF_BALANCE_RAD = 0.1
"""rad: |pitch| beyond this counts as time off balance in the hold test."""
HOLD_LIMIT_M = 0.10
HOLDS: tuple[str, ...] = ("auto", "pose", "zero")
SCHEDULES: tuple[str, ...] = ("paced", "poisson")


@dataclass(frozen=True)
class PushSpec:
    """One push: impulse (N s), height above the axle (m), direction from the heading (rad)."""

    impulse_ns: float
    height_m: float
    direction_rad: float = 0.0


class _ZeroHold:
    def step(self, dt: float, pose) -> tuple[float, float]:
        return 0.0, 0.0


def resolve_hold(hold: str, controller: str) -> str:
    """``pose`` or ``zero`` for ``hold`` (``auto`` picks by controller, see the docstring)."""
    if hold not in HOLDS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"unknown hold {hold!r}: use one of {HOLDS}", "hold"
        )
    if hold == "auto":
        return "zero" if controller == "lqr" else "pose"
    return hold


def _hold_rig(controller: str, profile: GainProfile, seed: int, hold: str, robot=None):
    rig = SimRig("dynamic", profile, seed=seed, controller=controller, record=False, robot=robot)
    rig.start()
    if resolve_hold(hold, controller) == "pose":
        return rig, PoseHold(TaskOptions(profile=profile))
    return rig, _ZeroHold()


def _lead(rig: SimRig, hold) -> None:
    for _ in range(round(LEAD_S / rig.dt)):
        rig.step(*hold.step(rig.dt, rig.pose))


def _distance(rig: SimRig) -> float:
    truth = rig.truth
    return math.hypot(truth.x - rig.start_pose[0], truth.y - rig.start_pose[1])


@dataclass(frozen=True)
class PushResponse:
    """What one push did (SI units; times from the push)."""

    push: PushSpec
    controller: str
    survived: bool
    pitch_recovery_s: float
    position_recovery_s: float
    max_pitch_rad: float
    max_distance_m: float
    t: tuple[float, ...] = field(repr=False)
    pitch: tuple[float, ...] = field(repr=False)
    distance: tuple[float, ...] = field(repr=False)

    def to_json(self) -> dict:
        return {
            "impulse_ns": self.push.impulse_ns,
            "height_m": self.push.height_m,
            "direction_rad": self.push.direction_rad,
            "survived": self.survived,
            "pitch_recovery_s": self.pitch_recovery_s,
            "position_recovery_s": self.position_recovery_s,
            "max_pitch_rad": self.max_pitch_rad,
            "max_distance_m": self.max_distance_m,
        }


def _last_above(t: np.ndarray, y: np.ndarray, band: float) -> float:
    above = np.nonzero(np.abs(y) > band)[0]
    if len(above) == 0:
        return 0.0
    return math.inf if above[-1] == len(y) - 1 else float(t[above[-1]])


def push_response(
    push: PushSpec,
    controller: str = "cascade",
    profile: GainProfile = DEFAULT,
    seed: int = 0,
    record_s: float = 3.0,
    record: bool = True,
    hold: str = "auto",
) -> PushResponse:
    """Hold the mark, push once, record ``record_s`` (see the module docstring)."""
    rig, holder = _hold_rig(controller, profile, seed, hold)
    _lead(rig, holder)
    onset = rig.t
    rig.plant.apply_push(push.impulse_ns, push.height_m, push.direction_rad)
    ts, pitch, distance = [], [], []
    for _ in range(round(record_s / rig.dt)):
        rig.step(*holder.step(rig.dt, rig.pose))
        if record or rig.fallen:
            ts.append(rig.t - onset)
            pitch.append(rig.truth.pitch)
            distance.append(_distance(rig))
        if rig.fallen:
            break
    survived = not rig.fallen
    t_arr, p_arr, d_arr = np.asarray(ts), np.asarray(pitch), np.asarray(distance)
    recovered = survived and record
    return PushResponse(
        push,
        controller,
        survived,
        _last_above(t_arr, p_arr, PITCH_BAND) if recovered else math.inf,
        _last_above(t_arr, d_arr, POSITION_BAND) if recovered else math.inf,
        float(np.max(np.abs(p_arr))) if len(p_arr) else 0.0,
        float(np.max(d_arr)) if len(d_arr) else 0.0,
        tuple(ts),
        tuple(pitch),
        tuple(distance),
    )


@dataclass(frozen=True)
class LargestPush:
    largest_ns: float
    """The largest impulse survived, N s (the bracket's lower end)."""
    failed_ns: float
    """The smallest impulse known to fell the robot, N s (the bracket's upper end; ``upper``
    itself if even that was survived)."""
    tries: int


def largest_push(
    height_m: float,
    direction_rad: float = 0.0,
    controller: str = "cascade",
    profile: GainProfile = DEFAULT,
    seed: int = 0,
    tolerance: float = 0.01,
    upper: float = 3.0,
    record_s: float = 3.0,
    hold: str = "auto",
) -> LargestPush:
    """Bisection on the impulse (see the module docstring)."""

    def survives(impulse: float) -> bool:
        spec = PushSpec(impulse, height_m, direction_rad)
        return push_response(spec, controller, profile, seed, record_s, False, hold).survived

    tries = 1
    if survives(upper):
        return LargestPush(upper, upper, tries)
    lo, hi = 0.0, upper
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        tries += 1
        if survives(mid):
            lo = mid
        else:
            hi = mid
    return LargestPush(lo, hi, tries)


@dataclass(frozen=True)
class HoldOptions:
    """The hold test: ``seconds`` s at the mark, pushes at ``rate`` per second (``schedule``), each
    of an impulse uniform in ``impulse_range`` (N s) at ``height_m`` (m), in a direction uniform
    in [0, 2 pi); passed when the robot never falls and stays within ``limit_m`` (m).
    ``hold``: how it holds the mark (``HOLDS``)."""

    seconds: float = 20.0
    rate: float = 0.5
    impulse_range: tuple[float, float] = (0.2, 0.4)
    height_m: float = 0.0844
    limit_m: float = HOLD_LIMIT_M
    seed: int = 0
    hold: str = "auto"
    schedule: str = "paced"


@dataclass(frozen=True)
class HoldResult:
    options: HoldOptions
    controller: str
    pushes: tuple[tuple[float, PushSpec], ...]
    fell: bool
    fell_at_s: float | None
    max_distance_m: float
    final_distance_m: float
    off_balance_s: float
    trace: tuple[tuple[float, float, float, float], ...] = field(repr=False)
    """(t, x, y, pitch) per period."""

    @property
    def within_limit(self) -> bool:
        return not self.fell and self.max_distance_m <= self.options.limit_m

    def to_json(self) -> dict:
        o = self.options
        return {
            "ok": self.within_limit,
            "task": "hold",
            "controller": self.controller,
            "hold": resolve_hold(o.hold, self.controller),
            "seconds": o.seconds,
            "rate": o.rate,
            "schedule": o.schedule,
            "seed": o.seed,
            "impulse_range_ns": list(o.impulse_range),
            "height_m": o.height_m,
            "limit_m": o.limit_m,
            "pushes": [
                {"t": t, "impulse_ns": p.impulse_ns, "direction_rad": p.direction_rad}
                for t, p in self.pushes
            ],
            "fell": self.fell,
            "fell_at_s": self.fell_at_s,
            "max_distance_m": self.max_distance_m,
            "final_distance_m": self.final_distance_m,
            "within_limit": self.within_limit,
            "off_balance_s": self.off_balance_s,
        }


def push_schedule(options: HoldOptions) -> list[tuple[float, PushSpec]]:
    """The seeded pushes: (time from the start of the hold, push), in time order."""
    rng = np.random.default_rng(options.seed)
    out, t = [], 0.0
    lo, hi = options.impulse_range
    if options.schedule not in SCHEDULES:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"unknown schedule {options.schedule!r}: use one of {SCHEDULES}",
            "schedule",
        )
    while options.rate > 0.0:
        gap = 1.0 / options.rate
        if options.schedule == "poisson":
            t += float(rng.exponential(gap))
        else:
            t += float(rng.uniform(0.5 * gap, 1.5 * gap))
        if t >= options.seconds:
            break
        spec = PushSpec(
            float(rng.uniform(lo, hi)), options.height_m, float(rng.uniform(0, 2 * math.pi))
        )
        out.append((t, spec))
    return out


def run_hold(
    options: HoldOptions,
    controller: str = "cascade",
    profile: GainProfile = DEFAULT,
    robot: RobotParams | None = None,
) -> HoldResult:
    """The ROB550 hold test (see the module docstring) on ``robot`` (default: the nominal)."""
    rig, holder = _hold_rig(controller, profile, options.seed, options.hold, robot)
    schedule = push_schedule(options)
    pending = list(schedule)
    began = rig.t
    max_distance, off, fell_at = 0.0, 0.0, None
    trace = []
    for _ in range(round(options.seconds / rig.dt)):
        now = rig.t - began
        while pending and pending[0][0] <= now:
            _, p = pending.pop(0)
            rig.plant.apply_push(p.impulse_ns, p.height_m, p.direction_rad)
        rig.step(*holder.step(rig.dt, rig.pose))
        truth = rig.truth
        max_distance = max(max_distance, _distance(rig))
        if abs(truth.pitch) > OFF_BALANCE_RAD:
            off += rig.dt
        trace.append((rig.t - began, truth.x, truth.y, truth.pitch))
        if rig.fallen:
            fell_at = rig.t - began
            break
    return HoldResult(
        options,
        controller,
        tuple(schedule),
        rig.fallen,
        fell_at,
        max_distance,
        _distance(rig),
        off,
        tuple(trace),
    )


@dataclass(frozen=True)
class StepResult:
    speed: float
    final_mps: float
    overshoot: float
    settling_time_s: float
    fell: bool

    def to_json(self) -> dict:
        return {
            "speed_mps": self.speed,
            "final_mps": self.final_mps,
            "overshoot": self.overshoot,
            "settling_time_s": self.settling_time_s,
            "fell": self.fell,
        }


def velocity_step(
    speed: float = 0.5,
    controller: str = "cascade",
    profile: GainProfile = DEFAULT,
    seed: int = 0,
    record_s: float = 3.0,
) -> StepResult:
    """``v_ref`` from 0 to ``speed`` after ``LEAD_S`` at rest (see the module docstring)."""
    rig = SimRig("dynamic", profile, seed=seed, controller=controller, record=False)
    rig.start()
    for _ in range(round(LEAD_S / rig.dt)):
        rig.step(0.0, 0.0)
    ts, vs = [], []
    onset = rig.t
    for _ in range(round(record_s / rig.dt)):
        rig.step(speed, 0.0)
        ts.append(rig.t - onset)
        vs.append(rig.truth.v)
        if rig.fallen:
            return StepResult(speed, math.nan, math.inf, math.inf, True)
    t, v = np.asarray(ts), np.asarray(vs)
    final = float(np.mean(v[t >= t[-1] - 0.5]))
    overshoot = max(0.0, float(np.max(v)) - final) / abs(final)
    outside = np.nonzero(np.abs(v - final) > 0.02 * abs(final))[0]
    settling = float(t[outside[-1]]) if len(outside) else 0.0
    return StepResult(speed, final, overshoot, settling, False)
