"""Every Zenoh key expression of the system, in one place (docs/interface.md, "Zenoh").

Pure: no Zenoh import. ``NS`` is the namespace every node is given (``--namespace``, default
``balancebot``); a namespace is a plain key expression: non-empty chunks separated by ``/``,
none of the wildcard or reserved characters ``* $ ? #``.
"""

from __future__ import annotations

from balancebot.errors import BalanceBotError, ErrorCode

DEFAULT_NAMESPACE = "balancebot"
_RESERVED = frozenset("*$?#")


def check_namespace(namespace: str) -> str:
    """``namespace`` if it is a plain key expression (no wildcards); else INVALID_REQUEST."""
    chunks = namespace.split("/") if isinstance(namespace, str) else [""]
    plain = all(chunk and not _RESERVED & set(chunk) and not chunk.isspace() for chunk in chunks)
    if not plain:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"namespace {namespace!r} is not a plain Zenoh key (chunks separated by '/', "
            "no wildcards)",
            "--namespace",
        )
    return namespace


# The planning service (queryables and its liveliness token).
def plan_key(namespace: str) -> str:
    """The shared plan queryable: a query reaches one instance."""
    return f"{namespace}/planner/plan"


def health_key(namespace: str) -> str:
    return f"{namespace}/planner/health"


def instance_plan_key(namespace: str, instance: str) -> str:
    """One instance's own plan queryable (``<id>`` is its Zenoh session id)."""
    return f"{namespace}/planner/instance/{instance}/plan"


def alive_key(namespace: str, instance: str = "*") -> str:
    """An instance's liveliness token (``*``: every instance)."""
    return f"{namespace}/planner/alive/{instance}"


# The robot (the controller process and who talks to it).
def telemetry_key(namespace: str) -> str:
    return f"{namespace}/robot/telemetry"


def cmd_vel_key(namespace: str) -> str:
    return f"{namespace}/robot/cmd_vel"


def estop_key(namespace: str) -> str:
    return f"{namespace}/robot/estop"


def resume_key(namespace: str) -> str:
    """Go on with the plan after a take-over (docs/interface.md)."""
    return f"{namespace}/robot/resume"


def robot_plan_key(namespace: str) -> str:
    """The plan the controller drives, with its resolved scenario (put, and a queryable)."""
    return f"{namespace}/robot/plan"


def mocap_key(namespace: str) -> str:
    return f"{namespace}/robot/mocap"
