"""The planning service's replies (CONTRACT section 4): success, error and health payloads, and
the client's strict reading of them. The requests are :mod:`.wire`'s."""

from __future__ import annotations

import json

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.planner_service.api import PLANNER_IDS, expand_plan
from balancebot.planner_service.service import strict_json
from balancebot.planner_service.service.wire import MAX_DEPTH, MAX_PAYLOAD_BYTES, WIRE_VERSION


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
    """The health payload: the contract's fields, plus the instance's id, its workers ready and
    busy, requests waiting, and the process ids of the service and its workers."""
    return _dump(
        {
            "version": WIRE_VERSION,
            "ok": True,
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
    """A reply object; raises the service's error as BalanceBotError (INTERNAL if malformed)."""
    try:
        data = _loads(payload, "reply")
    except BalanceBotError as exc:
        raise BalanceBotError.of(
            ErrorCode.INTERNAL, f"the service sent a malformed reply: {exc.message}"
        ) from None
    if not isinstance(data, dict) or data.get("version") != WIRE_VERSION:
        raise BalanceBotError.of(ErrorCode.INTERNAL, "the service sent a malformed reply")
    if is_error or data.get("ok") is not True:
        raise _error_from(data.get("error"))
    if not isinstance(data.get("plan", {}), dict):
        raise BalanceBotError.of(ErrorCode.INTERNAL, "the service sent a malformed plan")
    if "plan" in data:
        try:
            data["plan"] = expand_plan(data["plan"])
        except (ValueError, TypeError, KeyError) as exc:
            raise BalanceBotError.of(
                ErrorCode.INTERNAL, f"the service sent a malformed plan: {exc}"
            ) from None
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
