"""Odometry on hand-computed arcs, gyrodometry, and UMBmark recovering injected errors."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.control.odometry import Odometry, OdometryParams
from balancebot.evaluation.umbmark import calibrate, umbmark_correction
from balancebot.geometry.angles import wrap_angle

D, B = 0.08, 0.2
CPR = 1000.0
PARAMS = OdometryParams(
    wheel_diameter_left=D, wheel_diameter_right=D, wheel_base=B, counts_per_rev=CPR
)


def counts(distance: float, diameter: float = D) -> float:
    """Counts for a wheel of ``diameter`` to roll ``distance`` metres (eq. 12 inverted)."""
    return distance * CPR / (math.pi * diameter)


def test_eq12_one_revolution_is_pi_d():
    assert PARAMS.wheel_distance(CPR, D) == pytest.approx(math.pi * D)
    assert PARAMS.wheel_distance(-CPR / 2, 0.1) == pytest.approx(-math.pi * 0.05)


def test_single_step_uses_the_midpoint_heading():
    # Left 0.1 m, right 0.12 m: d = 0.11, dtheta = 0.02 / 0.2 = 0.1 rad.
    odo = Odometry(PARAMS)
    odo.update(0.0, 0.0)
    pose = odo.update(counts(0.1), counts(0.12))
    assert pose.theta == pytest.approx(0.1)
    assert pose.x == pytest.approx(0.11 * math.cos(0.05))
    assert pose.y == pytest.approx(0.11 * math.sin(0.05))


def test_quarter_circle_arc_ends_where_geometry_says():
    # Turning left on a radius of 0.5 m about (0, 0.5): the quarter circle ends at (0.5, 0.5).
    radius, n = 0.5, 200
    arc_left, arc_right = (radius - B / 2) * math.pi / 2, (radius + B / 2) * math.pi / 2
    odo = Odometry(PARAMS)
    odo.update(0.0, 0.0)
    for k in range(1, n + 1):
        pose = odo.update(counts(arc_left * k / n), counts(arc_right * k / n))
    assert pose.theta == pytest.approx(math.pi / 2)
    # Midpoint integration shortens each chord by d (1 - sinc(dtheta / 2)): ~ 1e-6 m here.
    assert pose.x == pytest.approx(0.5, abs=1e-5)
    assert pose.y == pytest.approx(0.5, abs=1e-5)
    assert odo.distance == pytest.approx(radius * math.pi / 2)


def test_spin_on_the_spot_keeps_position():
    odo = Odometry(PARAMS)
    odo.update(0.0, 0.0)
    spin = B / 2 * 2 * math.pi  # one full turn
    pose = odo.update(counts(-spin), counts(spin))
    assert pose.theta == pytest.approx(2 * math.pi)
    assert math.hypot(pose.x, pose.y) == pytest.approx(0.0, abs=1e-12)


def test_per_wheel_diameters_enter_eq12():
    params = OdometryParams(0.08, 0.09, B, CPR)
    odo = Odometry(params)
    odo.update(0.0, 0.0)
    pose = odo.update(counts(0.1, 0.08), counts(0.1, 0.09))
    assert pose.theta == pytest.approx(0.0, abs=1e-12)
    assert pose.x == pytest.approx(0.1)


def test_gyrodometry_takes_the_gyro_only_when_they_disagree():
    params = PARAMS.with_heading("gyrodometry")
    odo = Odometry(params)
    odo.update(0.0, 0.0)
    dt = 0.01
    # Encoders say 0.1 rad; the gyro agrees within the threshold: the encoders are used.
    agree = 0.1 + 0.5 * params.gyro_threshold_rad
    odo.update(counts(-0.01), counts(0.01), yaw_rate=agree / dt, dt=dt)
    assert odo.theta == pytest.approx(0.1)
    assert odo.gyro_steps == 0
    # A wheel slips: encoders say 0.1 rad, the gyro 0.02 rad: the gyro wins.
    odo.update(counts(-0.02), counts(0.0), yaw_rate=0.02 / dt, dt=dt)
    assert odo.theta == pytest.approx(0.12)
    assert odo.gyro_steps == 1


def test_gyro_heading_removes_the_bias():
    odo = Odometry(PARAMS.with_heading("gyro"), gyro_bias=0.01)
    odo.update(0.0, 0.0)
    for _ in range(100):
        odo.update(0.0, 0.0, yaw_rate=0.51, dt=0.01)
    assert odo.theta == pytest.approx(0.5)


@given(st.floats(-50.0, 50.0))
def test_wrap_angle_range(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-9)
    assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-9)


def _arc(pose, d_left, d_right, base):
    """Exact pose after both wheels roll d_left, d_right at constant curvature."""
    x, y, th = pose
    ds, dth = (d_left + d_right) / 2, (d_right - d_left) / base
    if abs(dth) < 1e-12:
        return x + ds * math.cos(th), y + ds * math.sin(th), th
    r = ds / dth
    return (
        x + r * (math.sin(th + dth) - math.sin(th)),
        y - r * (math.cos(th + dth) - math.cos(th)),
        th + dth,
    )


def _square_runner(true_left: float, true_right: float, true_base: float, side: float):
    """An ideal robot that drives a square exactly as its odometry believes it does.

    Each leg commands the wheel counts that the believed parameters give for a straight side or
    a 90 degree turn on the spot; the truth rolls those counts on the true wheels. Odometry ends
    at the origin, so the truth end position is the truth - odometry error.
    """

    def run(believed: OdometryParams, direction: str) -> tuple[float, float]:
        sign = -1.0 if direction == "cw" else 1.0
        pose = (0.0, 0.0, 0.0)
        legs = [
            (side, side),
            (-sign * believed.wheel_base * math.pi / 4, sign * believed.wheel_base * math.pi / 4),
        ]
        for _ in range(4):
            for d_left, d_right in legs:
                c_left = counts(d_left, believed.wheel_diameter_left)
                c_right = counts(d_right, believed.wheel_diameter_right)
                pose = _arc(
                    pose,
                    math.pi * true_left * c_left / CPR,
                    math.pi * true_right * c_right / CPR,
                    true_base,
                )
        return pose[0], pose[1]

    return run


@pytest.mark.parametrize("e_d, e_b", [(1.01, 1.0), (1.0, 1.05), (0.99, 1.03), (1.012, 0.96)])
def test_umbmark_recovers_injected_diameter_and_base_errors(e_d, e_b):
    true_right, true_left = 2 * D / (1 + 1 / e_d), 2 * D / (1 + e_d)
    runner = _square_runner(true_left, true_right, B * e_b, side=1.0)
    history = calibrate(runner, PARAMS, side=1.0, runs=1, passes=3)
    first, last = history[0], history[-1]
    # One pass is first order: within 20 % of the injected error; three passes converge.
    assert first.e_d - 1 == pytest.approx(e_d - 1, rel=0.2, abs=3e-3)
    assert first.e_b - 1 == pytest.approx(e_b - 1, rel=0.2, abs=3e-3)
    p = last.params
    assert p.wheel_diameter_right / p.wheel_diameter_left == pytest.approx(e_d, rel=1e-5)
    assert p.wheel_base == pytest.approx(B * e_b, rel=1e-5)
    assert p.wheel_diameter == pytest.approx(D)
    # Borenstein & Feng: calibration improves the systematic error at least tenfold.
    assert last.e_max_syst < first.e_max_syst / 10


def test_umbmark_score_and_centres():
    result = umbmark_correction([(0.1, 0.0), (0.3, 0.0)], [(0.0, 0.1)], 1.0, PARAMS)
    assert result.cg_cw == pytest.approx((0.2, 0.0))
    assert result.e_max_syst == pytest.approx(0.2)
    assert result.beta == pytest.approx(0.2 / -4.0)
    assert result.alpha == pytest.approx(0.2 / -4.0)
    with pytest.raises(ValueError):
        umbmark_correction([], [(0.0, 0.0)], 1.0, PARAMS)


def test_a_lean_is_no_motion():
    # The encoders count the wheels against the body: leaning forward by 0.2 rad on the spot
    # reads 0.2 rad of wheel turn backwards on both sides, which the pitch gives back.
    lean = 0.2
    back = -lean * CPR / (2.0 * math.pi)
    odo = Odometry(PARAMS)
    odo.update(0.0, 0.0, pitch=0.0)
    pose = odo.update(back, back, pitch=lean)
    assert math.hypot(pose.x, pose.y) == pytest.approx(0.0, abs=1e-12)
    # Rolling 0.1 m while leaning: the wheels turned 0.1 m's worth, the encoders less.
    pose = odo.update(back + counts(0.1), back + counts(0.1), pitch=lean)
    assert pose.x == pytest.approx(0.1)
    # Without the pitch (a body that does not lean) the counts are taken as they are.
    plain = Odometry(PARAMS)
    plain.update(0.0, 0.0)
    assert plain.update(back, back).x == pytest.approx(-lean * D / 2)
