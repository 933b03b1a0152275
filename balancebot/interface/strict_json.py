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


def _shape(byte: int) -> int:
    char = chr(byte)
    if "0" <= char <= "9":
        return ord("0")
    return ord({"e": "e", "E": "e", "+": "+", "-": "+"}.get(char, " "))


_SHAPES = bytes(_shape(i) for i in range(256))
"""Each byte as its part in a number: a digit, an exponent's mark or sign, or nothing."""
_HUGE_SHAPES = (b"0" * 200, b"e000", b"e+000")
"""What a number must hold to overflow a float: 200 digits in a row or an exponent of three
digits (below both, a literal is under 1e299)."""


def _maybe_huge(payload: bytes) -> bool:
    """Whether a number of ``payload`` may overflow a float. A text that holds none is parsed
    without a check per number, which costs as much as the parse itself for a trajectory."""
    shapes = bytes(payload).translate(_SHAPES)
    return any(shape in shapes for shape in _HUGE_SHAPES)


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
        checked = _finite_float if _maybe_huge(payload) else None
        data = json.loads(text, parse_constant=_reject_constant, parse_float=checked)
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
    """Whether ``data`` nests more than ``limit`` arrays and objects, level by level (only the
    containers of each level are kept: the numbers of a trajectory's rows are looked at once)."""
    level = [data] if type(data) in _CONTAINERS else []
    depth = 1
    while level:
        if depth > limit:
            return True
        deeper: list = []
        for value in level:
            children = value.values() if type(value) is dict else value
            deeper += [child for child in children if type(child) in _CONTAINERS]
        level, depth = deeper, depth + 1
    return False


_CONTAINERS = (dict, list)


def _too_deep(max_depth: int) -> BalanceBotError:
    return BalanceBotError.of(
        ErrorCode.LIMIT_EXCEEDED, f"the payload is nested deeper than {max_depth} levels"
    )


def _invalid(message: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.INVALID_REQUEST, message)
