"""A world file: how the simulated robot and its world differ from the nominal model.

``--world FILE`` (docs/interface.md, "World files") is a YAML mapping read once, at the edge,
into a frozen :class:`World`; every problem is reported at once with its code
(``INVALID_WORLD``, ``LIMIT_EXCEEDED``) and field path, as scenarios are (``loader.py``):
unknown keys, wrong types, NaN or infinite numbers and values out of their range are refused.

- ``robot:`` deviations from the nominal robot (``controller/params.py``): scale factors on the
  body mass, centre-of-mass height, inertias, each motor's R and K and the gearbox friction;
  the wheel-diameter mismatch, floor slip, IMU gyro biases and mounting offset, sensor latency.
- ``battery:`` a LiPo whose voltage sags with the current and over the run
  (``controller/sim/battery.py``).
- ``events:`` at a time or at a gate pass: a push, an obstacle that appears (where it is said,
  or on the path ahead of the robot), a gate that moves (a named one, or the next), a
  motion-capture dropout.

Pure data: ``controller/sim/world.py`` applies a world to the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.fields import Problems, describe
from balancebot.scenario.loader import MAX_FILE_BYTES, _circle, _polygon, parse_yaml
from balancebot.scenario.model import CircleObstacle, PolygonObstacle, Scenario

MAX_EVENTS = 100
SCALE_RANGE = (0.5, 2.0)
"""Every ``*_scale`` factor, dimensionless (a robot half or twice as heavy is another robot)."""

TOP_KEYS = ("version", "name", "description", "robot", "battery", "events")
EVENT_KINDS = ("push", "obstacle", "obstacle_ahead", "gate_moves", "mocap_dropout")
NEXT_GATE = "next"
"""``gate_moves.gate`` naming the gate the robot drives toward when the event comes."""


@dataclass(frozen=True)
class MotorDeviation:
    """Factors on one motor's armature resistance R and torque constant K (1 = nominal)."""

    resistance_scale: float = 1.0
    torque_constant_scale: float = 1.0


@dataclass(frozen=True)
class RobotDeviation:
    """How the simulated robot differs from the nominal model (units per field: docs)."""

    body_mass_scale: float = 1.0
    com_height_scale: float = 1.0
    pitch_inertia_scale: float = 1.0
    roll_inertia_scale: float = 1.0
    yaw_inertia_scale: float = 1.0
    left_motor: MotorDeviation = field(default_factory=MotorDeviation)
    right_motor: MotorDeviation = field(default_factory=MotorDeviation)
    gearbox_friction_scale: float = 1.0
    wheel_diameter_mismatch: float | None = None
    """D_right / D_left - 1; None keeps the task robot's (0.5 %)."""
    turn_slip: float | None = None
    """Fraction the wheels over-rotate in turns; None keeps the task robot's (1 %)."""
    slip_noise: float | None = None
    """Random wheel slip, rad/sqrt(m); None keeps the task robot's (0)."""
    gyro_bias_pitch: float = 0.0
    """rad/s."""
    gyro_bias_yaw: float = 0.0
    """rad/s."""
    imu_mount_offset: float | None = None
    """rad; None keeps the nominal 0.03 rad."""
    sensor_latency_s: float = 0.0


@dataclass(frozen=True)
class BatterySpec:
    """The battery; a None field keeps ``controller/params.py``'s BatteryParams default."""

    initial_voltage: float
    """Open-circuit voltage at the start, V."""
    internal_resistance: float | None = None
    """Ω."""
    capacity_ah: float | None = None
    """A·h."""


@dataclass(frozen=True)
class Push:
    impulse_ns: float
    """Horizontal impulse, N·s."""
    height_m: float
    """Above the axle, m."""
    direction_rad: float = 0.0
    """Relative to the heading, rad (0 = forward)."""


@dataclass(frozen=True)
class ObstacleAppears:
    obstacle: CircleObstacle | PolygonObstacle


@dataclass(frozen=True)
class ObstacleAhead:
    """A round obstacle put down on the path the robot is driving, ``distance_m`` along it
    from where the robot truly is (a person putting a box in its way, whatever the course)."""

    distance_m: float
    """Along the path ahead, m."""
    radius: float
    """m."""


@dataclass(frozen=True)
class GateMoves:
    gate: str
    """A gate's name, or :data:`NEXT_GATE`: the one the robot drives toward then."""
    offset: tuple[float, float]
    """Both posts move by this, m (world frame)."""


@dataclass(frozen=True)
class MocapDropout:
    duration_s: float


@dataclass(frozen=True)
class Event:
    """One event: ``what`` happens at ``time_s`` (s from the mission's start), when the robot
    passes ``gate`` on lap ``lap``, or once it has passed ``passed`` gates."""

    what: Push | ObstacleAppears | ObstacleAhead | GateMoves | MocapDropout
    time_s: float | None = None
    gate: str | None = None
    lap: int = 1
    passed: int | None = None
    """When the true path has passed this many gates of the mission (any scenario's)."""
    after_s: float = 0.0
    """Seconds after ``gate`` or ``passed`` is met (somewhere between two gates)."""

    @property
    def kind(self) -> str:
        return {
            Push: "push",
            ObstacleAppears: "obstacle",
            ObstacleAhead: "obstacle_ahead",
            GateMoves: "gate_moves",
            MocapDropout: "mocap_dropout",
        }[type(self.what)]


@dataclass(frozen=True)
class World:
    name: str = "nominal"
    description: str = ""
    robot: RobotDeviation = field(default_factory=RobotDeviation)
    battery: BatterySpec | None = None
    events: tuple[Event, ...] = ()

    def check_scenario(self, scenario: Scenario) -> None:
        """Refuse events that name a gate ``scenario`` does not have (INVALID_WORLD)."""
        gates = {g.name for g in scenario.gates}
        problems = _WorldProblems()
        for i, event in enumerate(self.events):
            if event.gate is not None and event.gate not in gates:
                problems.add(f"events[{i}].at.gate", _no_gate(event.gate, scenario))
            moves = isinstance(event.what, GateMoves) and event.what.gate != NEXT_GATE
            if moves and event.what.gate not in gates:
                problems.add(f"events[{i}].gate_moves.gate", _no_gate(event.what.gate, scenario))
        if problems.items:
            raise BalanceBotError(problems.items)


def _no_gate(name: str, scenario: Scenario) -> str:
    known = ", ".join(g.name for g in scenario.gates) or "none"
    return f"scenario {scenario.name!r} has no gate {name!r} (gates: {known})"


class _WorldProblems(Problems):
    """Problems of a world file: INVALID_WORLD unless said otherwise."""

    def add(self, field_path, message, code=ErrorCode.INVALID_WORLD) -> None:
        super().add(field_path, message, code)

    def ranged(self, path: str, value: object, lo: float, hi: float) -> float | None:
        """A finite number in [lo, hi]."""
        number = self.number(path, value)
        if number is not None and not lo <= number <= hi:
            self.add(path, f"must be in [{lo:g}, {hi:g}], got {number:g}")
            return None
        return number


# Each field of robot: (range, default). Ranges: docs/interface.md "World files".
ROBOT_FIELDS: dict[str, tuple[tuple[float, float], float | None]] = {
    "body_mass_scale": (SCALE_RANGE, 1.0),
    "com_height_scale": (SCALE_RANGE, 1.0),
    "pitch_inertia_scale": (SCALE_RANGE, 1.0),
    "roll_inertia_scale": (SCALE_RANGE, 1.0),
    "yaw_inertia_scale": (SCALE_RANGE, 1.0),
    "gearbox_friction_scale": ((0.0, 5.0), 1.0),
    "wheel_diameter_mismatch": ((-0.1, 0.1), None),
    "turn_slip": ((0.0, 0.2), None),
    "slip_noise": ((0.0, 0.1), None),
    "gyro_bias_pitch": ((-0.1, 0.1), 0.0),
    "gyro_bias_yaw": ((-0.1, 0.1), 0.0),
    "imu_mount_offset": ((-0.2, 0.2), None),
    "sensor_latency_s": ((0.0, 0.05), 0.0),
}
MOTOR_FIELDS = ("resistance_scale", "torque_constant_scale")
BATTERY_FIELDS: dict[str, tuple[float, float]] = {
    "initial_voltage": (9.0, 12.6),
    "internal_resistance": (0.0, 2.0),
    "capacity_ah": (0.05, 20.0),
}
PUSH_FIELDS: dict[str, tuple[float, float]] = {
    "impulse_ns": (0.0, 5.0),
    "height_m": (0.0, 0.5),
    "direction_rad": (-2.0 * math.pi, 2.0 * math.pi),
}
AHEAD_FIELDS: dict[str, tuple[float, float]] = {"distance_m": (0.1, 5.0), "radius": (0.01, 0.5)}
MAX_EVENT_TIME_S = 3600.0
MAX_GATE_OFFSET_M = 2.0
MAX_DROPOUT_S = 600.0


def world_dir() -> Path:
    """The folder of shipped worlds, in the repository or the installed package alike."""
    return Path(str(resources.files("balancebot.worlds")))


def world_names() -> list[str]:
    return sorted(p.stem for p in world_dir().glob("*.yaml"))


def load_world(ref: str | Path) -> World:
    """A world file by path, or a shipped world by name (``balancebot/worlds/``)."""
    text = str(ref)
    path = Path(text).expanduser()
    if not (path.suffix in (".yaml", ".yml") or path.is_file() or "/" in text):
        path = world_dir() / f"{text}.yaml"
        if not path.is_file():
            known = ", ".join(world_names())
            raise BalanceBotError.of(
                ErrorCode.INVALID_WORLD,
                f"unknown world {text!r}: not a file, nor a shipped world ({known})",
                "world",
            )
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise BalanceBotError.of(
                ErrorCode.LIMIT_EXCEEDED, f"{path} is over {MAX_FILE_BYTES} bytes", "world"
            )
        body = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_WORLD, f"cannot read world {text!r}: {exc}", "world"
        ) from None
    return parse_world(_yaml(body, str(path)), default_name=path.stem)


def _yaml(text: str, source: str) -> object:
    try:
        return parse_yaml(text, source=source)
    except BalanceBotError as exc:  # the YAML layer speaks of scenarios; this is a world
        problems = [
            replace(p, code=ErrorCode.INVALID_WORLD) if p.code is ErrorCode.INVALID_SCENARIO else p
            for p in exc.problems
        ]
        raise BalanceBotError(problems) from None


def parse_world(data: object, *, default_name: str = "world") -> World:
    """Validate a mapping of the world schema into a :class:`World` (or BalanceBotError)."""
    problems = _WorldProblems()
    if not isinstance(data, dict):
        problems.add(None, f"a world must be a mapping of keys to values, got {describe(data)}")
        raise BalanceBotError(problems.items)
    problems.mapping("", data, optional=TOP_KEYS)
    version = data.get("version", 1)
    if version != 1 or isinstance(version, bool):
        problems.add("version", f"only version 1 is supported, got {describe(version)}")
    name = problems.text("name", data.get("name", default_name)) or default_name
    description = problems.text("description", data.get("description", ""), max_length=2000)
    robot = _robot(problems, data.get("robot", {}))
    battery = _battery(problems, data["battery"]) if "battery" in data else None
    events = _events(problems, data.get("events", []))
    if problems.items:
        raise BalanceBotError(problems.items)
    return World(name, description or "", robot, battery, tuple(events))


def _robot(problems: _WorldProblems, value: object) -> RobotDeviation:
    keys = (*ROBOT_FIELDS, "left_motor", "right_motor")
    if problems.mapping("robot", value, optional=keys) is None:
        return RobotDeviation()
    read: dict = {}
    for key, ((lo, hi), default) in ROBOT_FIELDS.items():
        read[key] = problems.ranged(f"robot.{key}", value[key], lo, hi) if key in value else default
    for side in ("left_motor", "right_motor"):
        motor = value.get(side, {})
        if problems.mapping(f"robot.{side}", motor, optional=MOTOR_FIELDS) is None:
            continue
        scales = {
            k: problems.ranged(f"robot.{side}.{k}", motor[k], *SCALE_RANGE)
            for k in MOTOR_FIELDS
            if k in motor
        }
        read[side] = MotorDeviation(**{k: v for k, v in scales.items() if v is not None})
    return RobotDeviation(**{k: v for k, v in read.items() if v is not None or k in _NULLABLE})


_NULLABLE = {k for k, (_, default) in ROBOT_FIELDS.items() if default is None}


def _battery(problems: _WorldProblems, value: object) -> BatterySpec | None:
    keys = tuple(BATTERY_FIELDS)
    if problems.mapping("battery", value, required=("initial_voltage",), optional=keys) is None:
        return None
    read = {
        k: problems.ranged(f"battery.{k}", value[k], lo, hi)
        for k, (lo, hi) in BATTERY_FIELDS.items()
        if k in value
    }
    if read.get("initial_voltage") is None:
        return None
    return BatterySpec(**read)


def _events(problems: _WorldProblems, value: object) -> list[Event]:
    items = problems.sequence("events", value, limit=MAX_EVENTS)
    if items is None:
        return []
    events = []
    for i, item in enumerate(items):
        path = f"events[{i}]"
        if problems.mapping(path, item, required=("at",), optional=("at", *EVENT_KINDS)) is None:
            continue
        kinds = [k for k in EVENT_KINDS if k in item]
        if len(kinds) != 1:
            problems.add(path, f"an event is exactly one of {', '.join(EVENT_KINDS)}")
            continue
        at = _at(problems, f"{path}.at", item.get("at"))
        what = _WHAT[kinds[0]](problems, f"{path}.{kinds[0]}", item[kinds[0]])
        if at is not None and what is not None:
            events.append(Event(what, *at))
    return events


def _at(problems: _WorldProblems, path: str, value: object) -> tuple | None:
    keys = ("time_s", "gate", "lap", "passed", "after_s")
    if problems.mapping(path, value, optional=keys) is None:
        return None
    if sum(k in value for k in ("time_s", "gate", "passed")) != 1:
        problems.add(path, "give exactly one of time_s, gate and passed")
        return None
    if "lap" in value and "gate" not in value:
        problems.add(f"{path}.lap", "lap goes with gate, not with time_s or passed")
        return None
    after = 0.0
    if "after_s" in value:
        if "time_s" in value:
            problems.add(f"{path}.after_s", "after_s goes with gate or passed, not with time_s")
            return None
        after = problems.ranged(f"{path}.after_s", value["after_s"], 0.0, MAX_EVENT_TIME_S)
        if after is None:
            return None
    if "time_s" in value:
        t = problems.ranged(f"{path}.time_s", value["time_s"], 0.0, MAX_EVENT_TIME_S)
        return None if t is None else (t, None, 1)
    if "passed" in value:
        passed = problems.integer(f"{path}.passed", value["passed"], minimum=1)
        return None if passed is None else (None, None, 1, passed, after)
    gate = problems.text(f"{path}.gate", value["gate"])
    lap = problems.integer(f"{path}.lap", value.get("lap", 1), minimum=1)
    return None if gate is None or lap is None else (None, gate, lap, None, after)


def _push(problems: _WorldProblems, path: str, value: object) -> Push | None:
    required = ("impulse_ns", "height_m")
    if problems.mapping(path, value, required=required, optional=tuple(PUSH_FIELDS)) is None:
        return None
    read = {
        k: problems.ranged(f"{path}.{k}", value[k], lo, hi)
        for k, (lo, hi) in PUSH_FIELDS.items()
        if k in value
    }
    if any(v is None for v in read.values()) or len(read) < 2 or "height_m" not in read:
        return None
    return Push(**read)


def _obstacle(problems: _WorldProblems, path: str, value: object) -> ObstacleAppears | None:
    if problems.mapping(path, value, optional=("circle", "polygon")) is None:
        return None
    if len(value) != 1:
        problems.add(path, "an obstacle is exactly one of 'circle' or 'polygon'")
        return None
    if "circle" in value:
        shape = _circle(problems, f"{path}.circle", value["circle"])
    else:
        shape = _polygon(problems, f"{path}.polygon", value["polygon"])
    return None if shape is None else ObstacleAppears(shape)


def _obstacle_ahead(problems: _WorldProblems, path: str, value: object) -> ObstacleAhead | None:
    keys = tuple(AHEAD_FIELDS)
    if problems.mapping(path, value, required=keys) is None or not set(keys) <= set(value):
        return None
    read = {k: problems.ranged(f"{path}.{k}", value[k], *AHEAD_FIELDS[k]) for k in keys}
    return None if None in read.values() else ObstacleAhead(**read)


def _gate_moves(problems: _WorldProblems, path: str, value: object) -> GateMoves | None:
    if problems.mapping(path, value, required=("gate", "offset")) is None:
        return None
    gate = problems.text(f"{path}.gate", value["gate"]) if "gate" in value else None
    offset = problems.point(f"{path}.offset", value["offset"]) if "offset" in value else None
    if offset is not None and math.hypot(*offset) > MAX_GATE_OFFSET_M:
        problems.add(f"{path}.offset", f"moves the gate more than {MAX_GATE_OFFSET_M:g} m")
        return None
    return None if gate is None or offset is None else GateMoves(gate, offset)


def _dropout(problems: _WorldProblems, path: str, value: object) -> MocapDropout | None:
    if problems.mapping(path, value, required=("duration_s",)) is None or "duration_s" not in value:
        return None
    duration = problems.ranged(f"{path}.duration_s", value["duration_s"], 0.0, MAX_DROPOUT_S)
    if duration is not None and duration <= 0.0:
        problems.add(f"{path}.duration_s", "must be greater than 0")
        return None
    return None if duration is None else MocapDropout(duration)


_WHAT = {
    "push": _push,
    "obstacle": _obstacle,
    "obstacle_ahead": _obstacle_ahead,
    "gate_moves": _gate_moves,
    "mocap_dropout": _dropout,
}
