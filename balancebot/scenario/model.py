"""The scenario as validated, frozen data (docs/interface.md, "Scenario files"). Units: metres and
radians.

Built only by :mod:`balancebot.scenario.loader`, which checks every field first, so code that
receives a :class:`Scenario` may trust it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Point = tuple[float, float]


@dataclass(frozen=True)
class Arena:
    """Axis-aligned arena bounds in metres; the robot's whole footprint must stay inside."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin

    def contains(self, p: Point) -> bool:
        return self.xmin <= p[0] <= self.xmax and self.ymin <= p[1] <= self.ymax


@dataclass(frozen=True)
class RobotSpec:
    """The robot's footprint: a disk of diameter ``max_width`` metres (report II.D); 0 = a point."""

    max_width: float = 0.245

    @property
    def radius(self) -> float:
        """Footprint radius in metres."""
        return self.max_width / 2.0


@dataclass(frozen=True)
class Pose:
    """A planar pose: x, y in metres, theta in radians counter-clockwise from +x."""

    x: float
    y: float
    theta: float = 0.0

    @property
    def xy(self) -> Point:
        return (self.x, self.y)


@dataclass(frozen=True)
class GateSpec:
    """A gate as written in the file: two post centres (metres) and the post radius (metres).

    Driving along the gate's normal, ``left`` is on the robot's left.
    """

    name: str
    left: Point
    right: Point
    post_radius: float = 0.02


@dataclass(frozen=True)
class CircleObstacle:
    """A disk obstacle: centre (metres) and radius (metres)."""

    center: Point
    radius: float


@dataclass(frozen=True)
class PolygonObstacle:
    """A simple polygon obstacle: its vertices in metres, in order (either orientation)."""

    vertices: tuple[Point, ...]


Obstacle = CircleObstacle | PolygonObstacle


@dataclass(frozen=True)
class Scenario:
    """A validated mission: arena, robot, start and goal, gates in order, waypoints, laps."""

    name: str
    arena: Arena
    robot: RobotSpec
    start: Pose
    goal: Pose
    gates: tuple[GateSpec, ...] = ()
    waypoints: tuple[Point, ...] = ()
    laps: int = 1
    obstacles: tuple[Obstacle, ...] = ()
    description: str = ""
    version: int = 1
    source: str | None = field(default=None, compare=False)

    def to_mapping(self) -> dict:
        """The scenario as a plain mapping of the YAML schema (loads back to an equal Scenario)."""
        obstacles: list[dict] = []
        for ob in self.obstacles:
            if isinstance(ob, CircleObstacle):
                obstacles.append({"circle": {"center": list(ob.center), "radius": ob.radius}})
            else:
                obstacles.append({"polygon": [list(v) for v in ob.vertices]})
        return {
            "version": self.version,
            "name": self.name,
            "description": self.description,
            "arena": {
                "xmin": self.arena.xmin,
                "xmax": self.arena.xmax,
                "ymin": self.arena.ymin,
                "ymax": self.arena.ymax,
            },
            "robot": {"max_width": self.robot.max_width},
            "start": {"x": self.start.x, "y": self.start.y, "theta": self.start.theta},
            "goal": {"x": self.goal.x, "y": self.goal.y},
            "gates": [
                {
                    "name": g.name,
                    "left": list(g.left),
                    "right": list(g.right),
                    "post_radius": g.post_radius,
                }
                for g in self.gates
            ],
            "waypoints": [list(w) for w in self.waypoints],
            "laps": self.laps,
            "obstacles": obstacles,
        }
