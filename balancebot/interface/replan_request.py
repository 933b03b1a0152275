"""A replan's fields of a plan request (docs/interface.md, "Plan request"): ``state``,
``progress`` and ``obstacles``, checked with the rest of the envelope by :mod:`.plan_request`. The
obstacles' own schema is checked in the worker (``PlanRequest.replan_args``)."""

from __future__ import annotations

from dataclasses import dataclass

from balancebot.errors import BalanceBotError, ErrorCode

STATE_KEYS = ("x", "y", "theta", "v", "omega")
"""A replan's robot state: x, y (m), theta (rad) required; v (m/s, >= 0) and omega (rad/s)
default 0."""
PROGRESS_KEYS = ("next_gate", "lap")


@dataclass(frozen=True)
class RobotState:
    """Where the robot is and how it moves: x, y in metres, theta in radians, v in m/s (along
    its heading, >= 0 for a replan at speed), omega in rad/s."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True)
class Progress:
    """How far the mission is: ``next_gate`` the index (from 0, in the scenario's order) of the
    next gate to pass, ``lap`` the lap it belongs to (from 1). ``next_gate`` equal to the number
    of gates means the lap's gates are all passed (the next lap's first gate, or the goal after
    the last lap)."""

    next_gate: int = 0
    lap: int = 1


def read_state(data: dict) -> dict:
    """``state``, ``progress`` and ``obstacles``: a replan's (docs/interface.md)."""
    from balancebot.interface.plan_request import _is_number as _finite
    from balancebot.interface.plan_request import _kind, _shown

    if "state" not in data:
        for key in ("progress", "obstacles", "gates"):
            if key in data:
                raise _invalid(f"{key} is for a plan from a state: send state too", key)
        return {}
    state = _fields(data["state"], "state", STATE_KEYS, required=("x", "y", "theta"))
    for key in STATE_KEYS:
        if key in state and not _finite(state[key]):
            raise _invalid(
                f"state.{key} must be a finite number, got {_shown(state[key])}", f"state.{key}"
            )
    if state.get("v", 0.0) < 0.0:
        raise _invalid("state.v must be >= 0 m/s (a replan drives forward)", "state.v")
    progress = _fields(data.get("progress", {}), "progress", PROGRESS_KEYS, required=())
    for key, least in (("next_gate", 0), ("lap", 1)):
        value = progress.get(key, least)
        if not isinstance(value, int) or isinstance(value, bool) or value < least:
            raise _invalid(
                f"progress.{key} must be an integer >= {least}, got {_shown(value)}",
                f"progress.{key}",
            )
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise _invalid(f"obstacles must be an array, got {_kind(obstacles)}", "obstacles")
    from balancebot.scenario.arena_update import parse_moved_gates

    return {
        "state": tuple(float(state.get(k, 0.0)) for k in STATE_KEYS),
        "progress": (progress.get("next_gate", 0), progress.get("lap", 1)),
        "obstacles": obstacles,
        "moved_gates": parse_moved_gates(data.get("gates", [])),
    }


def _fields(value: object, where: str, allowed: tuple, required: tuple) -> dict:
    from balancebot.interface.plan_request import _kind

    if not isinstance(value, dict):
        raise _invalid(f"{where} must be an object, got {_kind(value)}", where)
    for key in value:
        if key not in allowed:
            raise _invalid(f"unknown key {key!r} (allowed: {', '.join(allowed)})", f"{where}.{key}")
    for key in required:
        if key not in value:
            raise _invalid(f"{where}.{key} is required", f"{where}.{key}")
    return value


def _invalid(message: str, field_path: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message, field_path)


def replan_args(request) -> dict:
    """``plan_from_state``'s keyword arguments of a decoded request: state, progress and the
    extra obstacles (their schema checked here, naming ``obstacles[i]...``)."""
    from balancebot.scenario.loader import parse_obstacles

    return {
        "state": RobotState(*request.state),
        "progress": Progress(*request.progress),
        "obstacles": parse_obstacles(request.obstacles or [], "obstacles"),
    }


def scenario_name(request) -> str | None:
    """The name of a request's scenario (a mapping's ``name``), for its arena's updates."""
    if request.scenario_name is not None:
        return request.scenario_name
    name = (request.scenario or {}).get("name")
    return name if isinstance(name, str) else None
