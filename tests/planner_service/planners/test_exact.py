"""The exact planner against answers derived by hand, a brute-force visibility graph, the grid A*
and OMPL's circle environment.

Every expected length below is worked out from the geometry in the test itself. Lengths are
compared to 1e-7 relative: the planner grows every obstacle by 1e-9 of the arena's size (see
``exact_world``), which moves the optimum by less than that.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from plan_checks import plan_problems
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench.sets import CIRCLES_DIR, bench_data_dir
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.planner_service.mission.sequencing import mission_legs
from balancebot.planner_service.planners.exact.graph import TangentGraph
from balancebot.planner_service.planners.exact.planner import (
    Arc,
    ExactLegPlanner,
    Segment,
    exact_shortest_path,
    solve,
)
from balancebot.planner_service.planners.exact.world import NUDGE, TOLERANCE, Scene, World
from balancebot.planner_service.planners.grid_astar import astar
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

BOX = (-4.0, -4.0, 4.0, 4.0)
REL = 1e-7
OMPL_CIRCLES = bench_data_dir() / CIRCLES_DIR


SHIPPED = catalog.valid_names()


# ----- an independent checker: raw shapes, numpy and shapely only ---------------------------


def _clearances(segments: np.ndarray, disks, polygons, bounds, r: float) -> np.ndarray:
    """Smallest clearance of a disk of radius r swept along each segment ``(N, 2, 2)``."""
    p, q = segments[:, 0], segments[:, 1]
    xmin, ymin, xmax, ymax = bounds
    best = np.minimum.reduce(
        [
            np.minimum(p[:, 0], q[:, 0]) - xmin,
            xmax - np.maximum(p[:, 0], q[:, 0]),
            np.minimum(p[:, 1], q[:, 1]) - ymin,
            ymax - np.maximum(p[:, 1], q[:, 1]),
        ]
    )
    d = q - p
    length2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
    for (cx, cy), rad in disks:
        t = np.clip(((cx - p[:, 0]) * d[:, 0] + (cy - p[:, 1]) * d[:, 1]) / length2, 0.0, 1.0)
        gap = np.hypot(p[:, 0] + t * d[:, 0] - cx, p[:, 1] + t * d[:, 1] - cy) - rad
        best = np.minimum(best, gap)
    if polygons:
        lines = shapely.linestrings(segments)
        for vertices in polygons:
            poly = shapely.Polygon(vertices)
            # A distance of 0 cannot tell a segment that touches from one that cuts through.
            inside = shapely.relate_pattern(lines, poly, "T********")
            best = np.minimum(best, np.where(inside, -np.inf, shapely.distance(lines, poly)))
    return best - r


def _polyline_clearance(points, disks, polygons, bounds, r: float) -> float:
    pts = np.asarray(points, dtype=float)
    segments = np.stack([pts[:-1], pts[1:]], axis=1)
    return float(_clearances(segments, disks, polygons, bounds, r).min())


def _length(points) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def _assert_drivable(path, disks, polygons, bounds, r: float) -> None:
    points = path.polyline()
    assert _polyline_clearance(points, disks, polygons, bounds, r) > 0.0
    assert path.length - 1e-9 <= _length(points) <= 1.005 * path.length + 1e-12


# ----- answers derived by hand ------------------------------------------------------------


def test_straight_line_when_nothing_is_in_the_way():
    path = exact_shortest_path((-3.0, -1.0), (2.0, 3.0), [((0.0, 3.0), 0.5)], [], BOX, 0.2)
    assert path.length == pytest.approx(math.hypot(5.0, 4.0), rel=1e-12)
    assert path.polyline() == ((-3.0, -1.0), (2.0, 3.0))
    assert [type(p) for p in path.pieces] == [Segment]


@pytest.mark.parametrize(("radius", "robot", "d"), [(1.0, 0.0, 3.0), (0.4, 0.1, 1.2)])
def test_single_disk_detour_is_tangent_arc_tangent(radius, robot, d):
    # Start and goal at (-d, 0), (d, 0); grown disk R at the origin. Each tangent touches at
    # acos(R/d) from the axis and has length sqrt(d^2 - R^2); the arc between the two tangent
    # points spans pi - 2 acos(R/d).
    big = radius + robot
    path = exact_shortest_path((-d, 0.0), (d, 0.0), [((0.0, 0.0), radius)], [], BOX, robot)
    sweep = math.pi - 2.0 * math.acos(big / d)
    assert path.length == pytest.approx(2.0 * math.sqrt(d * d - big * big) + big * sweep, rel=REL)
    assert [type(p) for p in path.pieces] == [Segment, Arc, Segment]
    assert abs(path.pieces[1].sweep) == pytest.approx(sweep, rel=REL)
    _assert_drivable(path, [((0.0, 0.0), radius)], [], BOX, robot)


@pytest.mark.parametrize("a", [0.3, 1.0])
def test_two_disks_overlapping_or_apart(a):
    # Disks of radius R at (-a, 0) and (a, 0); start (-b, 0), goal (b, 0). Over the top: a
    # tangent of length sqrt(D^2 - R^2) (D = b - a), an arc from pi - acos(R/D) to pi/2, the
    # outer tangent y = R of length 2a, and the mirror image.
    radius, b = 0.5, 2.5
    disks = [((-a, 0.0), radius), ((a, 0.0), radius)]
    path = exact_shortest_path((-b, 0.0), (b, 0.0), disks, [], BOX, 0.0)
    far = b - a
    arc = math.pi / 2.0 - math.acos(radius / far)
    expected = 2.0 * math.sqrt(far**2 - radius**2) + 2.0 * radius * arc + 2.0 * a
    assert path.length == pytest.approx(expected, rel=REL)
    _assert_drivable(path, disks, [], BOX, 0.0)


SQUARE = [(0.5, -1.0), (1.5, -1.0), (1.5, 1.5), (0.5, 1.5)]


def test_point_robot_bends_at_a_polygon_corner():
    # From (0, 0) to (2, 2) past the square, the point robot turns at the corner (0.5, 1.5):
    # two segments of sqrt(0.5^2 + 1.5^2) each (the way round (1.5, -1) is 4.84 long).
    path = exact_shortest_path((0.0, 0.0), (2.0, 2.0), [], [SQUARE], BOX, 0.0)
    assert path.length == pytest.approx(2.0 * math.sqrt(2.5), rel=REL)
    corner = min(path.polyline()[1:-1], key=lambda p: math.dist(p, (0.5, 1.5)))
    assert math.dist(corner, (0.5, 1.5)) < 1e-6
    _assert_drivable(path, [], [SQUARE], BOX, 0.0)


def test_disk_robot_rounds_a_polygon_corner():
    # With r > 0 the corner becomes an arc of radius r. The heading turns by the corner's turn
    # tau = pi - (angle s-v-g) plus asin(r/ds) and asin(r/dg), where the tangents leave the
    # straight lines to the corner; that is the arc's angle.
    r, s, g, v = 0.1, (0.0, 0.0), (2.0, 2.0), (0.5, 1.5)
    ds, dg = math.dist(s, v), math.dist(g, v)
    vs, vg = np.subtract(s, v), np.subtract(g, v)
    angle = math.acos(np.dot(vs, vg) / (ds * dg))
    arc = math.pi - angle + math.asin(r / ds) + math.asin(r / dg)
    expected = math.sqrt(ds**2 - r**2) + math.sqrt(dg**2 - r**2) + r * arc
    path = exact_shortest_path(s, g, [], [SQUARE], BOX, r)
    assert path.length == pytest.approx(expected, rel=REL)
    _assert_drivable(path, [], [SQUARE], BOX, r)


def test_start_on_a_disk_boundary_follows_the_disk():
    # Start on the unit circle at angle pi, goal (3, 0): along the arc from pi to acos(1/3),
    # then the tangent of length sqrt(8).
    path = exact_shortest_path((-1.0, 0.0), (3.0, 0.0), [((0.0, 0.0), 1.0)], [], BOX, 0.0)
    assert path.length == pytest.approx(math.pi - math.acos(1.0 / 3.0) + math.sqrt(8.0), rel=REL)
    assert _polyline_clearance(path.polyline(), [((0.0, 0.0), 1.0)], [], BOX, 0.0) > -1e-12


def test_point_robot_starting_on_a_polygon_edge_goes_round_it():
    # Start on the square's left edge, goal beyond its right edge at the same height: down the
    # edge to the corner (0.5, -1), along the bottom edge, then up to the goal
    # (the way over the top is 1.5 + 1 + sqrt(2.5) = 4.08).
    path = exact_shortest_path((0.5, 0.0), (2.0, 0.0), [], [SQUARE], BOX, 0.0)
    assert path.length == pytest.approx(2.0 + math.sqrt(1.25), rel=REL)
    points = path.polyline()
    assert points[0] == (0.5, 0.0)
    assert not shapely.LineString(points).relate_pattern(shapely.Polygon(SQUARE), "T********")


def test_a_disk_touching_the_wall_is_passed_on_the_open_side():
    # The disk touches the top wall, so the shorter way over it is shut: the path goes below.
    # Start/goal (-1, 3.8), (1, 3.8), centre (0, 3.5): d = hypot(1, 0.3); the arc through the
    # bottom spans pi + 2 atan(0.3) less the two tangent angles acos(R/d).
    radius = 0.5
    disks = [((0.0, 3.5), radius)]
    path = exact_shortest_path((-1.0, 3.8), (1.0, 3.8), disks, [], BOX, 0.0)
    d = math.hypot(1.0, 0.3)
    arc = math.pi + 2.0 * math.atan(0.3) - 2.0 * math.acos(radius / d)
    assert path.length == pytest.approx(2.0 * math.sqrt(d * d - radius**2) + radius * arc, rel=REL)
    assert max(y for _, y in path.polyline()) <= 3.8
    _assert_drivable(path, disks, [], BOX, 0.0)


def test_a_gap_below_the_tolerance_is_routed_around():
    # Two grown disks that overlap by just less than the check tolerance: the arc over the
    # first disk passes the checks, but no polyline outside both disks fits through, so the
    # planner bans that part of the route and takes the way below (the wall-test formula).
    extent = BOX[2] - BOX[0]
    tol, nudge = TOLERANCE * extent, NUDGE * extent
    radius, top = 1.0, 1.5
    gap = (radius + nudge) + (top + nudge) - tol * (1.0 - 1e-8)
    disks = [((0.0, 0.0), radius), ((0.0, gap), top)]
    path = exact_shortest_path((-3.0, 0.3), (3.0, 0.3), disks, [], BOX, 0.0)
    d = math.hypot(3.0, 0.3)
    arc = math.pi + 2.0 * math.atan(0.1) - 2.0 * math.acos(radius / d)
    assert path.length == pytest.approx(2.0 * math.sqrt(d * d - radius**2) + radius * arc, rel=REL)
    _assert_drivable(path, disks, [], BOX, 0.0)


def test_finer_polylines_on_request():
    path = exact_shortest_path((-3.0, 0.0), (3.0, 0.0), [((0.0, 0.0), 1.0)], [], BOX, 0.0)
    fine = path.polyline(max_ratio=1e-4)
    assert len(fine) > len(path.polyline())
    assert path.length < _length(fine) <= (1.0 + 1e-4) * path.length
    assert _polyline_clearance(fine, [((0.0, 0.0), 1.0)], [], BOX, 0.0) > 0.0


# ----- gates ------------------------------------------------------------------------------


def _gate_scenario(post_radius: float = 0.02, width: float = 0.245) -> Scenario:
    return Scenario(
        name="one-gate",
        arena=Arena(-2.0, 2.0, -2.0, 2.0),
        robot=RobotSpec(max_width=width),
        start=Pose(-1.0, 0.0),
        goal=Pose(1.0, 0.0),
        gates=(GateSpec("g", (0.0, 0.5), (0.0, -0.5), post_radius),),
    )


def test_a_closed_gate_is_passed_around_both_posts():
    # The closed gate is the stadium of radius R = post + r around the segment between the
    # posts: round its top end at (0, 0.5) by the corner formula of the polygon test.
    scenario = _gate_scenario()
    r = scenario.robot.radius
    big = 0.02 + r
    planner = ExactLegPlanner(scenario)
    leg = planner.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset({"g"}), 1.0)
    ds = math.hypot(1.0, 0.5)
    angle = math.acos((-1.0 + 0.25) / ds**2)
    arc = math.pi - angle + 2.0 * math.asin(big / ds)
    assert leg.optimal_length_m == pytest.approx(2.0 * math.sqrt(ds**2 - big**2) + big * arc)
    gate_line = shapely.LineString([(0.0, 0.5), (0.0, -0.5)])
    assert not shapely.LineString(leg.points).intersects(gate_line)
    space = ConfigurationSpace(scenario, closed_gates={"g"})
    assert space.path_free(leg.points)


def test_an_open_gate_lets_the_path_through():
    scenario = _gate_scenario()
    leg = ExactLegPlanner(scenario).plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 1.0)
    assert leg.points == ((-1.0, 0.0), (1.0, 0.0))
    assert leg.optimal_length_m == pytest.approx(2.0)


def test_unknown_gate_is_rejected():
    with pytest.raises(BalanceBotError) as err:
        ExactLegPlanner(_gate_scenario()).plan_leg((-1, 0), (1, 0), frozenset({"nope"}), 1.0)
    assert err.value.code == ErrorCode.INVALID_REQUEST


# ----- infeasible ---------------------------------------------------------------------------


def test_start_inside_a_disk_is_occupied():
    with pytest.raises(BalanceBotError) as err:
        exact_shortest_path((0.1, 0.0), (3.0, 0.0), [((0.0, 0.0), 0.5)], [], BOX, 0.1)
    assert err.value.code == ErrorCode.START_OCCUPIED


@pytest.mark.parametrize("goal", [(1.0, 1.1), (3.95, 0.0)])
def test_goal_inside_a_polygon_or_the_wall_margin_is_occupied(goal):
    with pytest.raises(BalanceBotError) as err:
        exact_shortest_path((-3.0, 0.0), goal, [], [SQUARE], BOX, 0.1)
    assert err.value.code == ErrorCode.GOAL_OCCUPIED


def test_goal_enclosed_by_a_ring_of_overlapping_disks_has_no_path():
    # 12 disks of radius 0.3 on a unit circle: neighbours 2 sin(15 deg) = 0.52 < 0.6 apart.
    ring = [((math.cos(a), math.sin(a)), 0.3) for a in np.linspace(0, 2 * math.pi, 12, False)]
    with pytest.raises(BalanceBotError) as err:
        exact_shortest_path((-3.0, 0.0), (0.0, 0.0), ring, [], BOX, 0.0)
    assert err.value.code == ErrorCode.NO_VALID_PATH


# ----- brute force: a visibility graph over sampled boundary points ----------------------


def _brute_force_length(start, goal, disks, polygons, bounds, r: float, per_circle=24) -> float:
    """Shortest path through points sampled just outside every grown obstacle (polygon corners
    too, on a ring of at least 1 um), joined by segments with a positive clearance: an upper
    bound of the optimum (inf if it finds no path). Touching counts as a collision, as in
    ``geometry.cspace``."""
    step = 2.0 * math.pi / per_circle
    ring = np.linspace(0.0, 2.0 * math.pi, per_circle, endpoint=False)
    circles = [(c, rad + r) for c, rad in disks]
    circles += [(v, max(r, 1e-6)) for poly in polygons for v in poly]
    points = [start, goal]
    for (cx, cy), rad in circles:
        # Circumscribed radius: the chord between neighbours stays outside the circle.
        big = rad / math.cos(step / 2.0) + 1e-9
        points += list(zip(cx + big * np.cos(ring), cy + big * np.sin(ring), strict=True))
    pts = np.asarray(points)
    i, j = np.triu_indices(len(pts), 1)
    ok = _clearances(np.stack([pts[i], pts[j]], axis=1), disks, polygons, bounds, r) > 0.0
    w = np.hypot(*(pts[i[ok]] - pts[j[ok]]).T)
    graph = csr_matrix((w, (i[ok], j[ok])), shape=(len(pts), len(pts)))
    return float(dijkstra(graph, directed=False, indices=0)[1])


coords = st.floats(-3.0, 3.0, allow_nan=False)
disk_st = st.tuples(st.tuples(coords, coords), st.floats(0.05, 0.8))
polygon_st = st.sampled_from(
    [
        (),
        (((-0.5, -0.5), (0.6, -0.3), (0.1, 0.7)),),
        (((-1.0, -1.0), (1.0, -1.0), (1.0, -0.5), (-0.5, -0.5), (-0.5, 1.0), (-1.0, 1.0)),),
    ]
)


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(
    disks=st.lists(disk_st, min_size=1, max_size=4),
    polygons=polygon_st,
    r=st.sampled_from([0.0, 0.05, 0.15]),
    start=st.tuples(coords, coords),
    goal=st.tuples(coords, coords),
)
def test_exact_is_never_beaten_by_a_brute_force_path(disks, polygons, r, start, goal):
    bounds = (-3.5, -3.5, 3.5, 3.5)
    ends = np.array([[start, start], [goal, goal]])
    assume(bool((_clearances(ends, disks, polygons, bounds, r) > 1e-3).all()))
    brute = _brute_force_length(start, goal, disks, polygons, bounds, r)
    try:
        path = exact_shortest_path(start, goal, disks, polygons, bounds, r)
    except BalanceBotError as err:
        assert err.code == ErrorCode.NO_VALID_PATH
        assert brute == math.inf
        return
    assert math.dist(start, goal) - 1e-12 <= path.length <= brute + 1e-6
    _assert_drivable(path, disks, polygons, bounds, r)


# ----- against the grid A* ------------------------------------------------------------------


def test_exact_is_below_the_grid_astar_and_close_to_it():
    # Cells whose centre keeps a clearance of half a diagonal are free, so every grid move
    # (within the two cells' circumscribed disks) is collision-free: the grid path is a free
    # polyline, at least the optimum and at most the octile excess (8.3 %) above it.
    disks = [((0.0, 0.3), 0.6), ((-1.2, -0.8), 0.4), ((1.3, -0.9), 0.3)]
    polygons = [((0.8, 0.8), (1.6, 1.0), (1.0, 1.7))]
    bounds, r, h = (-2.0, -2.0, 2.0, 2.0), 0.1, 0.02
    n = round((bounds[2] - bounds[0]) / h)
    centres = bounds[0] + h * (np.arange(n) + 0.5)
    xx, yy = np.meshgrid(centres, centres)
    cells = np.stack([xx.ravel(), yy.ravel()], axis=1)
    free = _clearances(np.stack([cells, cells], axis=1), disks, polygons, bounds, r)
    free = (free >= h * math.sqrt(0.5)).reshape(n, n)
    start_cell, goal_cell = (20, 10), (170, 185)  # (row = y index, col = x index)
    start = (centres[start_cell[1]], centres[start_cell[0]])
    goal = (centres[goal_cell[1]], centres[goal_cell[0]])
    _, cost = astar(free, start_cell, goal_cell)
    path = exact_shortest_path(start, goal, disks, polygons, bounds, r)
    assert path.length <= cost * h
    assert cost * h <= 1.0824 * path.length + 4 * h


# ----- OMPL's circle environment ----------------------------------------------------------


def _ompl_circles():
    rows = (OMPL_CIRCLES / "circle_obstacles.txt").read_text().splitlines()[2:]
    disks = [((float(x), float(y)), float(rad)) for _, x, y, rad in (r.split() for r in rows if r)]
    ends: dict[int, dict[str, tuple[float, float]]] = {}
    for row in (OMPL_CIRCLES / "circle_queries.txt").read_text().splitlines():
        if row.strip():
            k, which, x, y = row.split()
            ends.setdefault(int(k), {})[which.rstrip(":")] = (float(x), float(y))
    box = np.array([[c[0] - rad, c[1] - rad, c[0] + rad, c[1] + rad] for c, rad in disks])
    bounds = (*box[:, :2].min(axis=0), *box[:, 2:].max(axis=0))
    return disks, [(e["start"], e["goal"]) for _, e in sorted(ends.items())], bounds


def test_every_ompl_circle_query_is_solved_and_drivable():
    disks, queries, bounds = _ompl_circles()
    assert len(queries) == 100
    graph = TangentGraph(World(Scene(disks=tuple(disks), bounds=bounds)))
    for start, goal in queries:
        path = solve(graph, start, goal)
        assert path.length >= math.dist(start, goal) - 1e-9
        _assert_drivable(path, disks, [], bounds, 0.0)


# ----- every shipped scenario, leg by leg -----------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_missions_pass_the_independent_checks(name):
    scenario = load_scenario(name)
    planner = ExactLegPlanner(scenario)
    points: list[tuple[float, float]] = [scenario.start.xy]
    for leg in mission_legs(scenario):
        path = planner.plan_leg(leg.start, leg.goal, leg.closed_gates, 1.0)
        assert path.points[0] == leg.start and path.points[-1] == leg.goal
        assert _length(path.points) <= 1.005 * path.optimal_length_m + 1e-12
        space = ConfigurationSpace(scenario, closed_gates=leg.closed_gates)
        assert space.path_free(path.points), f"leg {leg.index} touches an obstacle"
        points += list(path.points[1:])
    assert plan_problems(scenario, points) == []
