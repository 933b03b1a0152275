"""A PID block as the report uses it (section II.B): derivative low-passed at 40 Hz.

Three choices beyond the textbook form, each for a reason:

- The derivative acts on the measurement, not the error, so a set-point step (the outer loops
  change set-points every period) gives no derivative kick.
- A rate sensor may stand in for the differentiated measurement (``step(..., rate=gyro)``):
  the pitch loop can use the gyro, which is far less noisy than a differentiated angle.
- The derivative passes a first-order low-pass of cut-off ``derivative_cutoff_hz`` (the report's
  40 Hz), discretised exactly for a zero-order-hold input: ``a = 1 - exp(-2 pi f_c dt)``. The
  filter state starts at the first measured slope so a fresh block has no filter transient.
- Integral anti-windup by clamping (conditional integration): the integral only grows when the
  output is not saturated or when the error drives the output back inside its limits; the
  integral term itself is bounded by ``integral_limit``. A saturated loop therefore leaves
  saturation as soon as its error changes sign instead of unwinding a large stored integral.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PidGains:
    """Gains and limits of one PID block (the units depend on the loop; see ``gains.py``).

    kp: proportional gain, output units per measurement unit.
    ki: integral gain, output units per (measurement unit x second).
    kd: derivative gain, output units per (measurement unit / second).
    output_limit: the output is clamped to [-output_limit, +output_limit]; ``inf`` = no clamp.
    integral_limit: bound on the integral term ``ki * integral`` (output units); ``inf`` = none.
    derivative_cutoff_hz: cut-off frequency of the derivative's first-order low-pass, in hertz
        (report section II.B: 40 Hz); ``inf`` = no filter.
    """

    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    output_limit: float = math.inf
    integral_limit: float = math.inf
    derivative_cutoff_hz: float = 40.0

    def scaled(self, factor: float) -> PidGains:
        """The same block with kp, ki and kd all multiplied by ``factor``."""
        return PidGains(
            self.kp * factor,
            self.ki * factor,
            self.kd * factor,
            self.output_limit,
            self.integral_limit,
            self.derivative_cutoff_hz,
        )

    def to_json(self) -> dict:
        """The gains as JSON numbers; an infinite limit (none) is ``null``."""

        def finite(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {
            "kp": self.kp,
            "ki": self.ki,
            "kd": self.kd,
            "output_limit": finite(self.output_limit),
            "integral_limit": finite(self.integral_limit),
            "derivative_cutoff_hz": finite(self.derivative_cutoff_hz),
        }


class Pid:
    """One PID loop. ``step(dt, setpoint, measurement)`` returns the clamped output."""

    def __init__(self, gains: PidGains):
        if gains.output_limit <= 0.0 or gains.integral_limit < 0.0:
            raise ValueError("PID limits must be positive")
        if gains.derivative_cutoff_hz <= 0.0:
            raise ValueError("derivative cut-off must be positive")
        self.gains = gains
        self._alpha_dt = 0.0
        self._alpha = 1.0
        self.reset()

    def reset(self) -> None:
        """Forget the integral, the filtered derivative and the last measurement."""
        self.integral = 0.0
        self.derivative = 0.0
        self._last_measurement: float | None = None
        self.output = 0.0

    def _filtered_slope(self, dt: float, measurement: float, rate: float | None) -> float:
        if rate is None:
            if self._last_measurement is None:
                self._last_measurement = measurement
                return 0.0
            slope = (measurement - self._last_measurement) / dt
        else:
            slope = rate
        self._last_measurement = measurement
        if dt != self._alpha_dt:
            cutoff = self.gains.derivative_cutoff_hz
            self._alpha_dt = dt
            # exp(-inf) = 0: an infinite cut-off passes the slope unfiltered.
            self._alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
        self.derivative += self._alpha * (slope - self.derivative)
        return self.derivative

    def step(
        self, dt: float, setpoint: float, measurement: float, rate: float | None = None
    ) -> float:
        """Advance one period of ``dt`` seconds and return the output.

        ``rate`` is the measurement's time derivative from a sensor, if there is one; without it
        the derivative is the difference of successive measurements.
        """
        if dt <= 0.0:
            raise ValueError("dt must be positive")
        g = self.gains
        error = setpoint - measurement
        d_term = -g.kd * self._filtered_slope(dt, measurement, rate) if g.kd != 0.0 else 0.0
        p_term = g.kp * error
        i_term = g.ki * self.integral
        unclamped = p_term + i_term + d_term
        saturated = abs(unclamped) >= g.output_limit
        if g.ki != 0.0 and (not saturated or unclamped * error < 0.0):
            candidate = self.integral + error * dt
            if abs(g.ki * candidate) <= g.integral_limit:
                self.integral = candidate
            else:
                self.integral = math.copysign(g.integral_limit / abs(g.ki), candidate)
            i_term = g.ki * self.integral
        out = p_term + i_term + d_term
        limit = g.output_limit
        self.output = limit if out > limit else -limit if out < -limit else out
        return self.output


class SlewLimiter:
    """Limits how fast a reference may change: at most ``rate`` units per second.

    A balancing robot cannot follow a velocity step (it must lean first); the trackers pass their
    references through one of these so the cascade sees ramps.
    """

    def __init__(self, rate: float, value: float = 0.0):
        if rate <= 0.0:
            raise ValueError("slew rate must be positive")
        self.rate = rate
        self.value = value

    def reset(self, value: float = 0.0) -> None:
        self.value = value

    def step(self, dt: float, target: float) -> float:
        limit = self.rate * dt
        self.value += max(-limit, min(limit, target - self.value))
        return self.value
