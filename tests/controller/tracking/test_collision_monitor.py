"""The collision monitor: braking, head-on figures, bars, walls, polygons, moving away, and the
property that a command it lets through (or slows) sweeps clear, against an independent oracle
(shapely distances along a finely integrated unicycle path)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from balancebot.controller.tracking.collision_monitor import (
    CollisionMonitor,
    MonitorParams,
    VelocityGuard,
)
from balancebot.controller.tracking.monitor_obstacles import monitor_obstacles
from balancebot.geometry.gates import BAR_HALF_THICKNESS, make_gate
from balancebot.model.limits import default_limits
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

R = 0.1225
PARAMS = MonitorParams()
SAGITTA_BOUND = PARAMS.chord_m * PARAMS.chord_turn_rad / 8.0
"""The most an arc strays from one of the monitor's chords, m."""

RANGE = Scenario(
    name="range",
    arena=Arena(-2.0, 2.0, -2.0, 2.0),
    robot=RobotSpec(2 * R),
    start=Pose(-1.5, 0.0),
    goal=Pose(-1.5, 0.0),
    gates=(
        GateSpec("g1", left=(1.0, 1.0), right=(1.0, 0.4)),
        GateSpec("g2", left=(1.0, 0.1), right=(1.0, -0.5)),
    ),
    obstacles=(
        CircleObstacle((-1.0, 1.7), 0.15),
        PolygonObstacle(((-0.2, -1.2), (0.3, -1.2), (0.3, -0.9), (0.05, -1.0), (-0.2, -0.9))),
    ),
)
POINT_ROBOT = replace(RANGE, name="range-point", robot=RobotSpec(0.0))
"""A footprint thinner than half a chord: a chord can cross a bar with both ends clear of it."""
ONE_POST = Scenario(
    name="one-post",
    arena=Arena(-5.0, 5.0, -5.0, 5.0),
    robot=RobotSpec(2 * R),
    start=Pose(-3.0, 0.0),
    goal=Pose(-3.0, 0.0),
    obstacles=(CircleObstacle((0.0, 0.0), 0.05),),
)


def monitor(scenario: Scenario = RANGE, params: MonitorParams = PARAMS) -> CollisionMonitor:
    return CollisionMonitor(monitor_obstacles(scenario), params)


# ----- the oracle ------------------------------------------------------------------------------


def oracle_clearance(scenario: Scenario, xy: np.ndarray, bars_closed) -> np.ndarray:
    """The footprint's clearance at each of ``xy`` from every post, closed bar, obstacle and
    wall, m, from shapely and plain geometry (nothing of the monitor's code)."""
    points = shapely.points(xy)
    best = np.full(len(xy), np.inf)
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    shapes = []
    for g, closed in zip(gates, bars_closed, strict=True):
        shapes += [(shapely.Point(g.left), g.post_radius), (shapely.Point(g.right), g.post_radius)]
        if closed:
            shapes.append((shapely.LineString([g.left, g.right]), BAR_HALF_THICKNESS))
    for ob in scenario.obstacles:
        if isinstance(ob, CircleObstacle):
            shapes.append((shapely.Point(ob.center), ob.radius))
        else:
            shapes.append((shapely.Polygon(ob.vertices), 0.0))
    for shape, grow in shapes:
        best = np.minimum(best, shapely.distance(shape, points) - grow)
    a = scenario.arena
    walls = np.stack(
        [xy[:, 0] - a.xmin, a.xmax - xy[:, 0], xy[:, 1] - a.ymin, a.ymax - xy[:, 1]], axis=1
    )
    return np.minimum(best, walls.min(axis=1)) - scenario.robot.radius


def unicycle_path(pose, v: float, omega: float, distance: float, step: float = 1e-3):
    """Positions every ``step`` metres along the path driven at ``(v, omega)``, integrated
    with the midpoint heading."""
    x, y, theta = pose
    n = max(1, math.ceil(distance / step))
    ds = distance / n
    sign = math.copysign(1.0, v)
    turn = omega / abs(v) * ds
    headings = theta + turn * (np.arange(n) + 0.5)
    steps = sign * ds * np.column_stack((np.cos(headings), np.sin(headings)))
    return np.vstack(([x, y], np.array([x, y]) + np.cumsum(steps, axis=0)))


# ----- braking ---------------------------------------------------------------------------------


@given(st.floats(0.0, 2.0))
def test_allowed_speed_inverts_the_braking_distance(speed):
    assert PARAMS.allowed_speed(PARAMS.braking_distance(speed)) == pytest.approx(speed, abs=1e-9)
    assert PARAMS.allowed_speed(0.0) == 0.0 and PARAMS.allowed_speed(-1.0) == 0.0


def test_the_monitor_brakes_within_the_drive_limits():
    limit = default_limits().decel_mps2
    assert 0.95 * limit <= PARAMS.decel_mps2 <= limit


def test_params_are_checked():
    with pytest.raises(ValueError, match="decel_mps2"):
        MonitorParams(decel_mps2=0.0)
    with pytest.raises(ValueError, match="stop_margin_m"):
        MonitorParams(stop_margin_m=-0.01)


# ----- verdicts --------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.2, 0.5, 1.0])
def test_head_on_at_a_post_slows_on_the_braking_curve_and_stops_at_the_margin(speed):
    m = monitor()
    post_x, post_r = 1.0, 0.02
    for gap in (2.0, 0.5, 0.2, 0.1, 0.05, 0.031, 0.029):
        x = post_x - post_r - R - gap
        verdict = m.check((x, 1.0, 0.0), speed, 0.0)
        free = gap - PARAMS.stop_margin_m
        if PARAMS.braking_distance(speed) <= free:
            assert verdict.state == "clear", (gap, verdict)
        elif PARAMS.allowed_speed(free) >= PARAMS.min_speed_mps:
            assert verdict.state == "slow" and verdict.obstacle == "g1 left post"
            assert verdict.scale * speed == pytest.approx(PARAMS.allowed_speed(free), rel=1e-6)
        else:
            assert verdict.state == "stop" and verdict.scale == 0.0, (gap, verdict)
        if gap <= 0.2:  # the post is then the nearest thing
            assert verdict.clearance_m == pytest.approx(gap, abs=1e-9)


def test_a_closed_bar_stops_the_robot_an_open_one_does_not():
    m = monitor()
    pose = (1.0 - 0.001 - R - 0.04, -0.2, 0.0)  # 4 cm short of g2's bar, heading at it
    closed = m.check(pose, 0.5, 0.0, np.array([True, True]))
    assert (closed.state, closed.obstacle) == ("slow", "g2 bar")
    assert m.check(pose, 0.5, 0.0, np.array([True, False])).state == "clear"


def test_walls_and_polygon_edges_are_obstacles():
    m = monitor()
    at_wall = m.check((2.0 - R - 0.035, 0.0, 0.0), 0.5, 0.0)
    assert (at_wall.state, at_wall.obstacle) == ("stop", "wall xmax")
    # Heading -y into the polygon's notch from above: its edges block, not its bounding box.
    into_polygon = m.check((0.05, -1.0 + R + 0.2, -math.pi / 2), 1.0, 0.0)
    assert into_polygon.state == "slow" and into_polygon.obstacle == "obstacles[1]"


def test_a_point_robot_is_stopped_by_a_bar_its_chords_would_jump():
    m = monitor(POINT_ROBOT, MonitorParams(stop_margin_m=0.0))
    verdict = m.check((1.0 - 0.3, -0.2, 0.0), 1.0, 0.0)  # 30 cm short of g2's bar
    assert (verdict.state, verdict.obstacle) == ("slow", "g2 bar")
    assert verdict.free_m == pytest.approx(0.3 - BAR_HALF_THICKNESS, abs=1e-9)


def test_a_turn_on_the_spot_is_never_blocked():
    m = monitor()
    touching = (1.0 - 0.02 - R + 0.01, 1.0, 0.0)  # overlapping the post by 1 cm
    assert m.check(touching, 0.0, 3.0).state == "clear"
    assert m.check(touching, 0.5, 0.0).state == "stop"
    assert m.check(touching, -0.5, 0.0).state == "clear"  # backing away


def test_reversing_toward_a_post_behind_is_refused_whatever_the_path_ahead():
    """The path ahead (a trajectory's) leads away from the post; the command backs into it,
    12.7 cm behind, at 0.6 m/s: the commanded arc is checked as well, the stricter kept."""
    m = monitor(ONE_POST)
    gap = 0.127
    pose = (0.05 + R + gap, 0.0, 0.0)  # facing +x, the post behind
    ahead = np.column_stack([np.linspace(pose[0] + 0.02, 2.0, 60), np.zeros(60)])
    verdict = m.check(pose, -0.6, 0.0, ahead=ahead)
    assert verdict.state != "clear" and verdict.obstacle == "obstacles[0]"
    assert verdict.scale * 0.6 <= PARAMS.allowed_speed(gap - PARAMS.stop_margin_m) + 1e-9
    assert m.check(pose, 0.6, 0.0, ahead=ahead).state == "clear"  # driving the path is


def test_a_path_ahead_that_bends_into_a_post_slows_a_clear_straight_command():
    """The other way round: the commanded arc (straight on) passes the post, the path the
    robot is about to drive turns into it; the path's verdict is the stricter, and kept."""
    m = monitor(ONE_POST)
    pose = (-0.5, -0.5, 0.0)
    a = np.linspace(0.0, math.pi / 2, 40)[1:]
    ahead = np.column_stack([-0.5 + 0.5 * np.sin(a), -0.5 + 0.5 * (1.0 - np.cos(a))])
    assert m.check(pose, 1.0, 0.0).state == "clear"
    bent = m.check(pose, 1.0, 0.0, ahead=ahead)
    assert bent.state in ("slow", "stop") and bent.obstacle == "obstacles[0]"
    assert bent.free_m < PARAMS.braking_distance(1.0)


@given(
    st.floats(0.0, 2.0 * math.pi),
    st.floats(-math.pi / 2 + 0.01, math.pi / 2 - 0.01),
    st.floats(-0.01, 0.3),
    st.floats(0.01, 1.3),
)
def test_moving_away_from_an_obstacle_is_never_blocked(bearing, offset, gap, speed):
    """From anywhere near a post (even overlapping it by 1 cm), a straight line that does not
    head towards it passes untouched."""
    m = monitor(ONE_POST)
    d = 0.05 + R + gap
    pose = (d * math.cos(bearing), d * math.sin(bearing), bearing + offset)
    assert m.check(pose, speed, 0.0).state == "clear"


@settings(max_examples=300)
@given(
    scenario=st.sampled_from(
        [RANGE, load_scenario("cluttered-field"), load_scenario("task4-gates-3laps")]
    ),
    fx=st.floats(0.0, 1.0),
    fy=st.floats(0.0, 1.0),
    theta=st.floats(-math.pi, math.pi),
    v=st.floats(-1.3, 1.3).filter(lambda v: abs(v) > 1e-3),
    omega=st.floats(-4.0, 4.0),
    bars=st.lists(st.booleans(), min_size=8, max_size=8),
)
def test_what_the_monitor_lets_through_sweeps_clear(scenario, fx, fy, theta, v, omega, bars):
    """For any pose clear of every obstacle and any command in the envelope, the path driven at
    the speed the monitor allows, out to its braking distance, keeps the stop margin (or, from
    nearer than that, comes no nearer), by the oracle."""
    a = scenario.arena
    x, y = a.xmin + fx * a.width, a.ymin + fy * a.height
    closed = np.array(bars[: len(scenario.gates)], dtype=bool)
    c0 = float(oracle_clearance(scenario, np.array([[x, y]]), closed)[0])
    assume(c0 > 0.0)
    verdict = monitor(scenario).check((x, y, theta), v, omega, closed)
    assert verdict.clearance_m == pytest.approx(c0, abs=1e-6)
    allowed = verdict.scale * abs(v)
    if allowed == 0.0:
        return
    path = unicycle_path((x, y, theta), v, omega, PARAMS.braking_distance(allowed))
    least = float(oracle_clearance(scenario, path, closed).min())
    assert least >= min(PARAMS.stop_margin_m, c0) - 2 * SAGITTA_BOUND - 1e-6, verdict


# ----- the guard on a stream of commands -------------------------------------------------------


def test_the_guard_modes():
    m = monitor()
    pose = (1.0 - 0.02 - R - 0.035, 1.0, 0.0)  # 3.5 cm from the post
    assert VelocityGuard(m, "off").step(0.01, pose, 0.5, 1.0) == (0.5, 1.0)
    on = VelocityGuard(m, "on")
    assert on.step(0.01, pose, 0.5, 1.0) == (0.0, 0.0) and on.verdict.state == "stop"
    slow_only = VelocityGuard(m, "slow-only", creep_mps=0.1)
    v, omega = slow_only.step(0.01, pose, 0.5, 1.0)
    assert (v, omega) == pytest.approx((0.1, 0.2))  # curvature kept
    assert slow_only.verdict.state == "slow" and slow_only.verdict.obstacle == "g1 left post"
    with pytest.raises(ValueError, match="guard mode"):
        VelocityGuard(m, "maybe")


def test_a_cut_speed_comes_back_as_a_ramp():
    m = monitor()
    guard = VelocityGuard(m, "on", recovery_mps2=1.0)
    near = (1.0 - 0.02 - R - 0.035, 1.0, 0.0)
    assert guard.step(0.01, near, 0.8, 0.0) == (0.0, 0.0)
    away = (near[0], near[1], math.pi)  # turned round: clear ahead
    speeds = [guard.step(0.01, away, 0.8, 0.0)[0] for _ in range(100)]
    assert speeds[0] == pytest.approx(0.01)
    assert np.all(np.diff(speeds) <= 0.01 + 1e-12) and speeds[-1] == 0.8
    assert guard.verdict.state == "clear"


def test_a_margin_that_shrinks_with_speed_lets_a_creep_pass_a_post_closer_than_it():
    # The footprint's straight path passes the post 6 mm clear: less than the plan monitor's
    # 1 cm at speed. A fixed margin stops the robot short of it; the plan's margin policy
    # (model/margins.py) lets it creep past, at a speed whose own margin fits the 6 mm.
    from balancebot.controller.mission.guard import PLAN_MONITOR
    from balancebot.model.margins import stop_margin

    gap = 0.006
    pose = (-0.03, 0.05 + R + gap, 0.0)
    fixed = monitor(ONE_POST, replace(PLAN_MONITOR, margin_per_speed_s=0.0)).check(pose, 0.5, 0.0)
    assert fixed.state == "stop"
    verdict = monitor(ONE_POST, PLAN_MONITOR).check(pose, 0.5, 0.0)
    assert verdict.state == "slow" and verdict.obstacle is not None
    creep = 0.5 * verdict.scale
    assert stop_margin(creep) <= gap
    # What it lets through keeps its own margin out to the braking distance (the oracle).
    path = unicycle_path(pose, creep, 0.0, PLAN_MONITOR.braking_distance(creep))
    least = oracle_clearance(ONE_POST, path, []).min()
    assert least >= stop_margin(creep) - 2 * SAGITTA_BOUND


def test_a_path_checked_whole_agrees_with_each_point_checked_alone():
    """path_clearances (one array operation, the replanner's check of the way ahead) against
    clearances point by point (the oracle), bars closed and open."""
    import numpy as np

    from balancebot.controller.tracking.collision_monitor import CollisionMonitor, MonitorParams
    from balancebot.controller.tracking.monitor_obstacles import monitor_obstacles
    from balancebot.scenario.loader import load_scenario

    monitor = CollisionMonitor(monitor_obstacles(load_scenario("cluttered-field")), MonitorParams())
    rng = np.random.default_rng(3)
    points = rng.uniform(-1.5, 1.5, size=(50, 2))
    for bars in (None, np.zeros(monitor.obstacles.bar_count, dtype=bool)):
        whole = monitor.path_clearances(points, bars)
        alone = [monitor.clearances(x, y, bars).min() for x, y in points]
        assert np.allclose(whole, alone)
