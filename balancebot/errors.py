"""Error codes of the public contract (docs/interface.md, "Error codes") and the exceptions that
carry them.

Every user-facing failure is a :class:`BalanceBotError` with a code, a message and the path of the
field at fault, so the CLI and the service can report it without a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class ErrorCode(StrEnum):
    """Error codes, in Nav2's priority order where they compete."""

    INVALID_REQUEST = "INVALID_REQUEST"
    INVALID_SCENARIO = "INVALID_SCENARIO"
    INVALID_WORLD = "INVALID_WORLD"
    UNKNOWN_PLANNER = "UNKNOWN_PLANNER"
    START_OUT_OF_BOUNDS = "START_OUT_OF_BOUNDS"
    GOAL_OUT_OF_BOUNDS = "GOAL_OUT_OF_BOUNDS"
    START_OCCUPIED = "START_OCCUPIED"
    GOAL_OCCUPIED = "GOAL_OCCUPIED"
    GATE_TOO_NARROW = "GATE_TOO_NARROW"
    NO_VALID_PATH = "NO_VALID_PATH"
    TIMEOUT = "TIMEOUT"
    LIMIT_EXCEEDED = "LIMIT_EXCEEDED"
    INTERNAL = "INTERNAL"


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input: its code, a message, and the field path (or None)."""

    code: ErrorCode
    message: str
    field: str | None = None

    def to_json(self) -> dict:
        return {"code": str(self.code), "message": self.message, "field": self.field}

    def __str__(self) -> str:
        where = f"{self.field}: " if self.field else ""
        return f"{where}{self.message} [{self.code}]"


class BalanceBotError(Exception):
    """A failure the user can act on. Carries one or more problems; the first is the headline."""

    def __init__(self, problems: Problem | list[Problem]):
        self.problems = [problems] if isinstance(problems, Problem) else list(problems)
        if not self.problems:
            raise ValueError("BalanceBotError needs at least one problem")
        super().__init__(str(self.problems[0]))

    @classmethod
    def of(cls, code: ErrorCode, message: str, field: str | None = None) -> BalanceBotError:
        return cls(Problem(code, message, field))

    @property
    def code(self) -> ErrorCode:
        return self.problems[0].code

    @property
    def message(self) -> str:
        return self.problems[0].message

    @property
    def field(self) -> str | None:
        return self.problems[0].field

    def to_json(self) -> dict:
        """The interface's error object; extra problems ride along under ``problems``."""
        obj = self.problems[0].to_json()
        if len(self.problems) > 1:
            obj["problems"] = [p.to_json() for p in self.problems]
        return obj
