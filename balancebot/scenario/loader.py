"""Read a scenario file or mapping once, validate everything, return a frozen :class:`Scenario`.

Every problem is collected with its code and field path (``gates[1].left: expected [x, y]
numbers, got 'abc'``) and raised together in one :class:`BalanceBotError`.

``geometry=False`` checks the schema only (keys, types, ranges, names) and skips the geometric
checks of ``checks.py`` (points free and in the arena, gates wide enough, passes clear), which
need shapely: the controller on the robot loads its scenario that way, and the planning service,
which checks everything, refuses a scenario whose geometry is wrong.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.geometry.angles import wrap_angle
from balancebot.scenario import catalog
from balancebot.scenario.fields import Problems, describe
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

MAX_FILE_BYTES = 1 << 20
MAX_GATES = 200
MAX_OBSTACLES = 1000
MAX_WAYPOINTS = 1000
MAX_POLYGON_VERTICES = 1000
MAX_LAPS = 1000
MAX_YAML_NODES = 50_000
"""Most YAML values (scalars, lists, mappings) one file may hold: PyYAML keeps a node of ~700 bytes
for each until the document ends, so a 1 MiB flow list of 500,000 numbers would take 340 MiB
before any limit above is seen. 50,000 holds every limit above at once but the polygons'
(1000 x 1000 vertices is 3 million values; 16,000 vertices fit)."""
DEFAULT_POST_RADIUS = 0.02

TOP_KEYS = (
    "version",
    "name",
    "description",
    "arena",
    "robot",
    "start",
    "goal",
    "gates",
    "waypoints",
    "laps",
    "obstacles",
)


class _TooManyNodes(Exception):
    """The document holds more than MAX_YAML_NODES values."""


class _StrictLoader(yaml.SafeLoader):
    """safe_load that also rejects duplicate keys and aliases (no billion-laughs expansion), and
    stops composing past MAX_YAML_NODES values (memory bounded by the count, not the bytes)."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._nodes = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.MarkedYAMLError(None, None, "YAML aliases (*name) are not supported", mark)
        self._nodes += 1
        if self._nodes > MAX_YAML_NODES:
            raise _TooManyNodes(self.peek_event().start_mark.line + 1)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                duplicate = False
            if duplicate:
                raise yaml.MarkedYAMLError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            if isinstance(key, int | str | float | bool | type(None)):
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_scenario(ref: str | Path, *, geometry: bool = True) -> Scenario:
    """Load a shipped scenario by name (``seed-gates-x10``) or a YAML file by path."""
    path = catalog.resolve(ref)
    return load_scenario_file(path, default_name=catalog.name_of(path), geometry=geometry)


def load_scenario_file(
    path: Path, *, default_name: str | None = None, geometry: bool = True
) -> Scenario:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO, f"cannot read {path}: {exc.strerror}"
        ) from None
    if size > MAX_FILE_BYTES:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"{path} is {size} bytes; at most {MAX_FILE_BYTES} are allowed",
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BalanceBotError.of(ErrorCode.INVALID_SCENARIO, f"cannot read {path}: {exc}") from None
    return load_scenario_text(
        text, source=str(path), default_name=default_name or path.stem, geometry=geometry
    )


def load_scenario_text(
    text: str,
    *,
    source: str | None = None,
    default_name: str | None = None,
    geometry: bool = True,
) -> Scenario:
    """Parse YAML text into a validated Scenario."""
    if len(text.encode("utf-8", errors="replace")) > MAX_FILE_BYTES:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED, f"scenario text exceeds {MAX_FILE_BYTES} bytes"
        )
    data = parse_yaml(text, source=source)
    return parse_scenario(data, source=source, default_name=default_name, geometry=geometry)


def parse_yaml(text: str, *, source: str | None = None) -> object:
    where = source or "scenario"
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except _TooManyNodes as exc:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"{where}: more than {MAX_YAML_NODES} values (reached at line {exc.args[0]})",
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO, f"{where}: YAML syntax error{line}: {exc.problem}"
        ) from None
    except (yaml.YAMLError, RecursionError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO, f"{where}: YAML error: {exc}"
        ) from None
    except Exception as exc:  # only PyYAML runs in the try
        # SafeLoader's constructors raise whatever their parsing of a tagged value raises
        # (`!!bool maybe` KeyError, `!!int ''` IndexError, `!!timestamp x` ValueError), and int()
        # refuses literals over Python's 4300-digit limit: all of it is the file's fault.
        reason = (
            "a number has more than 4300 digits"
            if "digits" in str(exc)
            else f"a value does not fit its YAML tag ({type(exc).__name__}: {exc})"
        )
        raise BalanceBotError.of(ErrorCode.INVALID_SCENARIO, f"{where}: {reason}") from None
    if data is None:
        raise BalanceBotError.of(ErrorCode.INVALID_SCENARIO, f"{where}: the file is empty")
    return data


def parse_scenario(
    data: object,
    *,
    source: str | None = None,
    default_name: str | None = None,
    geometry: bool = True,
) -> Scenario:
    """Validate a mapping of the YAML schema (docs/interface.md, "Scenario files") into a
    Scenario."""
    if not isinstance(data, dict):
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO,
            f"a scenario must be a mapping of keys to values, got {describe(data)}",
        )
    problems = Problems()
    scenario = _read(problems, data, default_name or "scenario", source)
    if geometry and scenario is not None and not problems.items:
        from balancebot.scenario.checks import check_geometry  # shapely: not on the robot

        check_geometry(problems, scenario)
    if problems.items:
        raise BalanceBotError(_ordered(problems.items))
    assert scenario is not None
    return scenario


def _ordered(items: list[Problem]) -> list[Problem]:
    """Put the most specific code first so callers that show one headline show the right one."""
    priority = {code: i for i, code in enumerate(ErrorCode)}
    priority[ErrorCode.INVALID_SCENARIO] = len(priority)
    return sorted(items, key=lambda p: priority[p.code])


def _read(problems: Problems, data: dict, default_name: str, source: str | None) -> Scenario | None:
    problems.mapping("", data, required=("arena", "start"), optional=TOP_KEYS)
    version = data.get("version", 1)
    if version != 1 or isinstance(version, bool):
        problems.add("version", f"only version 1 is supported, got {describe(version)}")
    name = problems.text("name", data.get("name", default_name)) or default_name
    description = problems.text("description", data.get("description", ""), max_length=2000)
    arena = _arena(problems, data.get("arena"))
    robot = _robot(problems, data.get("robot", {}))
    start = _pose(problems, "start", data.get("start"), theta=True)
    goal = _pose(problems, "goal", data["goal"], theta=True) if "goal" in data else start
    laps = problems.integer("laps", data.get("laps", 1), minimum=1)
    if laps is not None and laps > MAX_LAPS:
        problems.add("laps", f"at most {MAX_LAPS} laps are allowed", ErrorCode.LIMIT_EXCEEDED)
    gates = _gates(problems, data.get("gates", []))
    waypoints = _points(problems, "waypoints", data.get("waypoints", []), MAX_WAYPOINTS)
    obstacles = _obstacles(problems, data.get("obstacles", []))
    parts = (arena, robot, start, goal, laps, gates, waypoints, obstacles)
    if any(p is None for p in parts) or problems.items:
        return None
    return Scenario(
        name=name,
        arena=arena,
        robot=robot,
        start=start,
        goal=goal,
        gates=tuple(gates),
        waypoints=tuple(waypoints),
        laps=laps,
        obstacles=tuple(obstacles),
        description=description or "",
        source=source,
    )


def _arena(problems: Problems, value: object) -> Arena | None:
    keys = ("xmin", "xmax", "ymin", "ymax")
    if problems.mapping("arena", value, required=keys) is None:
        return None
    nums = {k: problems.number(f"arena.{k}", value[k]) for k in keys if k in value}
    if len(nums) < 4 or any(v is None for v in nums.values()):
        return None
    for lo, hi in (("xmin", "xmax"), ("ymin", "ymax")):
        if nums[lo] >= nums[hi]:
            problems.add(
                f"arena.{hi}",
                f"must be greater than arena.{lo} ({nums[lo]:g}), "
                f"got {nums[hi]:g}: the arena is inverted or empty",
            )
    return Arena(**nums)


def _robot(problems: Problems, value: object) -> RobotSpec | None:
    if problems.mapping("robot", value, optional=("max_width",)) is None:
        return None
    width = problems.number(
        "robot.max_width", value.get("max_width", RobotSpec.max_width), minimum=0.0
    )
    return None if width is None else RobotSpec(max_width=width)


def _pose(problems: Problems, path: str, value: object, *, theta: bool) -> Pose | None:
    optional = ("theta",) if theta else ()
    if problems.mapping(path, value, required=("x", "y"), optional=optional) is None:
        return None
    x = problems.number(f"{path}.x", value["x"]) if "x" in value else None
    y = problems.number(f"{path}.y", value["y"]) if "y" in value else None
    t = problems.number(f"{path}.theta", value.get("theta", 0.0))
    if x is None or y is None or t is None:
        return None
    return Pose(x, y, wrap_angle(t))


def _points(problems: Problems, path: str, value: object, limit: int) -> list | None:
    items = problems.sequence(path, value, limit=limit)
    if items is None:
        return None
    points = [problems.point(f"{path}[{i}]", p) for i, p in enumerate(items)]
    return None if any(p is None for p in points) else points


def _gates(problems: Problems, value: object) -> list[GateSpec] | None:
    items = problems.sequence("gates", value, limit=MAX_GATES)
    if items is None:
        return None
    gates, names = [], {}
    for i, item in enumerate(items):
        path = f"gates[{i}]"
        if (
            problems.mapping(
                path, item, required=("name", "left", "right"), optional=("post_radius",)
            )
            is None
        ):
            continue
        name = problems.text(f"{path}.name", item["name"]) if "name" in item else None
        left = problems.point(f"{path}.left", item["left"]) if "left" in item else None
        right = problems.point(f"{path}.right", item["right"]) if "right" in item else None
        radius = problems.number(
            f"{path}.post_radius", item.get("post_radius", DEFAULT_POST_RADIUS), minimum=0.0
        )
        if name is not None:
            if name in names:
                problems.add(
                    f"{path}.name", f"duplicate gate name {name!r} (also gates[{names[name]}])"
                )
            names.setdefault(name, i)
        if None in (name, left, right, radius):
            continue
        if left == right:
            problems.add(f"{path}.right", "the two posts coincide")
            continue
        gates.append(GateSpec(name=name, left=left, right=right, post_radius=radius))
    return gates


def parse_obstacles(value: object, where: str = "obstacles") -> tuple:
    """Obstacles as the scenario schema writes them (``[{"circle": ...}, {"polygon": ...}]``),
    validated; BalanceBotError naming the field at fault."""
    problems = Problems()
    obstacles = _obstacles(problems, value, where)
    if problems.items:
        raise BalanceBotError(_ordered(problems.items))
    return tuple(obstacles or ())


def _obstacles(problems: Problems, value: object, where: str = "obstacles") -> list | None:
    items = problems.sequence(where, value, limit=MAX_OBSTACLES)
    if items is None:
        return None
    obstacles = []
    for i, item in enumerate(items):
        path = f"{where}[{i}]"
        if problems.mapping(path, item, optional=("circle", "polygon")) is None:
            continue
        kinds = [k for k in ("circle", "polygon") if k in item]
        if len(kinds) != 1:
            if len(item) == len(kinds):
                problems.add(path, "an obstacle is exactly one of 'circle' or 'polygon'")
            continue
        obstacle = (
            _circle(problems, f"{path}.circle", item["circle"])
            if "circle" in item
            else _polygon(problems, f"{path}.polygon", item["polygon"])
        )
        if obstacle is not None:
            obstacles.append(obstacle)
    return obstacles


def _circle(problems: Problems, path: str, value: object) -> CircleObstacle | None:
    if problems.mapping(path, value, required=("center", "radius")) is None:
        return None
    center = problems.point(f"{path}.center", value["center"]) if "center" in value else None
    radius = (
        problems.number(f"{path}.radius", value["radius"], minimum=0.0, strictly=True)
        if "radius" in value
        else None
    )
    return None if center is None or radius is None else CircleObstacle(center, radius)


def _polygon(problems: Problems, path: str, value: object) -> PolygonObstacle | None:
    points = _points(problems, path, value, MAX_POLYGON_VERTICES)
    if points is None:
        return None
    if len(points) < 3:
        problems.add(path, f"a polygon needs at least 3 vertices, got {len(points)}")
        return None
    return PolygonObstacle(tuple(points))
