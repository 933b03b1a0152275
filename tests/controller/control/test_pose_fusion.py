"""The pose estimator: its algebra against numpy, convergence, a step correction, latency
compensation, outliers, dropouts and late samples."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.control.pose_fusion import (
    FUSED,
    ODOMETRY,
    FusionParams,
    PoseFusion,
    local_increment,
    split_increment,
)
from balancebot.interface.mocap import MocapSample

DT = 0.01


def compose(pose, inc):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (pose[0] + c * inc[0] - s * inc[1], pose[1] + s * inc[0] + c * inc[1], pose[2] + inc[2])


def arc(t: float, v: float = 0.8, omega: float = 0.6) -> tuple[float, float, float]:
    """A pose at time t on a circle driven at v (m/s) and omega (rad/s) from the origin."""
    theta = omega * t
    return (v / omega * math.sin(theta), v / omega * (1.0 - math.cos(theta)), theta)


small = st.floats(-0.05, 0.05)


@given(small, small, st.floats(-0.2, 0.2), st.floats(0.0, 1.0), st.floats(-math.pi, math.pi))
def test_a_split_increment_composes_back_exactly(dx, dy, dth, f, heading):
    start = (0.3, -0.2, heading)
    first, rest = split_increment((dx, dy, dth), f)
    whole, halves = compose(start, (dx, dy, dth)), compose(compose(start, first), rest)
    assert halves == pytest.approx(whole, abs=1e-12)


@given(small, small, st.floats(-0.2, 0.2), st.floats(-math.pi, math.pi))
def test_local_increment_inverts_composition(dx, dy, dth, heading):
    start = (1.0, 2.0, heading)
    assert local_increment(start, compose(start, (dx, dy, dth))) == pytest.approx(
        (dx, dy, dth), abs=1e-12
    )


def test_prediction_and_update_match_the_textbook_ekf_in_numpy():
    params = FusionParams()
    fusion = PoseFusion(params, pose=(0.2, -0.1, 0.7))
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    P0 = fusion.covariance
    inc = (0.012, 0.001, 0.03)
    fusion.advance(DT, compose((0.0, 0.0, 0.0), inc))
    c, s = math.cos(0.7), math.sin(0.7)
    F = np.array([[1, 0, -s * inc[0] - c * inc[1]], [0, 1, c * inc[0] - s * inc[1]], [0, 0, 1]])
    q_xy = params.sigma_distance**2 * math.hypot(*inc[:2]) + params.sigma_drift_xy**2 * DT
    q_th = params.sigma_turn**2 * inc[2] + params.sigma_drift_theta**2 * DT
    P1 = F @ P0 @ F.T + np.diag([q_xy, q_xy, q_th])
    assert fusion.covariance == pytest.approx(P1, rel=1e-12, abs=1e-15)

    x1 = np.array(fusion.pose)
    z = x1 + np.array([0.004, -0.003, 0.01])
    R = np.diag([params.sigma_xy**2] * 2 + [params.sigma_theta**2])
    K = P1 @ np.linalg.inv(P1 + R)
    assert fusion.add(MocapSample(DT, *z))
    assert fusion.pose == pytest.approx(x1 + K @ (z - x1), abs=1e-12)
    assert fusion.covariance == pytest.approx((np.eye(3) - K) @ P1, abs=1e-15)


def test_converges_from_a_wrong_start_and_says_fused():
    rng = np.random.default_rng(1)
    truth = (0.5, 0.3, 0.2)
    fusion = PoseFusion(pose=(0.53, 0.28, 0.25))
    assert fusion.source == ODOMETRY
    for k in range(60):  # half a second at 120 Hz, standing still
        t = k / 120.0
        fusion.advance(t, (0.0, 0.0, 0.0))
        noise = rng.normal(0.0, [0.001, 0.001, 0.005])
        fusion.add(MocapSample(t, *(np.array(truth) + noise)))
    assert math.dist(fusion.pose[:2], truth[:2]) < 0.001
    assert abs(fusion.pose[2] - truth[2]) < 0.005
    assert fusion.source == FUSED
    assert fusion.stats.accepted == 60


def _settled() -> PoseFusion:
    fusion = PoseFusion()
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 50):
        fusion.advance(k * DT, (0.0, 0.0, 0.0))
        fusion.add(MocapSample(k * DT, 0.0, 0.0, 0.0))
    return fusion


def test_a_small_step_is_followed_smoothly():
    """The wheels slipped 5 mm that the encoders never saw: the capture pulls the estimate."""
    fusion = _settled()
    errors = []
    for k in range(50, 110):
        fusion.advance(k * DT, (0.0, 0.0, 0.0))
        assert fusion.add(MocapSample(k * DT, 0.005, 0.0, 0.0))
        errors.append(0.005 - fusion.pose[0])
    assert errors[0] > 0.001  # one sample is weighed, not believed outright
    assert all(b < a for a, b in itertools.pairwise(errors))
    assert errors[-1] < 0.0005


def test_a_large_step_is_doubted_then_reacquired():
    """4 cm is far outside what the settled filter expects: rejected until the run is long."""
    fusion = _settled()
    run = fusion.params.reacquire_after
    for k in range(50, 50 + run - 1):
        fusion.advance(k * DT, (0.0, 0.0, 0.0))
        assert not fusion.add(MocapSample(k * DT, 0.04, 0.0, 0.0))
    assert abs(fusion.pose[0]) < 1e-6
    fusion.advance((50 + run) * DT, (0.0, 0.0, 0.0))
    assert fusion.add(MocapSample((50 + run) * DT, 0.04, 0.0, 0.0))
    assert fusion.stats.reacquired == 1
    assert fusion.pose[0] == pytest.approx(0.04, abs=1e-9)


def _drive(latency: float, stamp_at_arrival: bool, rate: float = 120.0) -> float:
    """Mean position error driving an arc on odometry that over-reads distance by 2 %, with
    samples ``latency`` late, stamped at capture (or, wrongly, at arrival)."""
    fusion = PoseFusion()
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    odometry = (0.0, 0.0, 0.0)
    pending, errors, next_capture = [], [], 0.0
    for k in range(1, 400):
        t = k * DT
        inc = local_increment(arc(t - DT), arc(t))
        odometry = compose(odometry, (1.02 * inc[0], 1.02 * inc[1], inc[2]))
        fusion.advance(t, odometry)
        while next_capture <= t:
            pending.append((next_capture, arc(next_capture)))
            next_capture += 1.0 / rate
        while pending and pending[0][0] + latency <= t:
            captured, pose = pending.pop(0)
            fusion.add(MocapSample(t if stamp_at_arrival else captured, *pose))
        if k > 100:
            errors.append(math.dist(fusion.pose[:2], arc(t)[:2]))
    return float(np.mean(errors))


def test_latency_is_compensated_by_replaying_the_odometry():
    compensated = _drive(latency=0.05, stamp_at_arrival=False)
    naive = _drive(latency=0.05, stamp_at_arrival=True)
    # 50 ms at 0.8 m/s is 4 cm behind: the naive filter lags by a large part of it.
    assert naive > 0.01
    assert compensated < 0.002
    assert compensated < naive / 10


def test_an_outlier_is_rejected_and_a_persistent_disagreement_is_reacquired():
    params = FusionParams(reacquire_after=5)
    fusion = PoseFusion(params)
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 30):
        fusion.advance(k * DT, (0.0, 0.0, 0.0))
        fusion.add(MocapSample(k * DT, 0.0, 0.0, 0.0))
    before = fusion.pose
    assert not fusion.add(MocapSample(0.29, 0.3, 0.1, 2.0))
    assert fusion.pose == pytest.approx(before, abs=1e-9)
    assert fusion.stats.rejected == 1
    assert fusion.add(MocapSample(0.29, 0.0005, 0.0, 0.0))  # a good sample ends the run
    for _ in range(5):  # the robot really is elsewhere (carried): five in a row
        accepted = fusion.add(MocapSample(0.29, 0.5, -0.5, math.pi - 0.1))
    assert accepted and fusion.stats.reacquired == 1
    assert fusion.pose == pytest.approx((0.5, -0.5, math.pi - 0.1), abs=1e-9)


def test_a_heading_sample_across_pi_is_an_inlier():
    fusion = PoseFusion(pose=(0.0, 0.0, math.pi - 0.001))
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    assert fusion.add(MocapSample(0.0, 0.0, 0.0, -math.pi + 0.001))
    # The estimate stays unwrapped, near +pi.
    assert abs(fusion.pose[2] - math.pi) < 0.002


def test_a_dropout_goes_on_by_odometry_and_says_so():
    params = FusionParams(timeout_s=0.25)
    fusion = PoseFusion(params)
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 100):
        fusion.advance(k * DT, arc(k * DT))
        fusion.add(MocapSample(k * DT, *arc(k * DT)))
    assert fusion.source == FUSED
    offset = np.subtract(fusion.pose, arc(0.99))
    sources = []
    for k in range(100, 200):  # a second without samples: odometry alone
        fusion.advance(k * DT, arc(k * DT))
        sources.append(fusion.source)
    assert sources[20] == FUSED and sources[30] == ODOMETRY and sources[-1] == ODOMETRY
    # Dead reckoning from where the last fix left it: the same motion as the odometry.
    rel_before = local_increment(tuple(np.subtract(arc(0.99), offset)), fusion.pose)
    assert np.allclose(rel_before, local_increment(arc(0.99), arc(1.99)), atol=2e-3)
    fusion.add(MocapSample(1.99, *arc(1.99)))
    assert fusion.source == FUSED


def test_a_sample_older_than_the_history_is_late_and_one_from_the_future_is_now():
    fusion = PoseFusion(FusionParams(history_s=0.2))
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 100):
        fusion.advance(k * DT, (k * DT * 0.5, 0.0, 0.0))
    assert not fusion.add(MocapSample(0.5, 0.25, 0.0, 0.0))
    assert fusion.stats.late == 1
    assert fusion.add(MocapSample(1.5, 0.49, 0.0, 0.0))
    # Applied to the newest state (0.495 by odometry), which moves towards it.
    assert 0.49 < fusion.pose[0] < 0.4945


def test_non_finite_samples_are_rejected():
    fusion = PoseFusion()
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    assert not fusion.add(MocapSample(0.0, math.nan, 0.0, 0.0))
    assert not fusion.add(MocapSample(math.inf, 0.0, 0.0, 0.0))
    assert fusion.stats.rejected == 2


def test_history_is_bounded():
    fusion = PoseFusion(FusionParams(history_s=0.5))
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 2000):
        t = k * DT
        fusion.advance(t, (0.3 * t, 0.0, 0.0))
        fusion.add(MocapSample(t - 0.013, 0.3 * (t - 0.013), 0.0, 0.0))
    assert len(fusion._history) < 2 * 0.5 / DT + 5


@pytest.mark.parametrize(
    ("field", "value"), [("sigma_xy", 0.0), ("gate", -1.0), ("timeout_s", math.nan)]
)
def test_bad_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        FusionParams(**{field: value})


def test_a_real_jump_is_told_then_believed():
    """A skid the encoders never see: capture disagrees (said), then after a run of
    ``reacquire_after`` consistent samples the estimate jumps to it (said no longer)."""
    fusion = PoseFusion(pose=(0.0, 0.0, 0.0))
    fusion.advance(0.0, (0.0, 0.0, 0.0))
    assert fusion.disagreement_m is None and not fusion.disagrees
    told = []
    for k in range(1, fusion.params.reacquire_after + 1):
        t = k * DT
        fusion.advance(t, (0.0, 0.0, 0.0))  # the wheels did not turn
        fusion.add(MocapSample(t, 0.0, 0.3, 0.0))  # the robot is 0.3 m to the side
        told.append(fusion.disagrees)
    assert all(told[:-1]) and not told[-1]
    assert fusion.pose[1] == pytest.approx(0.3, abs=1e-3)
    assert fusion.disagreement_m == pytest.approx(0.3, abs=1e-3)
