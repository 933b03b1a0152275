"""PID block: closed-form responses, anti-windup, the derivative filter, the slew limiter."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.control.pid import Pid, PidGains, SlewLimiter


def _first_order_step(a: float, b: float, x: float, u: float, dt: float) -> float:
    """Exact zero-order-hold step of dx/dt = -a x + b u."""
    decay = math.exp(-a * dt)
    return decay * x + (1.0 - decay) * b / a * u


def test_p_control_of_first_order_plant_matches_discrete_closed_form():
    a, b, kp, r, dt = 2.0, 3.0, 1.5, 1.0, 0.01
    pid = Pid(PidGains(kp=kp))
    decay = math.exp(-a * dt)
    gain = (1.0 - decay) * b / a
    pole = decay - gain * kp
    x_ss = gain * kp * r / (1.0 - pole)
    x = 0.0
    for k in range(1, 400):
        x = _first_order_step(a, b, x, pid.step(dt, r, x), dt)
        assert x == pytest.approx(x_ss * (1.0 - pole**k), rel=1e-9, abs=1e-12)


def test_pi_with_pole_cancellation_gives_first_order_closed_loop():
    # ki / kp = a cancels the plant pole: x(t) = r (1 - exp(-kp b t)) in continuous time.
    a, b, kp, r, dt = 4.0, 2.0, 3.0, 0.7, 1e-4
    pid = Pid(PidGains(kp=kp, ki=kp * a))
    x, t = 0.0, 0.0
    for _ in range(int(1.0 / dt)):
        x = _first_order_step(a, b, x, pid.step(dt, r, x), dt)
        t += dt
        assert x == pytest.approx(r * (1.0 - math.exp(-kp * b * t)), abs=2e-3 * r)
    assert x == pytest.approx(r, rel=1e-2)


def _saturated_run(gains: PidGains) -> tuple[int, float]:
    """Drive an integrator plant into saturation, then reverse the set-point.

    Returns the steps the output needs to leave the positive limit after the reversal, and the
    integral term at the reversal.
    """
    pid, x, dt = Pid(gains), 0.0, 0.01
    for _ in range(500):
        u = pid.step(dt, 100.0, x)
        x += 0.001 * u * dt
    integral_term = gains.ki * pid.integral
    for k in range(2000):
        u = pid.step(dt, -1.0, x)
        x += 0.001 * u * dt
        if u < gains.output_limit:
            return k, integral_term
    return 2000, integral_term


def test_clamping_anti_windup_leaves_saturation_at_once():
    steps, integral_term = _saturated_run(PidGains(kp=0.02, ki=1.0, output_limit=1.0))
    assert steps <= 1
    assert integral_term <= 1.0
    # A block that may integrate freely holds the output at the limit much longer; emulate it
    # with a huge output limit that the clamp never reaches.
    unclamped = Pid(PidGains(kp=0.02, ki=1.0))
    for _ in range(500):
        unclamped.step(0.01, 100.0, 0.0)
    assert unclamped.gains.ki * unclamped.integral > 100 * integral_term


def test_integral_limit_bounds_the_integral_term():
    pid = Pid(PidGains(kp=0.0, ki=2.0, integral_limit=0.3))
    for _ in range(1000):
        pid.step(0.01, 1.0, 0.0)
    assert 2.0 * pid.integral == pytest.approx(0.3)
    assert pid.output == pytest.approx(0.3)


def test_derivative_is_on_measurement_so_setpoint_steps_do_not_kick():
    pid = Pid(PidGains(kp=0.0, kd=1.0))
    pid.step(0.01, 0.0, 0.0)
    assert pid.step(0.01, 5.0, 0.0) == 0.0
    assert pid.step(0.01, 5.0, 0.01) < 0.0


def test_derivative_filter_is_first_order_with_the_cutoff():
    # A ramp of slope 1 in the measurement: the filtered derivative approaches -kd exponentially
    # with time constant 1 / (2 pi f_c), sample by sample.
    fc, dt = 40.0, 0.001
    pid = Pid(PidGains(kd=1.0, derivative_cutoff_hz=fc))
    pid.step(dt, 0.0, 0.0)
    for k in range(1, 40):
        out = pid.step(dt, 0.0, k * dt)
        expected = -(1.0 - math.exp(-2.0 * math.pi * fc * k * dt))
        assert out == pytest.approx(expected, rel=1e-9)


def test_a_rate_sensor_replaces_the_differenced_measurement():
    # With a gyro-like rate input the derivative ignores the measurement's jumps.
    fc, dt = 40.0, 0.01
    pid = Pid(PidGains(kd=2.0, derivative_cutoff_hz=fc))
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * dt)
    filtered = 0.0
    for measurement in (0.0, 5.0, -3.0, 1.0):
        out = pid.step(dt, 0.0, measurement, rate=0.5)
        filtered += alpha * (0.5 - filtered)
        assert out == pytest.approx(-2.0 * filtered)


def test_derivative_filter_attenuates_noise_above_cutoff():
    def amplitude(freq_hz: float) -> float:
        pid, dt = Pid(PidGains(kd=1.0)), 0.001
        outs = [pid.step(dt, 0.0, math.sin(2 * math.pi * freq_hz * k * dt)) for k in range(3000)]
        return max(abs(o) for o in outs[1000:]) / (2 * math.pi * freq_hz)

    assert amplitude(2.0) == pytest.approx(1.0, rel=0.02)
    assert amplitude(400.0) < 0.15


def test_reset_clears_state():
    pid = Pid(PidGains(kp=1.0, ki=1.0, kd=1.0))
    for k in range(10):
        pid.step(0.01, 1.0, 0.1 * k)
    pid.reset()
    fresh = Pid(pid.gains)
    assert pid.step(0.01, 1.0, 0.5) == fresh.step(0.01, 1.0, 0.5)


@given(
    kp=st.floats(-100, 100),
    ki=st.floats(-100, 100),
    kd=st.floats(-10, 10),
    limit=st.floats(0.01, 5.0),
    data=st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), min_size=1, max_size=40),
)
def test_output_never_exceeds_its_limit(kp, ki, kd, limit, data):
    pid = Pid(PidGains(kp=kp, ki=ki, kd=kd, output_limit=limit))
    for setpoint, measurement in data:
        assert abs(pid.step(0.01, setpoint, measurement)) <= limit


def test_slew_limiter_ramps_at_its_rate():
    slew = SlewLimiter(2.0)
    values = [slew.step(0.1, 1.0) for _ in range(8)]
    assert values[:5] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    assert values[-1] == 1.0


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError):
        Pid(PidGains(output_limit=0.0))
    with pytest.raises(ValueError):
        Pid(PidGains()).step(0.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        SlewLimiter(0.0)
