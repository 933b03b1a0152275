"""JSON from an untrusted peer, with bounds: size, nesting depth, finite numbers only.

``json.loads`` alone accepts ``NaN`` and ``Infinity``, turns ``1e999`` into infinity, and recurses
as deep as the text goes; :func:`loads` refuses all of these with a contract error instead.
"""

from __future__ import annotations

import json
import math

from balancebot.errors import BalanceBotError, ErrorCode


class _NonFinite(ValueError):
    pass


def finite(obj: object) -> object:
    """``obj`` with every NaN and infinity replaced by None: JSON has neither, and every JSON
    this project writes (stdout, results files, telemetry) says null instead
    (docs/interface.md, "Conventions")."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {key: finite(value) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(value) for value in obj]
    return obj


def dumps(obj: object) -> str:
    """Compact JSON of ``obj``, non-finite numbers as null."""
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":"))
    except ValueError:
        # A NaN or an infinity somewhere (rare): walk the object only then, since the walk
        # costs the robot's 100 Hz loop as much as the encoding itself.
        return json.dumps(finite(obj), allow_nan=False, separators=(",", ":"))


def loads(payload: bytes | None, *, what: str, max_bytes: int, max_depth: int) -> object:
    """The JSON value of ``payload``; BalanceBotError: INVALID_REQUEST for a payload that is
    empty, not UTF-8, not JSON or holds a non-finite number, LIMIT_EXCEEDED for one longer than
    ``max_bytes`` or nested deeper than ``max_depth`` arrays and objects."""
    if not payload:
        raise _invalid(f"empty payload: expected a JSON {what}")
    if len(payload) > max_bytes:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"the payload is {len(payload)} bytes; at most {max_bytes} are allowed",
        )
    try:
        text = bytes(payload).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _invalid(
            f"the payload is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None
    try:
        data = json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float)
    except _NonFinite as exc:
        raise _invalid(f"the payload holds a non-finite number: {exc}") from None
    except RecursionError:
        raise _too_deep(max_depth) from None
    except json.JSONDecodeError as exc:
        raise _invalid(
            f"the payload is not JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}"
        ) from None
    except ValueError as exc:  # e.g. an integer with more digits than Python converts
        reason = str(exc).split(":")[0]
        raise _invalid(f"the payload holds an unreadable number: {reason}") from None
    if _deeper_than(data, max_depth):
        raise _too_deep(max_depth)
    return data


def _reject_constant(token: str) -> float:
    raise _NonFinite(f"{token} is not a finite number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _NonFinite(f"{text[:20]} is not a finite number")
    return value


def _deeper_than(data: object, limit: int) -> bool:
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth > limit:
                return True
            children = value.values() if isinstance(value, dict) else value
            stack.extend((child, depth + 1) for child in children)
    return False


def _too_deep(max_depth: int) -> BalanceBotError:
    return BalanceBotError.of(
        ErrorCode.LIMIT_EXCEEDED, f"the payload is nested deeper than {max_depth} levels"
    )


def _invalid(message: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message)
