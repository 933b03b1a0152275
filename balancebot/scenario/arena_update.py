"""World changes: obstacles put down or taken away, gates moved (docs/interface.md, "Arena
updates", key ``NS/arena/update``). Pure: bytes in, validated data out, and the world they make.

An update is one JSON object::

    {"version": 1, "scenario": "task4-gates-3laps", "seq": 3,
     "add": [{"id": "box1", "circle": {"center": [0.5, 0.2], "radius": 0.1}}],
     "remove": ["box0"],
     "gates": [{"name": "g2", "left": [-0.61, 0.85], "right": [0.02, 0.82]}]}

A process that starts after some updates gets the arena as it is on ``NS/arena/state``: each
process that follows the updates (the planning service, a controller) answers a query there with
one reply per scenario it heard of, the whole arena as one update object (:meth:`ArenaState.
snapshot`: every obstacle down, every gate moved, the last ``seq``); read with
:func:`decode_state`, it replaces what the asker held if its ``seq`` is newer.

Updates accumulate in an :class:`ArenaState`: ``add`` puts obstacles down under their ids (an id
seen again replaces its obstacle), ``remove`` takes them away (an unknown id is no error: it is
gone), ``gates`` moves gates of the scenario to new posts (their radius kept). ``seq`` orders
them: an update whose ``seq`` is not above the last one applied is old and is ignored.
``scenario`` names the scenario whose arena it changes: plans and missions of other scenarios
are not touched (:class:`Arenas` keeps one state per scenario name).
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field, replace

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.model import Obstacle, Scenario

VERSION = 1
KEYS = ("version", "scenario", "seq", "add", "remove", "gates")
GATE_KEYS = ("name", "left", "right")
MAX_BYTES = 1 << 16
MAX_ITEMS = 100
"""Most obstacles added, ids removed or gates moved by one update."""
MAX_ID = 64


@dataclass(frozen=True)
class ArenaUpdate:
    """One validated update: ``seq``, obstacles added by id, ids removed, gates moved as
    ``(name, left, right)`` (m)."""

    scenario: str
    seq: int
    add: tuple[tuple[str, Obstacle], ...] = ()
    remove: tuple[str, ...] = ()
    gates: tuple[tuple[str, tuple[float, float], tuple[float, float]], ...] = ()
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    whole: bool = False
    """A snapshot (``NS/arena/state``): the whole arena, which replaces what was held."""

    def to_json(self) -> dict:
        return self.raw


def decode_update(payload: bytes | None) -> ArenaUpdate:
    """Check an update's payload; BalanceBotError (INVALID_REQUEST) naming the field at fault."""
    if payload is None or len(payload) > MAX_BYTES:
        raise _invalid(f"an arena update must be 1 to {MAX_BYTES} bytes of JSON", None)
    try:
        data = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise _invalid(f"an arena update must be UTF-8 JSON: {exc}", None) from None
    if not isinstance(data, dict):
        raise _invalid("an arena update must be a JSON object", None)
    for key in data:
        if key not in KEYS:
            raise _invalid(f"unknown key {key!r} (allowed: {', '.join(KEYS)})", str(key))
    if data.get("version") != VERSION or isinstance(data.get("version"), bool):
        raise _invalid(f"version must be {VERSION}", "version")
    seq = data.get("seq")
    if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
        raise _invalid("seq must be an integer >= 0", "seq")
    scenario = _id(data.get("scenario"), "scenario")
    return ArenaUpdate(
        scenario,
        seq,
        _added(data.get("add", [])),
        _removed(data.get("remove", [])),
        _gates(data.get("gates", [])),
        data,
    )


def decode_state(payload: bytes | None) -> ArenaUpdate:
    """A snapshot of ``NS/arena/state`` (an update object that is the whole arena), checked as
    an update is; applied, it replaces what the state held."""
    return replace(decode_update(payload), whole=True)


def encode_update(update: dict) -> bytes:
    """An update object as its payload (checked: :func:`decode_update` accepts it)."""
    payload = json.dumps(update, allow_nan=False, separators=(",", ":")).encode("utf-8")
    decode_update(payload)
    return payload


def arena_key(namespace: str) -> str:
    """The key expression of arena updates."""
    return f"{namespace}/arena/update"


def state_key(namespace: str) -> str:
    """The key expression where the arena as it is now is asked for (a queryable)."""
    return f"{namespace}/arena/state"


class ArenaState:
    """The updates heard so far: the obstacles down (by id, in the order put down) and the
    gates moved; ``seq`` is the last update's (-1 before any)."""

    def __init__(self) -> None:
        self.seq = -1
        self.obstacles: dict[str, Obstacle] = {}
        self.gates: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}
        self._shapes: dict[str, dict] = {}
        """Each obstacle as its update wrote it (for :meth:`snapshot`)."""

    def apply(self, update: ArenaUpdate) -> bool:
        """Apply ``update`` (a snapshot replaces everything); False (and nothing changes) if it
        is not newer than the last."""
        if update.seq <= self.seq:
            return False
        # New mappings, never changed once made: readers on other threads see one or the other.
        keep = not update.whole
        obstacles = dict(self.obstacles) if keep else {}
        gates = dict(self.gates) if keep else {}
        shapes = dict(self._shapes) if keep else {}
        for key in update.remove:
            obstacles.pop(key, None)
            shapes.pop(key, None)
        written = {item.get("id"): item for item in update.raw.get("add", [])}
        for key, obstacle in update.add:
            obstacles.pop(key, None)
            obstacles[key] = obstacle
            shapes.pop(key, None)
            shapes[key] = written.get(key) or _written(key, obstacle)
        for name, left, right in update.gates:
            gates[name] = (left, right)
        self._shapes = shapes
        self.obstacles, self.gates, self.seq = obstacles, gates, update.seq
        return True

    def snapshot(self, scenario: str) -> dict:
        """The whole arena of ``scenario`` as one update object (``NS/arena/state``)."""
        return {
            "version": VERSION,
            "scenario": scenario,
            "seq": self.seq,
            "add": list(self._shapes.values()),
            "gates": [
                {"name": name, "left": list(left), "right": list(right)}
                for name, (left, right) in self.gates.items()
            ],
        }

    def world(self, scenario: Scenario) -> Scenario:
        """``scenario`` with the obstacles down and the gates moved (a gate it does not have:
        INVALID_REQUEST naming it)."""
        names = {g.name for g in scenario.gates}
        for name in self.gates:
            if name not in names:
                raise _invalid(
                    f"the arena moved gate {name!r}, which {scenario.name} has not", "gates"
                )
        gates = tuple(
            replace(g, left=self.gates[g.name][0], right=self.gates[g.name][1])
            if g.name in self.gates
            else g
            for g in scenario.gates
        )
        extra = tuple(self.obstacles.values())
        return replace(scenario, gates=gates, obstacles=scenario.obstacles + extra)


def _written(key: str, obstacle: Obstacle) -> dict:
    """An obstacle as an update's ``add`` writes it."""
    from balancebot.scenario.model import CircleObstacle

    if isinstance(obstacle, CircleObstacle):
        return {"id": key, "circle": {"center": list(obstacle.center), "radius": obstacle.radius}}
    return {"id": key, "polygon": [list(v) for v in obstacle.vertices]}


def _added(value: object) -> tuple[tuple[str, Obstacle], ...]:
    from balancebot.scenario.loader import parse_obstacles

    items = _list(value, "add")
    keys, shapes = [], []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise _invalid("an added obstacle must be an object", f"add[{i}]")
        keys.append(_id(item.get("id"), f"add[{i}].id"))
        shapes.append({k: v for k, v in item.items() if k != "id"})
    return tuple(zip(keys, parse_obstacles(shapes, "add"), strict=True))


def _removed(value: object) -> tuple[str, ...]:
    return tuple(_id(v, f"remove[{i}]") for i, v in enumerate(_list(value, "remove")))


def parse_moved_gates(value: object):
    """Moved gates as an update (or a replan request) writes them: ``(name, left, right)``."""
    return _gates(value)


def _gates(value: object):
    out = []
    for i, item in enumerate(_list(value, "gates")):
        where = f"gates[{i}]"
        if not isinstance(item, dict):
            raise _invalid("a moved gate must be an object", where)
        for key in item:
            if key not in GATE_KEYS:
                raise _invalid(
                    f"unknown key {key!r} (allowed: {', '.join(GATE_KEYS)})", f"{where}.{key}"
                )
        name = _id(item.get("name"), f"{where}.name")
        left, right = (_point(item.get(k), f"{where}.{k}") for k in ("left", "right"))
        if left == right:
            raise _invalid("a gate's posts must differ", f"{where}.right")
        out.append((name, left, right))
    return tuple(out)


def _list(value: object, where: str) -> list:
    if not isinstance(value, list):
        raise _invalid(f"{where} must be an array", where)
    if len(value) > MAX_ITEMS:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED, f"{where} holds at most {MAX_ITEMS} items", where
        )
    return value


def _id(value: object, where: str) -> str:
    if not isinstance(value, str) or not 0 < len(value) <= MAX_ID:
        raise _invalid(f"must be a string of 1 to {MAX_ID} characters", where)
    return value


def _point(value: object, where: str) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok or not all(math.isfinite(v) for v in value):
        raise _invalid("must be [x, y], two finite numbers (m)", where)
    return (float(value[0]), float(value[1]))


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def _invalid(message: str, where: str | None) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message, where)


class Arenas:
    """One :class:`ArenaState` per scenario name: what a service or a controller heard."""

    def __init__(self) -> None:
        self._states: dict[str, ArenaState] = {}
        self._lock = threading.Lock()

    def apply(self, update: ArenaUpdate) -> bool:
        """Apply ``update`` to its scenario's state; False if it was old. Thread-safe (the
        updates and the snapshots asked for arrive on Zenoh's threads)."""
        with self._lock:
            return self._states.setdefault(update.scenario, ArenaState()).apply(update)

    def snapshots(self, scenario: str | None = None) -> list[dict]:
        """The whole arena of each scenario heard of (only ``scenario``'s if given)."""
        with self._lock:
            return [
                state.snapshot(name)
                for name, state in self._states.items()
                if scenario is None or name == scenario
            ]

    def get(self, name: str) -> ArenaState | None:
        """The state of scenario ``name`` (None: no update for it yet)."""
        return self._states.get(name)
