"""The report's cascade (Fig. 1) from sensor samples to PWM duties, with IMU calibration and safety.

Inner loops, in parallel: the Pitch Angle Controller (pitch error -> duty) and the Turning
Velocity Controller (turn-rate error -> differential duty). The Linear Velocity Controller sets
the pitch set-point. Outside them, :class:`PoseLoops` holds the Position Controller (distance ->
linear velocity) and the Heading Controller (heading error -> turning velocity); the trackers
(``rtr.py``, ``pursuit.py``) use them or their own laws to produce ``(v_ref, omega_ref)``.

    duty_left  = u_pitch - u_turn,   duty_right = u_pitch + u_turn   (+ u_turn turns left)
    u_pitch = -PID_pitch(theta_sp, theta) + k_v,ff v_ref,   theta_sp = PID_v(v_ref, v)
    u_turn  =  PID_turn(omega_ref, omega) + k_w,ff omega_ref

The feed-forwards (``gains.py``) supply the back-EMF duty a steady speed or turn needs. The
pitch loop's derivative uses the pitch gyro by default (``pitch_rate_source``; the report
differentiates the angle, which is much noisier); the turning rate comes from the yaw gyro by
default (``turn_rate_source``; the report's encoder rate is quantised to 0.12 rad/s per count
and over-reads when the wheels scrub).

The pitch output is clamped to +-1 first and the turn output to what is left, ``1 - |u_pitch|``,
so turning never takes the authority balancing needs; the duties are then within +-1.

Measurements (report II.B), corrected where the report is wrong:

- Pitch: the raw IMU angle is unwrapped by 2 pi (the report subtracts 2 pi when it is > 0 because
  upright reads near +-pi; here the branch cut is put opposite the first sample, which is the
  same rule for such a sensor and also works for one that reads 0 upright), then the mean of the
  first ``calibration_samples`` samples, taken at rest upright, is subtracted; the duties are
  zero meanwhile. The gyro biases are averaged over the first ``gyro_calibration_samples``
  (the robot balancing at rest after the first few).
- Wheel speeds from encoder deltas (eq. 4-5, in rad/s rather than RPM). The encoders turn with
  the body, so the axle speed is ``v = (v_l + v_r) / 2 + R pitch_rate`` (the report omits the
  pitch-rate term, which makes every lean look like motion). Encoder turning rate
  ``omega = (v_r - v_l)/b`` (eq. 6 carries a stray 2 pi and a 60 that belong to eq. 4). Both
  pass first-order low-passes (``speed_filter_hz``, ``turn_filter_hz``).

Battery: the duty a loop asks for is a fraction of the battery voltage, so a sagging battery
would weaken every loop. As rc_balance does (``gain x V_NOMINAL / vBatt``), the loops' outputs
are scaled by ``nominal_battery_v / battery_v`` (``battery_v`` low-passed from the samples'
``Sensors.battery_v``; a sample without it, NaN, leaves the scale alone), so the loops see the
same volts per unit of output at any voltage until the duty saturates.

Safety: ``fallen`` when |pitch| > ``tip_angle`` (0.85 rad, rc_balance's TIP_ANGLE); ``disarmed``
on a non-finite sensor value or :meth:`BalanceController.estop`. Both latch (duty 0) until
:meth:`BalanceController.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from balancebot.controller.control.gains import GainProfile
from balancebot.controller.control.odometry import OdometryParams
from balancebot.controller.control.pid import Pid
from balancebot.geometry.angles import wrap_angle


class ControllerState(StrEnum):
    CALIBRATING = "calibrating"
    ARMED = "armed"
    FALLEN = "fallen"
    DISARMED = "disarmed"


@dataclass(frozen=True)
class CascadeConfig:
    """Settings of the cascade besides its gains.

    rate_hz: control rate, Hz (report: 100 Hz, the IMU's DMP rate).
    calibration_samples: IMU samples averaged for the pitch offset (report: 3).
    gyro_calibration_samples: samples averaged for the gyro biases (the first ones at rest,
        the robot balancing still after the pitch samples), 1 s at 100 Hz.
    tip_angle: |pitch| beyond which the robot has fallen, rad (rc_balance: 0.85).
    speed_filter_hz: low-pass cut-off of the linear speed, Hz (one count is 26 mm/s at 100 Hz).
    turn_filter_hz: low-pass cut-off of the turning rate, Hz.
    pitch_rate_compensation: add R x pitch rate to the encoder speed (see module docstring).
    turn_rate_source: "encoders" (report eq. 6, corrected) or "gyro" (the yaw gyro).
    pitch_rate_source: the pitch loop's derivative from "angle" (the report: the differenced
        IMU angle, low-passed at 40 Hz) or "gyro" (the pitch gyro, much less noisy).
    nominal_battery_v: the voltage the gains were tuned at, V (11.1 V, ``params.py``).
    battery_filter_hz: low-pass cut-off of the measured battery voltage, Hz (the PWM ripple and
        the current's steps are not the pack's state).
    voltage_compensation: scale the outputs by nominal / measured voltage (module docstring).
    """

    rate_hz: float = 100.0
    calibration_samples: int = 3
    gyro_calibration_samples: int = 100
    tip_angle: float = 0.85
    speed_filter_hz: float = 10.0
    turn_filter_hz: float = 40.0
    pitch_rate_compensation: bool = True
    turn_rate_source: str = "gyro"
    pitch_rate_source: str = "gyro"
    nominal_battery_v: float = 11.1
    battery_filter_hz: float = 2.0
    voltage_compensation: bool = True

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class Duty:
    """PWM duties for the left and right motors, each in [-1, 1]."""

    left: float
    right: float


ZERO_DUTY = Duty(0.0, 0.0)


class ImuCalibration:
    """The report's pitch calibration (2 pi unwrap, mean of the first samples) and gyro biases.

    The pitch offset is the mean of the first ``samples`` (report: 3); the gyro biases are the
    means of the first ``gyro_samples``, which go on being collected while the robot balances at
    rest (three noisy samples would leave a bias error larger than the bias itself).
    """

    def __init__(self, samples: int, gyro_samples: int | None = None):
        if samples < 1:
            raise ValueError("calibration needs at least one sample")
        self.samples = samples
        self.gyro_samples = max(samples, gyro_samples if gyro_samples is not None else samples)
        self._reference: float | None = None
        self._pitch_sum = 0.0
        self._gyro_sums = [0.0, 0.0]
        self._count = 0
        self.pitch_offset = 0.0
        self.gyro_pitch_bias = 0.0
        self.gyro_yaw_bias = 0.0

    @property
    def done(self) -> bool:
        """The pitch offset is known (the controller may arm)."""
        return self._count >= self.samples

    @property
    def gyro_done(self) -> bool:
        return self._count >= self.gyro_samples

    def unwrap(self, raw: float) -> float:
        assert self._reference is not None
        return raw - 2.0 * math.pi * round((raw - self._reference) / (2.0 * math.pi))

    def add(self, raw_pitch: float, gyro_pitch: float, gyro_yaw: float) -> None:
        """One sample taken at rest (ignored once the gyro biases are complete)."""
        if self.gyro_done:
            return
        if self._reference is None:
            self._reference = raw_pitch
        self._count += 1
        if self._count <= self.samples:
            self._pitch_sum += self.unwrap(raw_pitch)
            self.pitch_offset = self._pitch_sum / self._count
        self._gyro_sums[0] += gyro_pitch
        self._gyro_sums[1] += gyro_yaw
        self.gyro_pitch_bias = self._gyro_sums[0] / self._count
        self.gyro_yaw_bias = self._gyro_sums[1] / self._count

    def pitch(self, raw: float) -> float:
        """Calibrated pitch, rad (+ leaning forward), continuous through the wrap."""
        return wrap_angle(self.unwrap(raw) - self.pitch_offset)


class _LowPass:
    def __init__(self, cutoff_hz: float, dt: float):
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
        self.value = 0.0

    def step(self, x: float) -> float:
        self.value += self.alpha * (x - self.value)
        return self.value


class BalanceController:
    """Pitch, velocity and turn loops: ``step(sensors, v_ref, omega_ref) -> Duty``.

    ``sensors`` is any object with the fields of ``balancebot.controller.sensors.Sensors``
    (cumulative encoder counts, raw IMU pitch, gyro rates).
    """

    def __init__(
        self,
        profile: GainProfile,
        geometry: OdometryParams | None = None,
        config: CascadeConfig | None = None,
    ):
        self.profile = profile
        self.geometry = geometry if geometry is not None else OdometryParams()
        self.config = config if config is not None else CascadeConfig()
        if self.config.turn_rate_source not in ("encoders", "gyro"):
            raise ValueError("turn_rate_source must be 'encoders' or 'gyro'")
        if self.config.pitch_rate_source not in ("angle", "gyro"):
            raise ValueError("pitch_rate_source must be 'angle' or 'gyro'")
        self.reset()

    def reset(self) -> None:
        """Back to calibrating, all loops and filters cleared."""
        cfg = self.config
        self.state = ControllerState.CALIBRATING
        self.reason = ""
        self.calibration = ImuCalibration(cfg.calibration_samples, cfg.gyro_calibration_samples)
        self._pitch_pid = Pid(self.profile.pitch)
        self._velocity_pid = Pid(self.profile.velocity)
        self._turn_pid = Pid(self.profile.turn)
        self._v_filter = _LowPass(cfg.speed_filter_hz, cfg.dt)
        self._omega_filter = _LowPass(cfg.turn_filter_hz, cfg.dt)
        self._battery_filter = _LowPass(cfg.battery_filter_hz, cfg.dt)
        self.battery_v = math.nan
        """The low-passed battery voltage, V (NaN until a sample carries one)."""
        self._last_counts: tuple[float, float] | None = None
        self.pitch = 0.0
        self.v = 0.0
        self.omega = 0.0
        self.pitch_setpoint = 0.0
        self.duty = ZERO_DUTY

    @property
    def active(self) -> bool:
        """True while calibrating or armed (not fallen, not disarmed)."""
        return self.state in (ControllerState.CALIBRATING, ControllerState.ARMED)

    def estop(self, reason: str = "estop") -> None:
        """Disarm now; the duties stay zero until :meth:`reset`."""
        self._stop(ControllerState.DISARMED, reason)

    def _stop(self, state: ControllerState, reason: str) -> Duty:
        self.state = state
        self.reason = reason
        self.duty = ZERO_DUTY
        return self.duty

    def _speeds(self, sensors, gyro_pitch: float) -> None:
        counts = (float(sensors.enc_left), float(sensors.enc_right))
        if self._last_counts is None:
            self._last_counts = counts
        g, dt = self.geometry, self.config.dt
        v_left = g.wheel_distance(counts[0] - self._last_counts[0], g.wheel_diameter_left) / dt
        v_right = g.wheel_distance(counts[1] - self._last_counts[1], g.wheel_diameter_right) / dt
        self._last_counts = counts
        v = 0.5 * (v_left + v_right)
        if self.config.pitch_rate_compensation:
            v += 0.5 * g.wheel_diameter * gyro_pitch
        self.v = self._v_filter.step(v)
        # Until its bias is known the gyro cannot close the turn loop: the loop would turn the
        # robot at whatever rate makes the biased gyro read the running estimate, and the
        # estimate would learn that rate as bias. The encoders hold the heading meanwhile.
        if self.config.turn_rate_source == "gyro" and self.calibration.gyro_done:
            omega = float(sensors.gyro_yaw) - self.calibration.gyro_yaw_bias
        else:
            omega = (v_right - v_left) / g.wheel_base
        self.omega = self._omega_filter.step(omega)

    def step(
        self, sensors, v_ref: float = 0.0, omega_ref: float = 0.0, pitch_offset: float = 0.0
    ) -> Duty:
        """One control period on a new sensor sample; returns the duties to apply.

        ``pitch_offset`` (rad) is added to the velocity loop's pitch set-point: the pitch impulse
        experiment drives the pitch loop through it.
        """
        state = self.state
        if state is ControllerState.FALLEN or state is ControllerState.DISARMED:
            return ZERO_DUTY
        isfinite = math.isfinite
        if not (
            isfinite(sensors.enc_left)
            and isfinite(sensors.enc_right)
            and isfinite(sensors.pitch_raw)
            and isfinite(sensors.gyro_pitch)
            and isfinite(sensors.gyro_yaw)
            and isfinite(v_ref)
            and isfinite(omega_ref)
            and isfinite(pitch_offset)
        ):
            return self._stop(ControllerState.DISARMED, "non-finite sensor data or reference")
        self._battery(getattr(sensors, "battery_v", math.nan))
        if state is ControllerState.CALIBRATING:
            self.calibration.add(sensors.pitch_raw, sensors.gyro_pitch, sensors.gyro_yaw)
            self._speeds(sensors, 0.0)
            if self.calibration.done:
                self.state = ControllerState.ARMED
            return ZERO_DUTY
        if not self.calibration.gyro_done:
            self.calibration.add(sensors.pitch_raw, sensors.gyro_pitch, sensors.gyro_yaw)
        pitch_rate = float(sensors.gyro_pitch) - self.calibration.gyro_pitch_bias
        self.pitch = self.calibration.pitch(sensors.pitch_raw)
        if abs(self.pitch) > self.config.tip_angle:
            return self._stop(ControllerState.FALLEN, f"|pitch| {abs(self.pitch):.2f} rad")
        self._speeds(sensors, pitch_rate)
        u_pitch, u_turn = self._law(sensors, pitch_rate, v_ref, omega_ref, pitch_offset)
        u_pitch *= self.voltage_scale
        u_turn *= self.voltage_scale
        u_pitch = 1.0 if u_pitch > 1.0 else -1.0 if u_pitch < -1.0 else u_pitch
        headroom = 1.0 - abs(u_pitch)
        u_turn = headroom if u_turn > headroom else -headroom if u_turn < -headroom else u_turn
        # |u_pitch| + |u_turn| <= 1 already; the clamp guards rounding.
        left = max(-1.0, min(1.0, u_pitch - u_turn))
        right = max(-1.0, min(1.0, u_pitch + u_turn))
        self.duty = Duty(left, right)
        return self.duty

    def _law(
        self, sensors, pitch_rate: float, v_ref: float, omega_ref: float, pitch_offset: float
    ) -> tuple[float, float]:
        """The common and differential duties before saturation (Fig. 1's loops).

        Called once armed, with the pitch, speed and turn rate of this period measured
        (``self.pitch``, ``self.v``, ``self.omega``); :meth:`step` then scales both by the
        battery's ``voltage_scale``, clamps the common duty to +-1 and the differential one to
        what is left. Other laws (``lqr.py``) override it.
        """
        dt = self.config.dt
        self.pitch_setpoint = self._velocity_pid.step(dt, v_ref, self.v) + pitch_offset
        rate = pitch_rate if self.config.pitch_rate_source == "gyro" else None
        # The pitch loop's error is measurement - set-point: leaning forward needs forward drive.
        u_pitch = -self._pitch_pid.step(dt, self.pitch_setpoint, self.pitch, rate)
        u_pitch += self.profile.velocity_feedforward * v_ref
        u_turn = self._turn_pid.step(dt, omega_ref, self.omega)
        return u_pitch, u_turn + self.profile.turn_feedforward * omega_ref

    def _battery(self, volts: float) -> None:
        if not (math.isfinite(volts) and volts > 0.0):
            return
        if math.isnan(self.battery_v):
            self._battery_filter.value = volts
        self.battery_v = self._battery_filter.step(volts)

    @property
    def voltage_scale(self) -> float:
        """Factor on the loops' outputs: nominal / measured voltage (1 when unknown or off)."""
        cfg = self.config
        if not cfg.voltage_compensation or not math.isfinite(self.battery_v):
            return 1.0
        return cfg.nominal_battery_v / self.battery_v


class PoseLoops:
    """The outer Position and Heading Controllers of Fig. 1 (their PIDs from the profile)."""

    def __init__(self, profile: GainProfile):
        self.position = Pid(profile.position)
        self.heading = Pid(profile.heading)

    def reset(self) -> None:
        self.position.reset()
        self.heading.reset()

    def linear_velocity(self, dt: float, along_track_error: float) -> float:
        """Linear-velocity reference, m/s, for the signed distance still to go (m)."""
        return self.position.step(dt, 0.0, -along_track_error)

    def turning_velocity(self, dt: float, theta: float, target_heading: float) -> float:
        """Turning-velocity reference, rad/s; the error is wrapped so it turns the short way.

        Report eq. 9 maps an error beyond +-pi to ``-error +- pi``, a misprint: the intended
        (and implemented) map wraps it into [-pi, pi) by adding or subtracting 2 pi.
        """
        return self.heading.step(dt, theta + wrap_angle(target_heading - theta), theta)
