"""Gate geometry: the report's eq. 15 corrected, on hand-computed gates and as properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.geometry.gates import (
    BAR_HALF_THICKNESS,
    STANDOFF_MARGIN,
    line_crossings,
    make_gate,
    required_clear_width,
    standoff,
    wrong_way_passes,
)
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

ROBOT_RADIUS = 0.1225  # the report's 24.5 cm robot


def _left_of(normal, origin, point) -> float:
    """z of ``normal x (point - origin)``: positive when ``point`` is left of the heading."""
    return normal[0] * (point[1] - origin[1]) - normal[1] * (point[0] - origin[0])


def test_contract_example_gate_g1():
    gate = make_gate(GateSpec("g1", (0.62, -0.64), (0.62, -0.01), 0.02), ROBOT_RADIUS)
    # v = (left.y - right.y, right.x - left.x) = (-0.63, 0): |v| = 0.63, n = (-1, 0).
    assert gate.center == pytest.approx((0.62, -0.325))
    assert gate.normal == pytest.approx((-1.0, 0.0))
    assert gate.width == pytest.approx(0.63)
    assert gate.clear_width == pytest.approx(0.59)
    # s = r + post_radius + margin = 0.1225 + 0.02 + margin.
    s = 0.1425 + STANDOFF_MARGIN
    assert gate.standoff == pytest.approx(s)
    assert gate.enter == pytest.approx((0.62 + s, -0.325))
    assert gate.exit == pytest.approx((0.62 - s, -0.325))
    # Driving west (along n), the robot's left is south: the left post (y = -0.64) is there.
    assert gate.left[1] < gate.center[1]
    assert _left_of(gate.normal, gate.center, gate.left) > 0.0


@pytest.mark.parametrize(
    ("left", "right", "normal"),
    [
        ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0)),  # posts north and south, drive east
        ((0.0, -1.0), (0.0, 1.0), (-1.0, 0.0)),  # swapped: drive west
        ((-1.0, 0.0), (1.0, 0.0), (0.0, 1.0)),  # left post west: drive north
        ((1.0, 1.0), (0.0, 0.0), (math.sqrt(0.5), -math.sqrt(0.5))),  # diagonal
    ],
)
def test_normal_is_unit_and_keeps_the_left_post_on_the_left(left, right, normal):
    gate = make_gate(GateSpec("g", left, right, 0.02), ROBOT_RADIUS)
    assert gate.normal == pytest.approx(normal)
    assert math.hypot(*gate.normal) == pytest.approx(1.0)
    assert _left_of(gate.normal, gate.center, gate.left) > 0.0
    assert _left_of(gate.normal, gate.center, gate.right) < 0.0
    # The tangent points from the right post to the left one.
    t = gate.tangent
    assert (t[0] * (left[0] - right[0]) + t[1] * (left[1] - right[1])) == pytest.approx(gate.width)


def test_standoff_does_not_scale_with_width():
    # The report's unnormalised v made the standoff proportional to the gate's width.
    narrow = make_gate(GateSpec("a", (0.0, 0.15), (0.0, -0.15), 0.02), ROBOT_RADIUS)
    wide = make_gate(GateSpec("b", (0.0, 1.5), (0.0, -1.5), 0.02), ROBOT_RADIUS)
    assert narrow.standoff == pytest.approx(wide.standoff)
    assert narrow.standoff == pytest.approx(standoff(ROBOT_RADIUS, 0.02))


def test_point_robot_still_gets_the_margin():
    gate = make_gate(GateSpec("g", (0.0, 0.3), (0.0, -0.3), 0.0), 0.0)
    assert gate.standoff == pytest.approx(STANDOFF_MARGIN)
    assert gate.enter == pytest.approx((-STANDOFF_MARGIN, 0.0))


def test_passable_needs_the_footprint_diameter_between_post_surfaces():
    # Post centres 0.29 m apart, radius 0.02: 0.25 m clear, the robot needs 0.245 m.
    ok = make_gate(GateSpec("ok", (0.0, 0.145), (0.0, -0.145), 0.02), ROBOT_RADIUS)
    tight = make_gate(GateSpec("no", (0.0, 0.14), (0.0, -0.14), 0.02), ROBOT_RADIUS)
    assert required_clear_width(ROBOT_RADIUS) == pytest.approx(0.245)
    assert ok.passable
    assert not tight.passable


def test_coincident_posts_are_rejected():
    with pytest.raises(ValueError, match="coincide"):
        make_gate(GateSpec("g", (0.5, 0.5), (0.5, 0.5), 0.02), ROBOT_RADIUS)


coordinate = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    cx=coordinate,
    cy=coordinate,
    angle=st.floats(-math.pi, math.pi),
    width=st.floats(0.4, 1.5),  # always passable: 0.4 - 2 * 0.05 > 2 * ROBOT_RADIUS
    post_radius=st.floats(0.0, 0.05),
    radius=st.sampled_from([0.0, 0.05, ROBOT_RADIUS]),
)
def test_footprint_at_enter_and_exit_is_clear_of_posts_and_gate_line(
    cx, cy, angle, width, post_radius, radius
):
    half = (width / 2.0) * math.cos(angle), (width / 2.0) * math.sin(angle)
    spec = GateSpec("g", (cx + half[0], cy + half[1]), (cx - half[0], cy - half[1]), post_radius)
    gate = make_gate(spec, radius)
    n, c = gate.normal, gate.center
    assert math.hypot(*n) == pytest.approx(1.0)
    assert _left_of(n, c, gate.left) > 0.0
    for point, sign in ((gate.enter, -1.0), (gate.exit, 1.0)):
        # On the normal through the centre, at the standoff, on the right side of the gate.
        offset = point[0] - c[0], point[1] - c[1]
        assert offset[0] * n[0] + offset[1] * n[1] == pytest.approx(sign * gate.standoff)
        assert _left_of(n, c, point) == pytest.approx(0.0, abs=1e-12)
        # The footprint's edge is STANDOFF_MARGIN clear of the gate line and of both posts.
        assert gate.standoff - radius >= STANDOFF_MARGIN + post_radius - 1e-12
        for post in (gate.left, gate.right):
            gap = math.dist(point, post) - post_radius - radius
            assert gap >= STANDOFF_MARGIN - 1e-12
    # The same, asked of the configuration space with the gate closed (bar and posts).
    arena = Arena(cx - 3.0, cx + 3.0, cy - 3.0, cy + 3.0)
    scenario = Scenario("g", arena, RobotSpec(2 * radius), Pose(cx, cy), Pose(cx, cy), (spec,))
    space = ConfigurationSpace(scenario)
    for point in (gate.enter, gate.exit):
        assert space.clearance(*point) >= STANDOFF_MARGIN - BAR_HALF_THICKNESS - 1e-12
    assert not space.segment_free(gate.enter, gate.exit)
    assert space.with_closed_gates([]).segment_free(gate.enter, gate.exit)


DOOR = make_gate(GateSpec("door", (0.0, 0.5), (0.0, -0.5), 0.02), 0.1)
"""A gate on the y axis whose normal is +x."""


def test_line_crossings_tell_the_direction_and_ignore_driving_round_a_post():
    assert DOOR.normal == pytest.approx((1.0, 0.0))
    through_and_back = [(-1.0, 0.0), (1.0, 0.0), (1.0, 0.2), (-1.0, 0.2)]
    assert line_crossings(through_and_back, DOOR) == [(0, 1), (2, -1)]
    assert wrong_way_passes(through_and_back, [DOOR]) == [("door", 2)]
    round_the_post = [(1.0, 0.0), (1.0, 0.8), (-1.0, 0.8)]
    assert line_crossings(round_the_post, DOOR) == []
    # A stop on the line keeps the side it had: touching and going back is no crossing.
    touch = [(-1.0, 0.0), (0.0, 0.0), (-1.0, 0.1)]
    assert line_crossings(touch, DOOR) == []
    assert line_crossings([(-1.0, 0.0), (0.0, 0.0), (1.0, 0.0)], DOOR) == [(1, 1)]
