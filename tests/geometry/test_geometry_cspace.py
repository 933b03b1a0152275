"""The shapely configuration space: exact queries on hand cases, and their properties."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.geometry.cspace import (
    INFLATION_TOLERANCE,
    ConfigurationSpace,
    arc_quad_segs,
)
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

R = 0.1  # footprint radius of the hand cases
L_SHAPE = ((0.0, 0.0), (1.0, 0.0), (1.0, 0.2), (0.2, 0.2), (0.2, 1.0), (0.0, 1.0))


def scenario(radius=R, gates=(), obstacles=(), arena=(-2.0, 2.0, -2.0, 2.0)) -> Scenario:
    return Scenario(
        "t", Arena(*arena), RobotSpec(2 * radius), Pose(0, 0), Pose(0, 0), gates, (), 1, obstacles
    )


def test_clearance_of_a_post_a_circle_a_polygon_and_the_wall():
    post = GateSpec("g", (0.0, 0.5), (0.0, -0.5), 0.02)
    space = ConfigurationSpace(scenario(gates=(post,)))
    assert space.clearance(0.4, 0.5) == pytest.approx(0.4 - 0.02 - R)
    space = ConfigurationSpace(scenario(obstacles=(CircleObstacle((1.0, 1.0), 0.3),)))
    assert space.clearance(1.0, 0.2) == pytest.approx(0.8 - 0.3 - R)
    space = ConfigurationSpace(scenario(obstacles=(PolygonObstacle(L_SHAPE),)))
    assert space.clearance(0.6, 0.6) == pytest.approx(0.4 - R)  # in the notch: 0.4 to an arm
    assert space.clearance(0.1, 0.5) == pytest.approx(-R)  # centre inside the wall
    assert space.clearance(1.8, -1.0) == pytest.approx(0.2 - R)  # 0.2 from the arena's side
    assert space.clearance(2.5, 0.0) == pytest.approx(-0.5 - R)  # outside the arena


def test_a_closed_gates_bar_blocks_only_while_closed_and_its_posts_always():
    gate = GateSpec("g", (0.0, 0.5), (0.0, -0.5), 0.02)
    closed = ConfigurationSpace(scenario(gates=(gate,)))
    opened = closed.with_closed_gates([])
    assert closed.closed_gates == {"g"} and opened.closed_gates == frozenset()
    assert not closed.segment_free((-0.5, 0.0), (0.5, 0.0))
    assert opened.segment_free((-0.5, 0.0), (0.5, 0.0))
    assert not opened.segment_free((-0.5, 0.5), (0.5, 0.5))  # through the left post
    assert closed.clearance(-0.3, 0.0) == pytest.approx(0.3 - 0.001 - R)  # bar half-thickness
    assert closed.closed_gates == {"g"}  # with_closed_gates left the original alone


def test_unknown_gate_names_are_rejected():
    gate = GateSpec("g", (0.0, 0.5), (0.0, -0.5), 0.02)
    with pytest.raises(ValueError, match="nope"):
        ConfigurationSpace(scenario(gates=(gate,)), closed_gates=["nope"])


def test_a_self_intersecting_polygon_is_rejected():
    bowtie = PolygonObstacle(((0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)))
    with pytest.raises(ValueError, match=r"obstacles\[0\]"):
        ConfigurationSpace(scenario(obstacles=(bowtie,)))


def test_point_robot_touching_an_edge_collides_and_a_hair_away_is_free():
    space = ConfigurationSpace(scenario(radius=0.0, obstacles=(PolygonObstacle(L_SHAPE),)))
    assert space.radius == 0.0
    assert not space.point_free(0.5, 0.2)
    assert space.point_free(0.5, 0.2 + 1e-6)
    assert not space.segment_free((0.5, 0.5), (0.5, 0.1))
    assert space.segment_free((0.5, 0.5), (0.9, 0.5))


def test_segment_tangent_to_a_post_by_plus_and_minus_one_millimetre():
    space = ConfigurationSpace(scenario(obstacles=(CircleObstacle((0.0, 0.0), 0.02),)))
    miss = 0.02 + R + 0.001
    assert space.segment_free((-1.0, miss), (1.0, miss))
    assert space.segment_clearance((-1.0, miss), (1.0, miss)) == pytest.approx(0.001)
    assert not space.segment_free((-1.0, miss - 0.002), (1.0, miss - 0.002))


def test_path_free_and_the_arena_wall():
    space = ConfigurationSpace(scenario(obstacles=(CircleObstacle((0.0, 0.0), 0.3),)))
    assert space.path_free([(-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)])
    assert not space.path_free([(-1.0, -1.0), (1.0, 1.0)])  # through the circle
    assert not space.path_free([(-1.0, 1.0), (-1.95, 1.0)])  # footprint over the wall
    assert space.path_free([(1.0, 1.0)]) and not space.path_free([(0.0, 0.0)])


def test_bounds_shrunk_and_an_arena_too_small_for_the_robot():
    space = ConfigurationSpace(scenario())
    assert space.bounds_shrunk.equals(shapely.box(-1.9, -1.9, 1.9, 1.9))
    tiny = ConfigurationSpace(scenario(arena=(0.0, 0.15, 0.0, 1.0)))
    assert tiny.bounds_shrunk.is_empty and tiny.free.is_empty


@pytest.mark.parametrize("radius", [0.001, 0.02, 0.1425, 1.0, 5.0])
def test_arc_quad_segs_is_the_fewest_within_tolerance(radius):
    q = arc_quad_segs(radius)

    def overshoot(segs):
        return radius * (1.0 / math.cos(math.pi / (4 * segs)) - 1.0)

    assert overshoot(q) < INFLATION_TOLERANCE
    assert q == 1 or overshoot(q - 1) >= INFLATION_TOLERANCE


def test_inflated_boundary_lies_within_tolerance_outside_the_true_obstacles():
    gates = (GateSpec("g", (0.5, 0.6), (0.5, -0.4), 0.03),)
    obstacles = (CircleObstacle((-0.8, 0.8), 0.25), PolygonObstacle(L_SHAPE))
    space = ConfigurationSpace(scenario(gates=gates, obstacles=obstacles, arena=(-3, 3, -3, 3)))
    boundary = shapely.get_coordinates(space.inflated_obstacles.boundary)
    segments = shapely.segmentize(space.inflated_obstacles.boundary, 0.01)
    for pts in (boundary, shapely.get_coordinates(segments)):
        c = space.clearances(pts)
        assert c.min() >= -1e-9  # the approximation never cuts into an inflated obstacle
        assert c.max() < INFLATION_TOLERANCE


def test_lazy_geometry_is_built_once_under_concurrency():
    obstacles = tuple(CircleObstacle((x, 0.0), 0.1) for x in np.linspace(-1.5, 1.5, 7))
    space = ConfigurationSpace(scenario(obstacles=obstacles))
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda _: space.free, range(8)))
    assert all(r is results[0] for r in results)
    assert results[0].area == pytest.approx(3.8 * 3.8 - 7 * math.pi * 0.2**2, rel=1e-3)


# ----- properties ---------------------------------------------------------------------------

FIELD = scenario(
    gates=(
        GateSpec("a", (0.6, -0.6), (0.6, 0.0), 0.02),
        GateSpec("b", (-0.6, 0.6), (0.0, 0.6), 0.02),
    ),
    obstacles=(
        CircleObstacle((-1.0, -1.0), 0.3),
        PolygonObstacle(L_SHAPE),
        PolygonObstacle(((1.0, 1.0), (1.6, 1.1), (1.2, 1.6))),
    ),
)
SPACE = ConfigurationSpace(FIELD, closed_gates=["a"])
xy = st.floats(-2.3, 2.3, allow_nan=False)
point = st.tuples(xy, xy)


@settings(max_examples=150, deadline=None)
@given(p=point, q=point)
def test_boolean_queries_match_the_sign_of_the_clearances(p, q):
    assert SPACE.point_free(*p) == (SPACE.clearance(*p) > 0.0)
    assert SPACE.segment_free(p, q) == (SPACE.segment_clearance(p, q) > 0.0)
    assert SPACE.segment_clearance(p, p) == pytest.approx(SPACE.clearance(*p), abs=1e-12)
    batch = SPACE.clearances([p, q])
    assert batch == pytest.approx([SPACE.clearance(*p), SPACE.clearance(*q)], abs=1e-12)
    assert list(SPACE.free_mask([p, q])) == [SPACE.point_free(*p), SPACE.point_free(*q)]


@settings(max_examples=100, deadline=None)
@given(p=point, q=point)
def test_segment_clearance_is_the_minimum_along_the_segment(p, q):
    n = 400
    samples = np.linspace(p, q, n)
    along = SPACE.clearances(samples)
    spacing = math.dist(p, q) / (n - 1)
    exact = SPACE.segment_clearance(p, q)
    # Clearance is 1-Lipschitz, so the sampled minimum overshoots by at most half a spacing.
    assert exact <= along.min() + 1e-12
    assert exact >= along.min() - spacing / 2.0 - 1e-12


@settings(max_examples=200, deadline=None)
@given(p=point)
def test_inflated_free_region_agrees_with_the_exact_check(p):
    c = SPACE.clearance(*p)
    if abs(c) > 2 * INFLATION_TOLERANCE:
        assert SPACE.free.contains(shapely.Point(p)) == (c > 0.0)


def test_scenario_plot_draws_every_gate_and_writes_a_png(tmp_path):
    from balancebot.geometry.plot import plot_path, plot_scenario, save_scenario_plot

    gates = (GateSpec("g1", (0.6, -0.6), (0.6, 0.0), 0.02), GateSpec("g2", (-0.6, 0.6), (0.0, 0.6)))
    field = scenario(gates=gates, obstacles=(PolygonObstacle(L_SHAPE),))
    ax = plot_scenario(field, closed_gates=["g2"])
    assert sorted(t.get_text() for t in ax.texts if t.get_text()) == ["1", "2"]
    bars = [line for line in ax.lines if line.get_linewidth() == 3.0]
    assert len(bars) == 1 and list(bars[0].get_xdata()) == [-0.6, 0.0]
    assert ax.get_aspect() == 1.0 and ax.get_xlabel() == "x [m]"
    line = plot_path(ax, [(0.0, 0.0), (1.0, 1.0)])
    assert ax.get_legend() is not None and line.get_label() == "path"
    out = save_scenario_plot(field, tmp_path / "field.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
