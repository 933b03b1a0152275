"""The simulator's motion-capture stand-in: rate, latency, noise, dropouts, outliers, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balancebot.controller.sim.mocap import MocapFaults, MocapStandIn

DT = 0.01
CLEAN = MocapFaults(
    noise_xy_m=0.0, noise_theta_rad=0.0, dropout_every_s=0.0, outlier_probability=0.0
)


def line(t: float) -> tuple[float, float, float]:
    return (0.5 * t, 0.2 * t, 0.1 * t)


def run(standin: MocapStandIn, seconds: float, pose=line) -> list[tuple[float, object]]:
    """(delivery time, sample) of every sample delivered over ``seconds``."""
    out = []
    for k in range(round(seconds / DT) + 1):
        t = k * DT
        out += [(t, s) for s in standin.capture(t, pose(t))]
    return out


def test_rate_latency_and_interpolation_of_a_clean_capture():
    delivered = run(MocapStandIn(CLEAN), 2.0)
    stamps = np.array([s.t for _, s in delivered])
    assert np.allclose(np.diff(stamps), 1 / 120)
    assert len(delivered) == pytest.approx(2.0 * 120, abs=3)
    for at, sample in delivered:
        # Delivered in the first period at or after capture + latency, never before.
        assert sample.t + CLEAN.latency_s <= at + 1e-9 < sample.t + CLEAN.latency_s + DT
        # The truth at the capture instant, between two periods (the motion is linear).
        assert (sample.x, sample.y, sample.theta) == pytest.approx(line(sample.t), abs=1e-12)


def test_noise_has_the_configured_spread():
    faults = MocapFaults(dropout_every_s=0.0, outlier_probability=0.0)
    delivered = run(MocapStandIn(faults, seed=3), 20.0, pose=lambda t: (1.0, 2.0, 0.5))
    xy = np.array([(s.x, s.y) for _, s in delivered])
    theta = np.array([s.theta for _, s in delivered])
    assert np.std(xy - (1.0, 2.0), axis=0) == pytest.approx([0.001, 0.001], rel=0.1)
    assert np.std(theta - 0.5) == pytest.approx(0.005, rel=0.1)


def test_one_dropout_of_a_second_in_every_window():
    faults = MocapFaults(noise_xy_m=0.0, noise_theta_rad=0.0, outlier_probability=0.0)
    standin = MocapStandIn(faults, seed=5)
    stamps = np.array([s.t for _, s in run(standin, 30.0)])
    gaps = np.diff(stamps)
    long = gaps[gaps > 0.1]
    assert len(long) == 3
    assert long == pytest.approx(1.0 + 1 / 120, abs=1 / 120)
    windows = np.floor(stamps[1:][gaps > 0.1] / faults.dropout_every_s)
    assert sorted(set(windows)) == [0.0, 1.0, 2.0]
    assert standin.dropped == pytest.approx(3 * 120, abs=4)


def test_outliers_are_far_off_and_about_as_frequent_as_asked():
    faults = MocapFaults(dropout_every_s=0.0, outlier_probability=0.05, outlier_m=0.3)
    standin = MocapStandIn(faults, seed=7)
    delivered = run(standin, 10.0)
    off = [math.dist((s.x, s.y), line(s.t)[:2]) for _, s in delivered]
    outliers = sum(d > 0.2 for d in off)
    # Counted at capture: the last latency's worth is still on its way.
    assert standin.outliers - 1 <= outliers <= standin.outliers
    assert 0.5 * 0.05 * len(delivered) < outliers < 1.5 * 0.05 * len(delivered)
    assert all(d < 0.01 or abs(d - 0.3) < 0.01 for d in off)


def test_headings_are_wrapped():
    delivered = run(MocapStandIn(CLEAN), 1.0, pose=lambda t: (0.0, 0.0, 3.0 + 2.0 * t))
    assert all(-math.pi <= s.theta < math.pi for _, s in delivered)
    assert min(s.theta for _, s in delivered) < 0.0


def test_runs_are_reproducible_by_seed():
    def samples(seed):
        return [(s.t, s.x, s.y, s.theta) for _, s in run(MocapStandIn(MocapFaults(), seed), 12.0)]

    assert samples(1) == samples(1)
    assert samples(1) != samples(2)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rate_hz", 0.0),
        ("latency_s", -0.01),
        ("outlier_probability", 1.5),
        ("dropout_every_s", 0.5),
    ],
)
def test_bad_faults_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        MocapFaults(**{field: value})
