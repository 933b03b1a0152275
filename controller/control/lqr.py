"""Full-state discrete state feedback beside the cascade (``--controller lqr``); the robot
multiplies.

The gains come from a gain profile file (``lqr_gains.json`` beside this module, made on the
laptop by ``lqr_design.py`` with python-control: LQR and pole placement); this module reads
it with ``json`` alone, so the robot's install never needs python-control or SciPy.

State (``STATE``), each an error from its reference:

- ``position``: distance rolled (encoders plus R x pitch, the body-relative wheel angle made
  absolute) minus the mark, the position where the robot was when ``v_ref`` last became 0, m;
- ``pitch``: pitch minus the reference lean (``pitch_offset``, the trajectory tracker's lean
  feed-forward, plus the small steady lean a speed needs), rad;
- ``speed``: the speed observer's estimate (:class:`SpeedObserver`; without one in the
  profile, the cascade's low-passed speed) minus ``v_ref``, m/s;
- ``pitch_rate``: pitch gyro (bias removed), rad/s;
- ``heading``: the integral of the yaw gyro minus that of ``omega_ref`` since arming, rad;
- ``turn_rate``: the cascade's turn rate minus ``omega_ref``, rad/s;
- ``position_integral``: the integral of ``position``, m s (the hold's integral action).

The speed observer is a steady-state Kalman filter of (position, speed): each period it
predicts with the model's acceleration from last period's measured pitch, pitch rate and turn
rate and the duties the motors got, then corrects with the rolled position. Unlike the
cascade's 10 Hz low-pass it adds no lag, which fast speed feedback cannot bear (the lag put a
poorly damped pole at the Nyquist frequency into the loop), and it smooths the encoder's
count steps.

Two modes: ``hold`` while ``v_ref`` is 0 (``gain``, all seven states: the mark is held with
integral action, ROB550's hold test) and ``drive`` otherwise (``drive_gain``: no position or
integral feedback, the mark follows the robot and the integral is cleared). Tracking a moving
position reference instead would overshoot every speed change: the robot lags the reference
while it leans, then has to catch up (a 0.5 m/s step overshot by 29 % that way, and settled
in 2.1 s). Push recovery (:class:`Recovery`), in ``hold``: when the common duty has been at
its bound ``after_periods`` periods in a row, the gentler recovery gains (on the low-passed
speed) take over until the pitch, pitch rate and speed are calm, then the hold gains come
back linearly over ``blend_periods`` (bumpless: both laws run on the same states).

Law: ``(u_common, u_diff) = -K s + F (v_ref, omega_ref)``; the duties are then
``u_common -+ u_diff`` with the cascade's saturation (common duty clamped to +-1 first, the
differential one to what is left). Anti-windup: the integral only runs while the common duty
is not saturated (or when running it unwinds the saturation), and is clamped to
``integral_limit``; the position and heading errors are leashed to ``position_leash_m`` and
``heading_leash_rad`` (beyond them the reference is dragged along, so a shove far from the mark
asks for no more than a leash's worth of effort). Calibration, tip-over (``tip_angle``),
non-finite inputs and :meth:`estop` are the cascade's (:class:`BalanceController`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from balancebot.controller.control.cascade import BalanceController, CascadeConfig, _LowPass
from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.control.odometry import OdometryParams
from balancebot.errors import BalanceBotError, ErrorCode

STATE: tuple[str, ...] = (
    "position",
    "pitch",
    "speed",
    "pitch_rate",
    "heading",
    "turn_rate",
    "position_integral",
)
INPUTS: tuple[str, ...] = ("common", "differential")
CONTROLLERS: tuple[str, ...] = ("cascade", "lqr")
LQR_GAINS_FILE = Path(__file__).with_name("lqr_gains.json")
"""The shipped gain profile (regenerate: ``python -m balancebot.controller.control.lqr_design``)."""


OBSERVER_INPUTS: tuple[str, ...] = ("pitch", "pitch_rate", "turn_rate", "common", "differential")


@dataclass(frozen=True)
class SpeedObserver:
    """A steady-state Kalman filter of the axle's (position, speed), m and m/s, driven by the
    model's acceleration (``OBSERVER_INPUTS`` of the period before: measured pitch, pitch rate
    and turn rate, the common and differential duties applied) and corrected by the rolled
    position (encoders plus R x pitch). Its speed has no low-pass lag and no encoder-count
    steps, so the speed feedback can be fast.

    transition: Phi, 2 x 2 (position, speed). input: Gamma, 2 rows by ``OBSERVER_INPUTS``.
    gain: M, the correction per m of position innovation (position, speed).
    """

    transition: tuple[tuple[float, float], tuple[float, float]]
    input: tuple[tuple[float, ...], tuple[float, ...]]
    gain: tuple[float, float]

    def to_json(self) -> dict:
        return {
            "inputs": list(OBSERVER_INPUTS),
            "transition": [list(r) for r in self.transition],
            "input": [list(r) for r in self.input],
            "gain": list(self.gain),
        }


@dataclass(frozen=True)
class Recovery:
    """Push recovery: the hold's fast gains give way to gentler ones after a shove.

    gain: K of the recovery (2 x 7, on the low-passed speed), a design that survives pushes
        the fast gains cannot. after_periods: consecutive periods of a saturated common duty
        that start a recovery. calm_pitch_rad, calm_rate_rad_s, calm_speed_mps: the recovery
        ends once |pitch|, |pitch rate| and |speed| are all within these. blend_periods: the
        fast gains then come back linearly over this many periods (bumpless).
    """

    gain: tuple[tuple[float, ...], tuple[float, ...]]
    after_periods: int
    calm_pitch_rad: float
    calm_rate_rad_s: float
    calm_speed_mps: float
    blend_periods: int

    def to_json(self) -> dict:
        return {
            "gain": [list(r) for r in self.gain],
            "after_periods": self.after_periods,
            "calm_pitch_rad": self.calm_pitch_rad,
            "calm_rate_rad_s": self.calm_rate_rad_s,
            "calm_speed_mps": self.calm_speed_mps,
            "blend_periods": self.blend_periods,
        }


@dataclass(frozen=True)
class LqrProfile:
    """The numbers the robot needs (units in the module docstring).

    gain: K, 2 rows (common, differential duty) by the 7 states of ``STATE``.
    feedforward: F, 2 rows (common, differential duty) per (m/s of v_ref, rad/s of omega_ref).
    lean_per_speed: the steady lean a speed needs, rad per m/s (friction), added to the pitch
        reference.
    rate_hz: the control rate the gains were designed for, Hz.
    integral_limit: bound on ``position_integral``, m s. position_leash_m: bound on the
        position error, m. heading_leash_rad: bound on the heading error, rad.
    speed_filter_hz: the speed low-pass's cut-off, Hz (replaces the cascade's).
    drive_gain: K while driving (``v_ref`` not 0), the same shape as ``gain`` with zero
        position and integral columns; None: ``gain`` always.
    speed_observer: the speed estimator (:class:`SpeedObserver`) that replaces the low-pass
        speed in the law; None: the low-passed speed (``speed_filter_hz``).
    """

    name: str
    gain: tuple[tuple[float, ...], tuple[float, ...]]
    feedforward: tuple[tuple[float, float], tuple[float, float]]
    lean_per_speed: float
    rate_hz: float
    integral_limit: float
    position_leash_m: float
    heading_leash_rad: float
    speed_filter_hz: float
    weights: dict
    description: str = ""
    drive_gain: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    speed_observer: SpeedObserver | None = None
    recovery: Recovery | None = None

    def to_json(self) -> dict:
        return {
            "controller": "lqr",
            "name": self.name,
            "description": self.description,
            "state": list(STATE),
            "inputs": list(INPUTS),
            "gain": [list(row) for row in self.gain],
            "feedforward": [list(row) for row in self.feedforward],
            "lean_per_speed": self.lean_per_speed,
            "rate_hz": self.rate_hz,
            "integral_limit": self.integral_limit,
            "position_leash_m": self.position_leash_m,
            "heading_leash_rad": self.heading_leash_rad,
            "speed_filter_hz": self.speed_filter_hz,
            "drive_gain": None if self.drive_gain is None else [list(r) for r in self.drive_gain],
            "speed_observer": None
            if self.speed_observer is None
            else self.speed_observer.to_json(),
            "recovery": None if self.recovery is None else self.recovery.to_json(),
            "weights": self.weights,
        }


def _bad(message: str, field: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message, field)


def _matrix(obj: dict, key: str, rows: int, cols: int) -> tuple[tuple[float, ...], ...]:
    value = obj.get(key)
    if not (isinstance(value, list) and len(value) == rows):
        raise _bad(f"{key} must be {rows} rows of {cols} numbers", key)
    out = []
    for row in value:
        if not (isinstance(row, list) and len(row) == cols):
            raise _bad(f"{key} must be {rows} rows of {cols} numbers", key)
        if not all(isinstance(x, int | float) and math.isfinite(x) for x in row):
            raise _bad(f"{key} holds a non-finite or non-numeric entry", key)
        out.append(tuple(float(x) for x in row))
    return tuple(out)


def _number(obj: dict, key: str, positive: bool = True) -> float:
    value = obj.get(key)
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise _bad(f"{key} must be a finite number", key)
    if positive and value <= 0.0:
        raise _bad(f"{key} must be positive", key)
    return float(value)


def lqr_profile_from_json(obj: dict) -> LqrProfile:
    """An :class:`LqrProfile` from :meth:`LqrProfile.to_json` output, checked field by field."""
    if not isinstance(obj, dict) or obj.get("controller") != "lqr":
        raise _bad('not an LQR gain profile (needs "controller": "lqr")', "controller")
    if obj.get("state") != list(STATE):
        raise _bad(f"state must be {list(STATE)}", "state")
    return LqrProfile(
        name=str(obj.get("name", "custom")),
        description=str(obj.get("description", "")),
        gain=_matrix(obj, "gain", 2, len(STATE)),  # type: ignore[arg-type]
        feedforward=_matrix(obj, "feedforward", 2, 2),  # type: ignore[arg-type]
        lean_per_speed=_number(obj, "lean_per_speed", positive=False),
        rate_hz=_number(obj, "rate_hz"),
        integral_limit=_number(obj, "integral_limit"),
        position_leash_m=_number(obj, "position_leash_m"),
        heading_leash_rad=_number(obj, "heading_leash_rad"),
        speed_filter_hz=_number(obj, "speed_filter_hz"),
        weights=dict(obj.get("weights", {})),
        drive_gain=None
        if obj.get("drive_gain") is None
        else _matrix(obj, "drive_gain", 2, len(STATE)),  # type: ignore[arg-type]
        speed_observer=_observer(obj.get("speed_observer")),
        recovery=_recovery(obj.get("recovery")),
    )


def _recovery(obj) -> Recovery | None:
    if obj is None:
        return None
    if not isinstance(obj, dict):
        raise _bad("recovery must be an object", "recovery")
    try:
        gain = _matrix(obj, "gain", 2, len(STATE))
        calm = [_number(obj, k) for k in ("calm_pitch_rad", "calm_rate_rad_s", "calm_speed_mps")]
    except BalanceBotError as exc:
        raise _bad(f"recovery: {exc.message}", "recovery") from None
    counts = [obj.get(k) for k in ("after_periods", "blend_periods")]
    if not all(isinstance(c, int) and c > 0 for c in counts):
        raise _bad(
            "recovery: after_periods and blend_periods must be positive whole numbers", "recovery"
        )
    return Recovery(gain, counts[0], *calm, counts[1])  # type: ignore[arg-type]


def _observer(obj) -> SpeedObserver | None:
    if obj is None:
        return None
    if not isinstance(obj, dict) or obj.get("inputs") != list(OBSERVER_INPUTS):
        raise _bad(f"speed_observer needs inputs {list(OBSERVER_INPUTS)}", "speed_observer")
    try:
        transition = _matrix(obj, "transition", 2, 2)
        inputs = _matrix(obj, "input", 2, len(OBSERVER_INPUTS))
        (gain,) = _matrix({"gain": [obj.get("gain")]}, "gain", 1, 2)
    except BalanceBotError as exc:
        raise _bad(f"speed_observer: {exc.message}", "speed_observer") from None
    return SpeedObserver(transition, inputs, gain)  # type: ignore[arg-type]


def load_lqr_profile(path: str | Path = LQR_GAINS_FILE) -> LqrProfile:
    """The LQR gain profile in ``path`` (default: the shipped one)."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise _bad(f"cannot read {path}: {exc}", "lqr_gains") from None
    return lqr_profile_from_json(obj)


def _clamp(x: float, bound: float) -> float:
    return bound if x > bound else -bound if x < -bound else x


class LqrController(BalanceController):
    """The LQR law on the cascade's measurements and safety: ``step(sensors, v_ref, omega_ref)``."""

    def __init__(
        self,
        lqr: LqrProfile | None = None,
        geometry: OdometryParams | None = None,
        config: CascadeConfig | None = None,
        profile: GainProfile = DEFAULT,
    ):
        self.lqr = lqr if lqr is not None else load_lqr_profile()
        super().__init__(profile, geometry, config)
        if abs(self.lqr.rate_hz - self.config.rate_hz) > 1e-9:
            raise _bad(
                f"the LQR gains are for {self.lqr.rate_hz:g} Hz, the loop runs at "
                f"{self.config.rate_hz:g} Hz",
                "rate_hz",
            )

    def reset(self) -> None:
        super().reset()
        self._v_filter = _LowPass(self.lqr.speed_filter_hz, self.config.dt)
        self._start_counts: tuple[float, float] | None = None
        self._position_error = 0.0
        self._heading_error = 0.0
        self._integral = 0.0
        self.mode = "hold"
        self.state_vector: tuple[float, ...] = (0.0,) * len(STATE)
        self._estimate: list[float] | None = None
        """The speed observer's (position, speed), m and m/s; None until armed."""
        self._saturated = 0
        """Consecutive hold periods with the common duty at its bound."""
        self._blend = 1.0
        """Weight of the fast hold gains against the recovery's: 0 recovering, 1 fast."""
        self.recovering = False
        self._measured = (0.0, 0.0, 0.0)
        """Last period's pitch, pitch rate and turn rate (the observer's model inputs)."""

    def _rolled(self, sensors) -> float:
        """Distance rolled since arming, m (mean of both wheels, made absolute by the pitch)."""
        counts = (float(sensors.enc_left), float(sensors.enc_right))
        if self._start_counts is None:
            self._start_counts = counts
        g = self.geometry
        left = g.wheel_distance(counts[0] - self._start_counts[0], g.wheel_diameter_left)
        right = g.wheel_distance(counts[1] - self._start_counts[1], g.wheel_diameter_right)
        return 0.5 * (left + right) + 0.5 * g.wheel_diameter * self.pitch

    def _law(
        self, sensors, pitch_rate: float, v_ref: float, omega_ref: float, pitch_offset: float
    ) -> tuple[float, float]:
        lqr, dt = self.lqr, self.config.dt
        if self._start_counts is None:
            # The reference starts where the robot is when it arms: x_ref = rolled.
            self._position_offset = self._rolled(sensors)
            self._reference = 0.0
        rolled = self._rolled(sensors) - self._position_offset
        observed = self._speed(rolled)
        driving = v_ref != 0.0 and lqr.drive_gain is not None
        # The drive gains were designed on the low-passed speed; the hold's on the observer's.
        speed = observed
        if driving:
            # Driving: speed control; the mark is wherever the robot is when v_ref is 0 again.
            self._reference = rolled
            self._integral = 0.0
        self.mode = "drive" if driving else "hold"
        error = rolled - self._reference
        if abs(error) > lqr.position_leash_m:
            self._reference = rolled - math.copysign(lqr.position_leash_m, error)
            error = rolled - self._reference
        turn = float(sensors.gyro_yaw) - self.calibration.gyro_yaw_bias
        self._heading_error = _clamp(
            self._heading_error + (turn - omega_ref) * dt, lqr.heading_leash_rad
        )
        lean = pitch_offset + lqr.lean_per_speed * v_ref
        self.pitch_setpoint = lean
        s = (
            error,
            self.pitch - lean,
            speed - v_ref,
            pitch_rate,
            self._heading_error,
            self.omega - omega_ref,
            self._integral,
        )
        self.state_vector = s
        gain = lqr.drive_gain if driving and lqr.drive_gain is not None else lqr.gain
        u_common, u_diff = self._linear(gain, s, v_ref, omega_ref)
        if not driving and lqr.recovery is not None:
            u_common, u_diff = self._recover(lqr.recovery, s, u_common, u_diff, v_ref, omega_ref)
        k_c = gain[0]
        # Conditional integration: run the integral only where it does not push the common
        # duty further into saturation (its gain's sign says which way it pushes).
        push = -k_c[-1] * error
        if not driving and (abs(u_common) < 1.0 or push * u_common < 0.0):
            self._integral = _clamp(self._integral + error * dt, lqr.integral_limit)
        self._measured = (self.pitch, pitch_rate, self.omega)
        return u_common, u_diff

    def _linear(self, gain, s, v_ref: float, omega_ref: float) -> tuple[float, float]:
        (k_c, k_d), (f_c, f_d) = gain, self.lqr.feedforward
        u_common = f_c[0] * v_ref + f_c[1] * omega_ref
        u_diff = f_d[0] * v_ref + f_d[1] * omega_ref
        for kc, kd, x in zip(k_c, k_d, s, strict=True):
            u_common -= kc * x
            u_diff -= kd * x
        return u_common, u_diff

    def _recover(
        self, rec: Recovery, s, u_common: float, u_diff: float, v_ref: float, omega_ref: float
    ) -> tuple[float, float]:
        """Push recovery (:class:`Recovery`): the duties of the fast hold law, or of the
        recovery's gains (on the low-passed speed) after a shove, blended back when calm."""
        if self.recovering:
            calm = (
                abs(s[1]) <= rec.calm_pitch_rad
                and abs(s[3]) <= rec.calm_rate_rad_s
                and abs(self.v - v_ref) <= rec.calm_speed_mps
            )
            if calm:
                self.recovering = False
        if not self.recovering and self._blend >= 1.0:
            bound = 1.0 / self.voltage_scale
            self._saturated = self._saturated + 1 if abs(u_common) >= bound else 0
            if self._saturated >= rec.after_periods:
                self.recovering, self._blend, self._saturated = True, 0.0, 0
        if not self.recovering and self._blend < 1.0:
            self._blend = min(1.0, self._blend + 1.0 / rec.blend_periods)
        if self._blend >= 1.0:
            return u_common, u_diff
        slow = (s[0], s[1], self.v - v_ref, *s[3:])
        r_common, r_diff = self._linear(rec.gain, slow, v_ref, omega_ref)
        b = self._blend
        return b * u_common + (1.0 - b) * r_common, b * u_diff + (1.0 - b) * r_diff

    def _speed(self, rolled: float) -> float:
        """The speed the law feeds back, m/s: the observer's (predicted with last period's
        inputs, then corrected by ``rolled``) or, without one, the cascade's low-passed one."""
        observer = self.lqr.speed_observer
        if observer is None:
            return self.v
        if self._estimate is None:
            self._estimate = [rolled, self.v]
        (p00, p01), (p10, p11) = observer.transition
        (a0, a1, a2, a3, a4), (b0, b1, b2, b3, b4) = observer.input
        # What the motors got last period, in the law's units (duty at the nominal voltage).
        scale = self.voltage_scale
        common = 0.5 * (self.duty.left + self.duty.right) / scale
        diff = 0.5 * (self.duty.right - self.duty.left) / scale
        pitch, rate, turn = self._measured
        x, v = self._estimate
        x, v = (
            p00 * x + p01 * v + a0 * pitch + a1 * rate + a2 * turn + a3 * common + a4 * diff,
            p10 * x + p11 * v + b0 * pitch + b1 * rate + b2 * turn + b3 * common + b4 * diff,
        )
        innovation = rolled - x
        self._estimate = [x + observer.gain[0] * innovation, v + observer.gain[1] * innovation]
        return self._estimate[1]


def make_controller(
    kind: str,
    profile: GainProfile = DEFAULT,
    geometry: OdometryParams | None = None,
    config: CascadeConfig | None = None,
) -> BalanceController:
    """``cascade`` (the report's, with ``profile``) or ``lqr`` (the shipped gain profile; the
    pose loops of the trackers still take ``profile``)."""
    if kind == "cascade":
        return BalanceController(profile, geometry, config)
    if kind == "lqr":
        return LqrController(None, geometry, config, profile)
    raise _bad(f"unknown controller {kind!r}: use one of {CONTROLLERS}", "controller")
