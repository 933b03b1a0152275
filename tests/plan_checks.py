"""An independent checker of planned paths, for every planner's tests.

It reads the scenario's raw shapes and measures with shapely directly; it shares no code with
the geometry package or the planners (only the bar's half-thickness, a constant of the model).
A polyline passes when:

- it starts at the start, ends at the goal and visits the scenario's waypoints in order, lap by lap;
- the footprint (a disk of the robot's radius) stays clear of every post, obstacle and wall, and
  of every gate bar that is closed at that moment;
- each gate segment it crosses is crossed along the gate's normal (never against it, whether
  or not the gate was passed before: a wrong-way pass), and only on the gate's own pass (the
  next gate of the lap) or after the gate has opened in the current lap; a pass spans
  the segments whose footprint touches the gate's bar right before and after its crossing (on a
  densely sampled path, several: the enter and exit points of a polyline are clear of it), so
  the lap's last pass closes the gates again only once the robot is clear of that gate;
- every gate is passed in order in every lap.

``plan_problems`` returns the violations as sentences (empty when the path is good), so a failing
test says what went wrong and where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import shapely
from shapely.geometry import LineString, Point, Polygon

from balancebot.geometry.gates import BAR_HALF_THICKNESS
from balancebot.scenario.model import CircleObstacle, Scenario

TOLERANCE_M = 1e-7
"""Slack in metres for floating-point round-off in clearance and end-point comparisons."""


@dataclass(frozen=True)
class _GateLine:
    name: str
    line: LineString
    normal: tuple[float, float]
    post_radius: float


def _gate_lines(scenario: Scenario) -> list[_GateLine]:
    lines = []
    for g in scenario.gates:
        (lx, ly), (rx, ry) = g.left, g.right
        vx, vy = ly - ry, rx - lx
        norm = math.hypot(vx, vy)
        lines.append(
            _GateLine(g.name, LineString([g.left, g.right]), (vx / norm, vy / norm), g.post_radius)
        )
    return lines


def _static_shapes(scenario: Scenario) -> list[tuple[str, shapely.Geometry, float]]:
    """(label, raw shape, radius to subtract from distances) for posts and obstacles."""
    shapes = []
    for g in scenario.gates:
        shapes.append((f"gate {g.name} left post", Point(g.left), g.post_radius))
        shapes.append((f"gate {g.name} right post", Point(g.right), g.post_radius))
    for i, ob in enumerate(scenario.obstacles):
        if isinstance(ob, CircleObstacle):
            shapes.append((f"obstacle {i}", Point(ob.center), ob.radius))
        else:
            shapes.append((f"obstacle {i}", Polygon(ob.vertices), 0.0))
    return shapes


def plan_problems(
    scenario: Scenario, points: list[tuple[float, float]], visit_tolerance: float = TOLERANCE_M
) -> list[str]:
    """Every way the polyline ``points`` (metres) breaks the scenario's rules; empty if none.
    ``visit_tolerance``: how near a vertex must come to each scenario waypoint, m (a sampled
    trajectory passes it between two samples)."""
    if len(points) < 2:
        return [f"a path needs at least 2 points, got {len(points)}"]
    problems = _end_problems(scenario, points, visit_tolerance)
    problems += _wall_problems(scenario, points)
    problems += _static_problems(scenario, points)
    problems += _gate_problems(scenario, points)
    return problems


def _close(p, q) -> bool:
    return math.hypot(p[0] - q[0], p[1] - q[1]) <= TOLERANCE_M


def _end_problems(scenario: Scenario, points, visit_tolerance: float = TOLERANCE_M) -> list[str]:
    problems = []
    if not _close(points[0], scenario.start.xy):
        problems.append(f"path starts at {points[0]}, not at the start {scenario.start.xy}")
    if not _close(points[-1], scenario.goal.xy):
        problems.append(f"path ends at {points[-1]}, not at the goal {scenario.goal.xy}")
    expected = list(scenario.waypoints) * scenario.laps
    k = 0
    for p in points:
        if k < len(expected) and math.dist(p, expected[k]) <= visit_tolerance:
            k += 1
    if k < len(expected):
        problems.append(f"waypoint {expected[k]} (visit {k + 1}) is not on the path in order")
    return problems


def _wall_problems(scenario: Scenario, points) -> list[str]:
    a, r = scenario.arena, scenario.robot.radius
    # The shrunken arena is convex, so checking the vertices checks the segments too.
    return [
        f"vertex {i} {p} puts the footprint outside the arena"
        for i, p in enumerate(points)
        if not (
            a.xmin + r - TOLERANCE_M <= p[0] <= a.xmax - r + TOLERANCE_M
            and a.ymin + r - TOLERANCE_M <= p[1] <= a.ymax - r + TOLERANCE_M
        )
    ]


def _static_problems(scenario: Scenario, points) -> list[str]:
    r = scenario.robot.radius
    problems = []
    for i in range(len(points) - 1):
        seg = _segment(points[i], points[i + 1])
        for label, shape, radius in _static_shapes(scenario):
            gap = shapely.distance(shape, seg) - radius - r
            if gap < -TOLERANCE_M:
                problems.append(f"segment {i} brings the footprint {-gap:.3g} m into {label}")
    return problems


def _segment(p, q) -> shapely.Geometry:
    return Point(p) if _close(p, q) else LineString([p, q])


def _gate_problems(scenario: Scenario, points) -> list[str]:
    """Walk the path, tracking which gates are open, and judge every crossing."""
    gates = _gate_lines(scenario)
    if not gates:
        return []
    r = scenario.robot.radius
    problems: list[str] = []
    is_open: set[str] = set()
    passing: set[str] = set()
    approaching = _approaches(gates, points, r)
    next_gate, laps_done = 0, 0
    for i in range(len(points) - 1):
        p, q = points[i], points[i + 1]
        seg = _segment(p, q)
        d = (q[0] - p[0], q[1] - p[1])
        passing = {
            g.name for g in gates if g.name in passing and _touches(g, seg, r) and _leaving(g, p, q)
        }
        opened_here: set[str] = set(passing)
        if next_gate < len(gates) and gates[next_gate].name in approaching[i]:
            opened_here.add(gates[next_gate].name)
        for k in _crossings_in_order(gates, p, seg):
            gate = gates[k]
            forward = d[0] * gate.normal[0] + d[1] * gate.normal[1] > 0.0
            if k == next_gate and forward and laps_done < scenario.laps:
                is_open.add(gate.name)
                opened_here.add(gate.name)
                passing.add(gate.name)
                next_gate += 1
                if next_gate == len(gates):
                    laps_done += 1
                    if laps_done < scenario.laps:
                        is_open, next_gate = set(), 0
            elif not forward:
                # A gate has a direction: crossing it back is wrong, open or not.
                problems.append(f"segment {i} crosses gate {gate.name} the wrong way")
            elif gate.name not in is_open:
                problems.append(f"segment {i} crosses closed gate {gate.name} (along its normal)")
        problems += _closed_bar_problems(gates, is_open | opened_here, seg, i, r)
    if laps_done < scenario.laps:
        problems.append(f"only {laps_done} of {scenario.laps} laps through all gates were driven")
    return problems


def _approaches(gates: list[_GateLine], points, r: float) -> list[set[str]]:
    """Per segment, the gates it approaches: it lies on the gate's enter side, its footprint
    touches the gate's bar, and so does every segment after it up to one that crosses that gate
    along its normal."""
    segs = [_segment(points[i], points[i + 1]) for i in range(len(points) - 1)]
    found: list[set[str]] = [set() for _ in segs]
    for gate in gates:
        for i, seg in enumerate(segs):
            d = (points[i + 1][0] - points[i][0], points[i + 1][1] - points[i][1])
            forward = d[0] * gate.normal[0] + d[1] * gate.normal[1] > 0.0
            if forward and not seg.intersection(gate.line).is_empty:
                k = i - 1
                while k >= 0 and _touches(gate, segs[k], r) and _before(gate, points[k : k + 2]):
                    found[k].add(gate.name)
                    k -= 1
    return found


def _side(gate: _GateLine, point) -> float:
    """Signed distance of ``point`` from the gate's line, along its normal (exit side > 0)."""
    (ax, ay), _ = gate.line.coords
    return (point[0] - ax) * gate.normal[0] + (point[1] - ay) * gate.normal[1]


def _before(gate: _GateLine, ends) -> bool:
    """A segment on the gate's enter side, heading for its line (an approach of its pass)."""
    p, q = ends
    return _side(gate, p) <= _side(gate, q) <= 0.0


def _leaving(gate: _GateLine, p, q) -> bool:
    """A segment on the gate's exit side, moving away from its line (the end of its pass)."""
    return 0.0 <= _side(gate, p) <= _side(gate, q)


def _touches(gate: _GateLine, seg, r: float) -> bool:
    """The footprint swept along ``seg`` still reaches the gate's bar."""
    return shapely.distance(gate.line, seg) - BAR_HALF_THICKNESS - r < TOLERANCE_M


def _crossings_in_order(gates: list[_GateLine], p, seg) -> list[int]:
    """Indices of the gate lines the segment crosses, nearest to its start first."""
    hits = []
    for k, gate in enumerate(gates):
        cut = seg.intersection(gate.line)
        if not cut.is_empty:
            hits.append((shapely.distance(Point(p), cut), k))
    return [k for _, k in sorted(hits)]


def _closed_bar_problems(gates, exempt: set[str], seg, i: int, r: float) -> list[str]:
    """The footprint must keep off the bars of closed gates.

    ``exempt`` holds the gates open during the segment, including one whose own pass it is (a
    lap's last pass closes every gate again, but only after the segment has gone through).
    """
    problems = []
    for gate in gates:
        if gate.name in exempt:
            continue
        gap = shapely.distance(gate.line, seg) - BAR_HALF_THICKNESS - r
        if gap < -TOLERANCE_M:
            problems.append(
                f"segment {i} brings the footprint {-gap:.3g} m into the closed bar "
                f"of gate {gate.name}"
            )
    return problems


def plan_points(plan) -> list[tuple[float, float]]:
    """The driven polyline of a :class:`Plan` (its waypoints, in order)."""
    return [(w.x, w.y) for w in plan.waypoints]


def polyline_length(points) -> float:
    return sum(math.dist(points[i], points[i + 1]) for i in range(len(points) - 1))


def assert_plan_ok(scenario: Scenario, plan) -> None:
    """Fail with every violation listed when the plan breaks a rule; also check its bookkeeping."""
    points = plan_points(plan)
    problems = plan_problems(scenario, points)
    if abs(plan.length_m - polyline_length(points)) > 1e-6 * max(1.0, plan.length_m):
        problems.append(f"length_m {plan.length_m} is not the polyline's {polyline_length(points)}")
    kinds = [w.kind for w in plan.waypoints]
    if kinds[0] != "start" or kinds[-1] != "goal":
        problems.append(f"first and last waypoint kinds are {kinds[0]}, {kinds[-1]}")
    problems += [
        f"waypoint {i} has unknown kind {k!r}"
        for i, k in enumerate(kinds)
        if k not in ("start", "enter", "exit", "turn", "goal", "cross")
    ]
    assert not problems, f"{plan.planner} on {scenario.name}:\n  " + "\n  ".join(problems)
