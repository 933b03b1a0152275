"""The capture frame to the arena's, and the NS/robot/mocap payload."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.interface.mocap import MocapSample, encode_mocap, parse_mocap
from balancebot.mocap.frames import FrameConversion, rotation_matrix


def yaw_quaternion(yaw: float, axis=(0.0, 0.0, 1.0)) -> tuple[float, float, float, float]:
    s = math.sin(yaw / 2)
    return (math.cos(yaw / 2), s * axis[0], s * axis[1], s * axis[2])


def multiply(q, r):
    w1, x1, y1, z1 = q
    w2, x2, y2, z2 = r
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


angles = st.floats(-3.0, 3.0)


@given(angles)
def test_a_z_up_yaw_is_the_heading(yaw):
    x, y, theta = FrameConversion().convert((1.0, 2.0, 0.3), yaw_quaternion(yaw))
    assert (x, y) == pytest.approx((1.0, 2.0))
    assert math.cos(theta - yaw) == pytest.approx(1.0)


@given(angles, st.floats(-0.3, 0.3))
def test_a_lean_about_the_wheel_axis_leaves_the_heading(yaw, lean):
    # Pitch about the body's own y (its wheel axle), then turn by yaw about the vertical.
    q = multiply(yaw_quaternion(yaw), yaw_quaternion(lean, (0.0, 1.0, 0.0)))
    _, _, theta = FrameConversion().convert((0.0, 0.0, 0.0), q)
    assert math.cos(theta - yaw) == pytest.approx(1.0, abs=1e-12)


def test_optitrack_y_up_axes():
    """Motive: x right, y up, z towards the viewer; the arena's y (left) is its -z."""
    conversion = FrameConversion(axes="x,-z")
    # A body at capture (1, 0.1, -2) is 1 m along the arena's x and 2 m along its y.
    # Turned by +0.5 rad about the capture's up (+y): counter-clockwise seen from above.
    x, y, theta = conversion.convert((1.0, 0.1, -2.0), yaw_quaternion(0.5, (0.0, 1.0, 0.0)))
    assert (x, y, theta) == pytest.approx((1.0, 2.0, 0.5))


def test_origin_yaw_offset_and_body_yaw():
    conversion = FrameConversion(origin=(1.0, 1.0), yaw_offset=math.pi / 2, body_yaw=0.2)
    x, y, theta = conversion.convert((2.0, 1.0, 0.0), yaw_quaternion(0.1))
    # 1 m along the mapped x from the origin, turned a quarter turn: the arena's +y.
    assert (x, y) == pytest.approx((0.0, 1.0))
    assert theta == pytest.approx(0.1 + 0.2 + math.pi / 2)


def test_the_calibration_recipe_of_the_module_docstring():
    """Frame turned by phi, rigid body defined turned by beta: the recipe recovers both."""
    phi, beta, origin = 0.7, -0.4, np.array([3.0, -1.0])

    def raw_capture(arena_xy, arena_heading):
        c, s = math.cos(phi), math.sin(phi)
        p = origin + np.array([[c, -s], [s, c]]) @ np.asarray(arena_xy)
        return (*p, 0.0), yaw_quaternion(arena_heading + phi + beta)

    raw = FrameConversion()
    x0, y0, h0 = raw.convert(*raw_capture((0.0, 0.0), 0.0))
    x1, y1, _ = raw.convert(*raw_capture((1.0, 0.0), 0.0))
    direction = math.atan2(y1 - y0, x1 - x0)
    calibrated = FrameConversion(origin=(x0, y0), yaw_offset=-direction, body_yaw=direction - h0)
    pose = calibrated.convert(*raw_capture((0.5, 0.8), 1.2))
    assert pose == pytest.approx((0.5, 0.8, 1.2))


@pytest.mark.parametrize("axes", ["x", "x,x", "x,-x", "x,w", "x,--y", "x,y,z"])
def test_bad_axes_are_refused(axes):
    with pytest.raises(ValueError, match="ax"):
        FrameConversion(axes=axes)


def test_rotation_matrix_is_orthonormal_and_refuses_zero():
    R = rotation_matrix(0.3, -0.2, 0.5, 0.1)
    assert np.allclose(R @ R.T, np.eye(3))
    with pytest.raises(ValueError):
        rotation_matrix(0.0, 0.0, 0.0, 0.0)


def test_wire_round_trip_wraps_the_heading():
    payload = encode_mocap(MocapSample(12.5, 1.0, -2.0, 3 * math.pi / 2))
    message = json.loads(payload)
    assert message["version"] == 1 and message["frame"] == "world"
    sample = parse_mocap(payload)
    assert (sample.t, sample.x, sample.y, sample.theta) == pytest.approx(
        (12.5, 1.0, -2.0, -math.pi / 2)
    )


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b"[]",
        b'{"version": 2, "t": 0, "x": 0, "y": 0, "theta": 0}',
        b'{"version": 1, "t": 0, "x": 0, "y": 0}',
        b'{"version": 1, "t": 0, "x": NaN, "y": 0, "theta": 0}',
        b'{"version": 1, "t": 0, "x": true, "y": 0, "theta": 0}',
        b'{"version": 1, "t": 0, "x": "1", "y": 0, "theta": 0}',
        b'{"version": 1, "t": 0, "x": 0, "y": 0, "theta": 0, "frame": "camera"}',
        b'{"version": 1, "t": 0, "x": 0, "y": 0, "theta": 0, "pad": "' + b"x" * 5000 + b'"}',
        b"\xff\xfe",
    ],
)
def test_parse_refuses_what_is_not_a_pose(payload):
    assert parse_mocap(payload) is None
