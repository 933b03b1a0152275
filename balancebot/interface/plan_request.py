"""The planning service's wire format (docs/interface.md, "Zenoh"), pure: bytes in, validated data
out.

A request is checked in two steps. :func:`decode_request` runs in the service's main process on
every query: it bounds the payload (size, nesting, numbers) and checks the envelope's fields, so
a malformed query is answered at once without touching a worker. :meth:`PlanRequest.scenario_value`
loads or validates the scenario, work whose cost grows with the scenario; the service does it in
a worker (``planner_service/service/intake.py``, which also shares the budget among the legs).

``time_limit_s`` on the wire is the budget of the whole request: the reply comes within it plus
a small margin.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface import replan_request, strict_json
from balancebot.interface.plan import (
    BATTERY_V_RANGE,
    MAX_CLEARANCE_M,
    OBJECTIVES,
    PLANNER_IDS,
    PlanOptions,
)
from balancebot.scenario import catalog
from balancebot.scenario.model import Scenario

WIRE_VERSION = 1
MAX_PAYLOAD_BYTES = 1 << 20
"""Largest request payload, in bytes; larger ones get LIMIT_EXCEEDED."""
MAX_TIME_LIMIT_S = 30.0
"""Largest ``time_limit_s`` a request may ask for, in seconds."""
DEFAULT_TIME_LIMIT_S = 1.0
MAX_DEPTH = 16
"""Deepest nesting of JSON arrays and objects; a scenario needs 6 levels."""
MAX_SEED = 2**32 - 1

REQUEST_KEYS = (
    "version",
    "scenario",
    "scenario_name",
    "planner",
    "time_limit_s",
    "seed",
    "objective",
    "options",
    "state",
    "progress",
    "obstacles",
    "gates",
)
OPTION_KEYS = ("resolution_m", "clearance_m", "objective", "battery_v")


@dataclass(frozen=True)
class PlanRequest:
    """A plan request whose envelope is valid; the scenario is checked by :meth:`resolve`.

    time_limit_s: the budget of the whole request, in seconds, in (0, MAX_TIME_LIMIT_S].
    resolution_m: grid cell size in metres (``astar``).
    scenario_name: a shipped scenario's name, or None when ``scenario`` is given.
    scenario: a scenario mapping (docs/interface.md, "Scenario files"), or None when
    ``scenario_name`` is given.
    """

    planner: str = "astar"
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    seed: int = 0
    resolution_m: float = PlanOptions.resolution_m
    clearance_m: float = PlanOptions.clearance_m
    objective: str = PlanOptions.objective
    battery_v: float | None = None
    scenario_name: str | None = None
    scenario: dict | None = field(default=None, hash=False)
    state: tuple[float, float, float, float, float] | None = None
    """A replan's robot state (x, y, theta, v, omega), or None for a plan from the start."""
    progress: tuple[int, int] = (0, 1)
    """A replan's (next gate index, lap)."""
    obstacles: list | None = field(default=None, hash=False)
    """A replan's extra obstacles, as the scenario schema writes them (checked by resolve)."""
    moved_gates: tuple = ()
    """A replan's gates moved since the scenario was written: ``(name, left, right)``."""
    arena: object = field(default=None, hash=False, compare=False)
    """The service's :class:`~balancebot.scenario.arena_update.ArenaState` of this scenario
    (obstacles put down, gates moved), applied by the service's intake; None: as it is."""

    @property
    def replan(self) -> bool:
        """The request asks for the rest of the mission from a robot state."""
        return self.state is not None

    def replan_args(self) -> dict:
        """``plan_from_state``'s keyword arguments: state, progress and extra obstacles."""
        return replan_request.replan_args(self)

    def scenario_value(self) -> Scenario:
        """The validated scenario: the shipped one by name, or the mapping's; BalanceBotError."""
        from balancebot.scenario.loader import parse_scenario

        if self.scenario_name is not None:
            return _shipped(self.scenario_name, _mtime(self.scenario_name))
        return parse_scenario(self.scenario, source="request", default_name="request")


def decode_request(payload: bytes | None) -> PlanRequest:
    """Check a request payload's size, JSON and envelope fields; raises BalanceBotError."""
    data = _loads(payload, "plan request")
    if not isinstance(data, dict):
        raise _invalid(f"a plan request must be a JSON object, got {_kind(data)}")
    version = data.get("version")
    if version != WIRE_VERSION or isinstance(version, bool):
        raise _invalid(f"version must be {WIRE_VERSION}, got {_shown(version)}", "version")
    problems = [
        Problem(
            ErrorCode.INVALID_REQUEST,
            f"unknown key {key!r} (allowed: {', '.join(REQUEST_KEYS)})",
            str(key),
        )
        for key in data
        if key not in REQUEST_KEYS
    ]
    fields: dict[str, Any] = {}
    for reader in _READERS:
        try:
            fields.update(reader(data))
        except BalanceBotError as exc:
            problems += exc.problems
    if problems:
        raise BalanceBotError(problems)
    return PlanRequest(**fields)


def build_request(
    scenario: str | dict,
    *,
    planner: str = "astar",
    time_limit_s: float = DEFAULT_TIME_LIMIT_S,
    seed: int = 0,
    resolution_m: float | None = None,
    clearance_m: float | None = None,
    objective: str | None = None,
    battery_v: float | None = None,
    state: dict | None = None,
    progress: dict | None = None,
    obstacles: list | None = None,
) -> dict:
    """A request object: ``scenario`` is a shipped scenario's name or a scenario mapping;
    ``objective`` (``length`` or ``time``) is sent only when given (the service's default is
    ``length``); ``state``, ``progress`` and ``obstacles`` make it a replan."""
    request: dict[str, Any] = {
        "version": WIRE_VERSION,
        "planner": planner,
        "time_limit_s": time_limit_s,
        "seed": seed,
    }
    if objective is not None:
        request["objective"] = objective
    if isinstance(scenario, str):
        request["scenario_name"] = scenario
    else:
        request["scenario"] = scenario
    options = {"resolution_m": resolution_m, "clearance_m": clearance_m, "battery_v": battery_v}
    request["options"] = {k: v for k, v in options.items() if v is not None}
    for key, value in (("state", state), ("progress", progress), ("obstacles", obstacles)):
        if value is not None:
            request[key] = value
    return request


def _read_scenario(data: dict) -> dict:
    has_mapping, has_name = "scenario" in data, "scenario_name" in data
    if has_mapping == has_name:
        raise _invalid(
            "give exactly one of scenario (a mapping) and scenario_name (a shipped "
            "scenario's name)",
            "scenario",
        )
    if has_mapping:
        if not isinstance(data["scenario"], dict):
            raise _invalid(f"scenario must be an object, got {_kind(data['scenario'])}", "scenario")
        return {"scenario": data["scenario"]}
    name = data["scenario_name"]
    if not isinstance(name, str):
        raise _invalid(f"scenario_name must be a string, got {_kind(name)}", "scenario_name")
    if name not in catalog.names():
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO,
            f"unknown scenario {_shown(name)}; shipped scenarios: {', '.join(catalog.names())}",
            "scenario_name",
        )
    return {"scenario_name": name}


def _read_planner(data: dict) -> dict:
    planner = data.get("planner", "astar")
    if not isinstance(planner, str):
        raise _invalid(f"planner must be a string, got {_kind(planner)}", "planner")
    if planner not in PLANNER_IDS:
        raise BalanceBotError.of(
            ErrorCode.UNKNOWN_PLANNER,
            f"unknown planner {_shown(planner)}; choose one of {', '.join(PLANNER_IDS)}",
            "planner",
        )
    return {"planner": planner}


def _read_time_limit(data: dict) -> dict:
    value = data.get("time_limit_s", DEFAULT_TIME_LIMIT_S)
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    if numeric and value > MAX_TIME_LIMIT_S:  # also integers too large for a float
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"time_limit_s is {_shown(value)} s; at most {MAX_TIME_LIMIT_S:g} s are allowed",
            "time_limit_s",
        )
    if not _is_number(value) or value <= 0:
        raise _invalid(
            f"time_limit_s must be a positive number of seconds, got {_shown(value)}",
            "time_limit_s",
        )
    return {"time_limit_s": float(value)}


def _read_seed(data: dict) -> dict:
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise _invalid(f"seed must be an integer in [0, {MAX_SEED}], got {_shown(seed)}", "seed")
    return {"seed": seed}


def _read_options(data: dict) -> dict:
    options = data.get("options", {})
    if not isinstance(options, dict):
        raise _invalid(f"options must be an object, got {_kind(options)}", "options")
    problems = [
        Problem(
            ErrorCode.INVALID_REQUEST,
            f"unknown option {key!r} (allowed: {', '.join(OPTION_KEYS)})",
            f"options.{key}",
        )
        for key in options
        if key not in OPTION_KEYS
    ]
    if problems:
        raise BalanceBotError(problems)
    read = {}
    if "resolution_m" in options:
        value = options["resolution_m"]
        if not _is_number(value) or value <= 0:
            raise _invalid(
                f"resolution_m must be a positive number of metres, got {_shown(value)}",
                "options.resolution_m",
            )
        read["resolution_m"] = float(value)
    if "clearance_m" in options:
        value = options["clearance_m"]
        if not _is_number(value) or not 0 <= value <= MAX_CLEARANCE_M:
            raise _invalid(
                f"clearance_m must be between 0 and {MAX_CLEARANCE_M:g} metres, "
                f"got {_shown(value)}",
                "options.clearance_m",
            )
        read["clearance_m"] = float(value)
    if "battery_v" in options:
        value, (lo, hi) = options["battery_v"], BATTERY_V_RANGE
        if not _is_number(value) or not lo <= value <= hi:
            raise _invalid(
                f"battery_v must be between {lo:g} and {hi:g} volts, got {_shown(value)}",
                "options.battery_v",
            )
        read["battery_v"] = float(value)
    return read


def _read_objective(data: dict) -> dict:
    """``objective`` at the top (the interface's place) or in ``options``; both must agree."""
    found = {}
    for where, holder in (("objective", data), ("options.objective", data.get("options"))):
        if isinstance(holder, dict) and "objective" in holder:
            value = holder["objective"]
            if value not in OBJECTIVES:
                raise _invalid(
                    f"{where} must be one of {', '.join(OBJECTIVES)}, got {_shown(value)}", where
                )
            found[where] = value
    if len(set(found.values())) > 1:
        raise _invalid("objective and options.objective disagree", "objective")
    return {"objective": next(iter(found.values()))} if found else {}


_READERS = (
    _read_scenario,
    _read_planner,
    _read_time_limit,
    _read_seed,
    _read_options,
    _read_objective,
    replan_request.read_state,
)


@lru_cache(maxsize=64)
def _shipped(name: str, mtime_ns: int) -> Scenario:
    """A shipped scenario, parsed once per version of its file (``mtime_ns`` keys the cache)."""
    from balancebot.scenario.loader import load_scenario_file

    return load_scenario_file(catalog.scenario_dir() / f"{name}.yaml", default_name=name)


def _mtime(name: str) -> int:
    try:
        return os.stat(catalog.scenario_dir() / f"{name}.yaml").st_mtime_ns
    except OSError:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO, f"unknown scenario {_shown(name)}", "scenario_name"
        ) from None


def _loads(payload: bytes | None, what: str) -> object:
    return strict_json.loads(payload, what=what, max_bytes=MAX_PAYLOAD_BYTES, max_depth=MAX_DEPTH)


def _is_number(value: object) -> bool:
    """A JSON number that is a finite float (an integer too large for one is not)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _kind(value: object) -> str:
    return {
        dict: "an object",
        list: "an array",
        str: "a string",
        bool: "a boolean",
        type(None): "null",
    }.get(type(value), "a number")


def _shown(value: object) -> str:
    text = json.dumps(value) if not isinstance(value, dict | list) else _kind(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _invalid(message: str, field_path: str | None = None) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message, field_path)


def _dump(obj: dict) -> bytes:
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode("utf-8")
