"""FCL (:class:`FclWorld`) and shapely (:class:`ConfigurationSpace`) must agree.

Random scenarios (posts, open and closed gates, circles, convex and non-convex polygons, a point
or a disk robot) and random points and segments, many of them close to obstacle edges. Where the
exact shapely clearance is farther than TOL from 0, both models give the same answer, and the
clearances match.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.geometry.gates import BAR_HALF_THICKNESS
from balancebot.geometry.world import FclWorld
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

TOL = 1e-4  # metres


ARENA = Arena(-2.0, 2.0, -2.0, 2.0)


def _scenario(radius, gates=(), obstacles=(), arena=ARENA) -> Scenario:
    return Scenario(
        "t", arena, RobotSpec(2 * radius), Pose(0, 0), Pose(0, 0), gates, (), 1, obstacles
    )


# ----- hand-computed cases --------------------------------------------------------------------


@pytest.mark.parametrize(("offset", "collides"), [(0.001, False), (-0.001, True)])
def test_segment_tangent_to_a_post(offset, collides):
    r, post = 0.1225, 0.02
    scenario = _scenario(r, gates=(GateSpec("g", (0.0, 0.0), (0.0, -1.0), post),))
    y = r + post + offset  # the footprint passes the left post at this distance from its edge
    p0, p1 = (-1.5, y), (1.5, y)
    assert FclWorld(scenario).segment_collides(p0, p1) is collides
    assert ConfigurationSpace(scenario).segment_free(p0, p1) is not collides


@pytest.mark.parametrize("radius", [0.0, 0.05])
def test_a_long_segment_over_a_thin_bar_collides(radius):
    # Endpoints far apart and free; only the 2 mm bar lies between: sampling at any spacing
    # over its thickness would miss it.
    gate = GateSpec("g", (0.0, 0.9), (0.0, -0.9), 0.0)
    scenario = _scenario(radius, gates=(gate,))
    p0, p1 = (-1.7, 0.3), (1.7, -0.2)
    world, space = FclWorld(scenario), ConfigurationSpace(scenario)
    assert not world.disk_collides(*p0) and not world.disk_collides(*p1)
    assert world.segment_collides(p0, p1)
    assert not space.segment_free(p0, p1)
    world.set_gate_open("g", True)
    assert not world.segment_collides(p0, p1)
    assert space.with_closed_gates([]).segment_free(p0, p1)


# ----- random scenarios -------------------------------------------------------------------------

unit = st.floats(0.0, 1.0)


@st.composite
def star_polygons(draw, arena: Arena) -> PolygonObstacle:
    """A simple polygon, star-shaped about a centre, often non-convex."""
    n = draw(st.integers(3, 8))
    cx = arena.xmin + draw(unit) * arena.width
    cy = arena.ymin + draw(unit) * arena.height
    jitter = draw(st.lists(st.floats(-0.4, 0.4), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.05, 0.6), min_size=n, max_size=n))
    angles = [2 * math.pi * (i + j) / n for i, j in enumerate(jitter)]
    vertices = tuple(
        (cx + r * math.cos(a), cy + r * math.sin(a)) for a, r in zip(angles, radii, strict=True)
    )
    polygon = Polygon(vertices)
    assume(polygon.is_valid and polygon.area > 1e-4)
    return PolygonObstacle(vertices)


@st.composite
def gate_specs(draw, arena: Arena, index: int) -> GateSpec:
    cx = arena.xmin + draw(unit) * arena.width
    cy = arena.ymin + draw(unit) * arena.height
    angle = draw(st.floats(-math.pi, math.pi))
    half = draw(st.floats(0.05, 0.6))
    dx, dy = half * math.cos(angle), half * math.sin(angle)
    post = draw(st.floats(0.0, 0.05))
    return GateSpec(f"g{index}", (cx + dx, cy + dy), (cx - dx, cy - dy), post)


@st.composite
def scenarios(draw) -> tuple[Scenario, frozenset[str]]:
    xmin, ymin = draw(st.floats(-3.0, -1.0)), draw(st.floats(-3.0, -1.0))
    arena = Arena(xmin, xmin + draw(st.floats(1.5, 5.0)), ymin, ymin + draw(st.floats(1.5, 5.0)))
    radius = draw(st.one_of(st.just(0.0), st.floats(0.005, 0.2)))
    n_gates = draw(st.integers(0, 4))
    gates = tuple(draw(gate_specs(arena, i)) for i in range(n_gates))
    circles = draw(
        st.lists(
            st.builds(
                CircleObstacle,
                st.tuples(st.floats(arena.xmin, arena.xmax), st.floats(arena.ymin, arena.ymax)),
                st.floats(0.01, 0.4),
            ),
            max_size=3,
        )
    )
    polygons = draw(st.lists(star_polygons(arena), max_size=3))
    closed = draw(st.sets(st.sampled_from([g.name for g in gates]))) if gates else set()
    scenario = _scenario(radius, gates, (*circles, *polygons), arena)
    return scenario, frozenset(closed)


def _edge_features(scenario: Scenario, rng: np.random.Generator) -> list[tuple]:
    """(point, unit normal, offset) of a random place on every obstacle's and wall's edge: the
    obstacle's edge is at ``point + offset * normal``, the edge runs along the normal's left."""
    features = []

    def disk(center, radius):
        angle = rng.uniform(-math.pi, math.pi)
        features.append((np.asarray(center), np.array([math.cos(angle), math.sin(angle)]), radius))

    def edge(a, b, offset):
        a, b = np.asarray(a), np.asarray(b)
        along = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-along[1], along[0]]) * rng.choice([-1.0, 1.0])
        features.append((a + rng.uniform() * (b - a), normal, offset))

    for g in scenario.gates:
        disk(g.left, g.post_radius)
        disk(g.right, g.post_radius)
        edge(g.left, g.right, BAR_HALF_THICKNESS)
    for ob in scenario.obstacles:
        if isinstance(ob, CircleObstacle):
            disk(ob.center, ob.radius)
        else:
            ring = [*ob.vertices, ob.vertices[0]]
            for a, b in itertools.pairwise(ring):
                edge(a, b, 0.0)
    a = scenario.arena
    corners = [(a.xmin, a.ymin), (a.xmax, a.ymin), (a.xmax, a.ymax), (a.xmin, a.ymax)]
    for p, q in itertools.pairwise([*corners, corners[0]]):
        edge(p, q, 0.0)
    return features


def _queries(scenario: Scenario, rng: np.random.Generator, n: int):
    """Points and segments: uniform ones, and ones within a few millimetres of touching an edge
    (a segment along the edge's tangent, so the whole stadium skims it)."""
    a, r = scenario.arena, scenario.robot.radius
    points = list(rng.uniform([a.xmin - 0.2, a.ymin - 0.2], [a.xmax + 0.2, a.ymax + 0.2], (n, 2)))
    segments = [(points[i], points[(i + 1) % n]) for i in range(n)]
    for base, normal, offset in _edge_features(scenario, rng):
        point = base + normal * (offset + r + rng.uniform(-0.003, 0.003))
        tangent = np.array([-normal[1], normal[0]]) * rng.uniform(0.005, 0.8)
        points.append(point)
        segments.append((point - tangent * rng.uniform(), point + tangent * rng.uniform()))
    return np.array(points), segments


@settings(max_examples=70, deadline=None)
@given(case=scenarios(), seed=st.integers(0, 2**32 - 1))
def test_fcl_and_shapely_agree_on_points_and_segments(case, seed):
    scenario, closed = case
    space = ConfigurationSpace(scenario, closed)
    world = FclWorld(scenario, closed)
    points, segments = _queries(scenario, np.random.default_rng(seed), 20)
    for p in points:
        c = space.clearance(*p)
        if abs(c) <= TOL:
            continue
        assert world.disk_collides(*p) == (c < 0.0), (p, c)
        if c > 0.0:
            assert world.clearance(*p) == pytest.approx(c, abs=TOL)
        else:
            assert world.clearance(*p) <= 0.0
    for p0, p1 in segments:
        s = space.segment_clearance(p0, p1)
        if abs(s) > TOL:
            assert world.segment_collides(p0, p1) == (s < 0.0), (p0, p1, s)
            assert space.segment_free(p0, p1) == (s > 0.0)


@settings(max_examples=25, deadline=None)
@given(case=scenarios(), seed=st.integers(0, 2**32 - 1))
def test_toggled_world_agrees_with_a_fresh_space(case, seed):
    scenario, closed = case
    assume(scenario.gates)
    world = FclWorld(scenario)  # every gate closed, then opened one by one
    for name in {g.name for g in scenario.gates} - closed:
        world.set_gate_open(name, True)
    assert world.closed_gates == closed
    space = ConfigurationSpace(scenario).with_closed_gates(closed)
    rng = np.random.default_rng(seed)
    path, _ = _queries(scenario, rng, 6)
    path = path[rng.permutation(len(path))[:6]]
    expected = None
    for i, (p0, p1) in enumerate(itertools.pairwise(path)):
        s = space.segment_clearance(p0, p1)
        assume(abs(s) > TOL)
        if s < 0.0 and expected is None:
            expected = i
    assert world.path_collides(path) == expected
    assert space.path_free(path) == (expected is None)
