"""The planning service's replies (docs/interface.md, "Zenoh"): success, error and health payloads,
and
the client's strict reading of them (the plan's fields: :mod:`.plan_check`). The requests are
:mod:`.wire`'s."""

from __future__ import annotations

import json

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface import strict_json
from balancebot.interface.plan import PLANNER_IDS, expand_plan
from balancebot.interface.plan_check import MalformedReply, check_plan
from balancebot.interface.plan_request import MAX_DEPTH, MAX_PAYLOAD_BYTES, WIRE_VERSION

__all__ = ["MalformedReply", "decode_health", "decode_reply", "error_reply", "ok_reply"]


def ok_reply(plan: dict, instance: str | None = None) -> bytes:
    """The success payload; ValueError if the plan holds a non-finite number."""
    return _dump({"version": WIRE_VERSION, "ok": True, "plan": plan, "instance": instance})


def error_reply(error: BalanceBotError, instance: str | None = None) -> bytes:
    """The failure payload, sent with ``query.reply_err``."""
    return _dump(
        {"version": WIRE_VERSION, "ok": False, "error": error.to_json(), "instance": instance}
    )


def health_reply(
    *,
    workers: int,
    instance: str,
    ready: int,
    busy: int,
    queued: int,
    pid: int,
    worker_pids: list[int],
) -> bytes:
    """The health payload: the interface's fields, plus the instance's id, its workers ready and
    busy, requests waiting, and the process ids of the service and its workers. ``ok`` is true
    only while at least one worker is ready to plan."""
    return _dump(
        {
            "version": WIRE_VERSION,
            "ok": ready > 0,
            "workers": workers,
            "planners": list(PLANNER_IDS),
            "instance": instance,
            "ready": ready,
            "busy": busy,
            "queued": queued,
            "pid": pid,
            "worker_pids": worker_pids,
        }
    )


def decode_reply(payload: bytes | None, *, is_error: bool) -> dict:
    """A plan reply object, its plan's ``repeat`` block written out (``expand_plan``) and the
    plan checked (:mod:`.plan_check`); raises the service's error as BalanceBotError, and
    MalformedReply (INTERNAL) for a reply that breaks docs/interface.md."""
    data = _envelope(payload)
    if is_error or data.get("ok") is not True:
        raise _error_from(data.get("error"))
    plan = data.get("plan")
    if isinstance(plan, dict) and "repeat" in plan:
        try:
            plan = expand_plan(plan)
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise MalformedReply.of(
                ErrorCode.INTERNAL,
                f"the service sent a malformed plan: plan.repeat: {exc}",
                "plan.repeat",
            ) from None
    data["plan"] = check_plan(plan)
    return data


def decode_health(payload: bytes | None) -> dict:
    """A health reply object (``ok`` true or false); MalformedReply if it is not one."""
    data = _envelope(payload)
    if not isinstance(data.get("ok"), bool) or not isinstance(data.get("instance"), str):
        raise MalformedReply.of(ErrorCode.INTERNAL, "the service sent a malformed health reply")
    return data


def _envelope(payload: bytes | None) -> dict:
    try:
        data = _loads(payload, "reply")
    except BalanceBotError as exc:
        raise MalformedReply.of(
            ErrorCode.INTERNAL, f"the service sent a malformed reply: {exc.message}"
        ) from None
    if not isinstance(data, dict) or data.get("version") != WIRE_VERSION:
        raise MalformedReply.of(ErrorCode.INTERNAL, "the service sent a malformed reply")
    return data


def _error_from(obj: object) -> BalanceBotError:
    entries = obj.get("problems", [obj]) if isinstance(obj, dict) else []
    problems = []
    for entry in entries:
        if not isinstance(entry, dict):
            continue
        code = entry.get("code")
        code = ErrorCode(code) if code in ErrorCode.__members__ else ErrorCode.INTERNAL
        field_path = entry.get("field")
        problems.append(
            Problem(
                code,
                str(entry.get("message", "")),
                field_path if isinstance(field_path, str) else None,
            )
        )
    return BalanceBotError(
        problems or [Problem(ErrorCode.INTERNAL, "the service sent an error without details")]
    )


def _loads(payload: bytes | None, what: str) -> object:
    return strict_json.loads(payload, what=what, max_bytes=MAX_PAYLOAD_BYTES, max_depth=MAX_DEPTH)


def _dump(obj: dict) -> bytes:
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode("utf-8")
