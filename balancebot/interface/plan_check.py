"""The client's strict reading of the plan in a reply: the fields a controller drives by.

A plan reply is checked as strictly as the service checks a request (docs/interface.md sections 1
and
4): ``planner`` and ``scenario`` strings, ``length_m`` and ``planning_time_s`` finite numbers
>= 0, at least two ``waypoints`` (``x``, ``y`` finite; ``kind`` one of :data:`WAYPOINT_KINDS`;
``gate`` a string or null), ``legs`` objects (``from``, ``to`` strings; ``length_m``,
``planning_time_s`` finite >= 0), and ``trajectory``, where there is one, an object. Other
fields pass through unread (fields may be added). A plan that fails raises
:class:`MalformedReply` naming the first field at fault, e.g. ``plan.waypoints[3].kind``.
"""

from __future__ import annotations

import math

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import LegResult, Plan, Waypoint, expand_plan
from balancebot.interface.trajectory import Trajectory, from_wire

WAYPOINT_KINDS = ("start", "enter", "exit", "turn", "goal", "cross")


class MalformedReply(BalanceBotError):
    """INTERNAL: the service's reply is not what docs/interface.md says (a bug or a stranger on the
    key, not an answer): a client may report it and ask again."""


def check_plan(plan: object) -> dict:
    """``plan`` itself if it is a plan a controller can drive; else MalformedReply."""
    _object(plan, "plan")
    for key in ("planner", "scenario"):
        _string(plan, key, "plan")
    for key in ("length_m", "planning_time_s"):
        _distance(plan, key, "plan")
    waypoints = _list(plan, "waypoints", "plan")
    if len(waypoints) < 2:
        raise _bad("plan.waypoints", f"needs at least 2 waypoints, got {len(waypoints)}")
    for i, waypoint in enumerate(waypoints):
        where = f"plan.waypoints[{i}]"
        _object(waypoint, where)
        for key in ("x", "y"):
            if not _is_number(waypoint.get(key)):
                shown = _shown(waypoint, key)
                raise _bad(f"{where}.{key}", f"must be a finite number, got {shown}")
        if waypoint.get("kind") not in WAYPOINT_KINDS:
            kinds = ", ".join(WAYPOINT_KINDS)
            raise _bad(f"{where}.kind", f"must be one of {kinds}, got {_shown(waypoint, 'kind')}")
        if "gate" not in waypoint or not isinstance(waypoint["gate"], str | None):
            raise _bad(f"{where}.gate", f"must be a string or null, got {_shown(waypoint, 'gate')}")
    for i, leg in enumerate(_list(plan, "legs", "plan")):
        where = f"plan.legs[{i}]"
        _object(leg, where)
        for key in ("from", "to"):
            _string(leg, key, where)
        for key in ("length_m", "planning_time_s"):
            _distance(leg, key, where)
    if "trajectory" in plan:
        _object(plan["trajectory"], "plan.trajectory")
    return plan


def _object(value: object, where: str) -> None:
    if not isinstance(value, dict):
        raise _bad(where, f"must be an object, got {type(value).__name__}")


def _list(obj: dict, key: str, where: str) -> list:
    if not isinstance(obj.get(key), list):
        raise _bad(f"{where}.{key}", f"must be an array, got {_shown(obj, key)}")
    return obj[key]


def _string(obj: dict, key: str, where: str) -> None:
    if not isinstance(obj.get(key), str):
        raise _bad(f"{where}.{key}", f"must be a string, got {_shown(obj, key)}")


def _distance(obj: dict, key: str, where: str) -> None:
    value = obj.get(key)
    if not _is_number(value) or value < 0:
        raise _bad(f"{where}.{key}", f"must be a finite number >= 0, got {_shown(obj, key)}")


def _is_number(value: object) -> bool:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        return False


def _shown(obj: dict, key: str) -> str:
    if key not in obj:
        return "nothing"
    text = repr(obj[key])
    return text if len(text) <= 40 else text[:37] + "..."


def malformed(field_path: str, message: str) -> MalformedReply:
    """The MalformedReply for ``field_path`` (e.g. ``plan.trajectory.dt_s``) and ``message``."""
    return _bad(field_path, message)


def _bad(field_path: str, message: str) -> MalformedReply:
    return MalformedReply.of(
        ErrorCode.INTERNAL, f"the service sent a malformed plan: {field_path} {message}", field_path
    )


def decode_plan(obj: object, wheel_base_m: float | None = None) -> tuple[Plan, Trajectory | None]:
    """The one decoder of a plan object: checked (:func:`check_plan`), a ``repeat`` block
    written out, as a :class:`Plan` and its trajectory (None when it has none).

    Every reader of plans (the controller, the viewer, the demo's report, the benchmarks'
    client) decodes with this. A bad trajectory raises MalformedReply naming its field
    (``plan.trajectory.samples[3][2]``). Keys this version does not know are kept in
    ``Plan.extra`` (the wire may grow: docs/interface.md, "Replies")."""
    check_plan(obj)
    try:
        flat = expand_plan(obj)
    except (ValueError, TypeError, KeyError) as exc:
        raise _bad("plan.repeat", str(exc)) from None
    trajectory = None
    if "trajectory" in flat:
        try:
            trajectory = from_wire(flat["trajectory"], wheel_base_m)
        except BalanceBotError as exc:
            problem = exc.problems[0]
            where = "plan." + (problem.field or "trajectory")
            raise _bad(where, problem.message) from None
    core = {"planner", "scenario", "length_m", "planning_time_s", "waypoints", "legs"}
    plan = Plan(
        planner=flat["planner"],
        scenario=flat["scenario"],
        length_m=float(flat["length_m"]),
        planning_time_s=float(flat["planning_time_s"]),
        waypoints=tuple(
            Waypoint(float(w["x"]), float(w["y"]), w["kind"], w["gate"]) for w in flat["waypoints"]
        ),
        legs=tuple(
            LegResult(
                leg["from"],
                leg["to"],
                float(leg["length_m"]),
                float(leg["planning_time_s"]),
                leg.get("optimal_length_m"),
                leg["lap"] if type(leg.get("lap")) is int else 1,
            )
            for leg in flat["legs"]
        ),
        optimal_length_m=flat.get("optimal_length_m"),
        extra={k: v for k, v in flat.items() if k not in core and k != "optimal_length_m"},
    )
    return plan, trajectory
