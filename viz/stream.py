"""What goes on which topic, and when: plan messages and telemetry in, (topic, message) out.

One :class:`FoxgloveStream` feeds a sink (the live WebSocket server or the MCAP telemetry log),
so both carry the same topics built the same way. ``/arena`` is sent with each plan message and
again whenever the number of gates open in the current lap changes; :meth:`scenes` gives both
scenes again for a sink that must re-send them (nothing is latched on the WebSocket).
Times are nanoseconds, chosen by the sink (wall time live, robot time in the log).
"""

from __future__ import annotations

import json

from balancebot.interface.topics import ARENA, LOG, PLAN, POSE_ODOM, STATE, TF
from balancebot.viz.frames import LogLines, is_telemetry, log_line, pose_odom, transforms
from balancebot.viz.scene import arena_scene, plan_scene

Out = list[tuple[str, dict]]


def open_gates(telemetry: dict, gates: int) -> int:
    """Gates open in the current lap: every gate closes again when a lap is completed."""
    passed = telemetry.get("gates_passed")
    if gates <= 0 or not isinstance(passed, int) or isinstance(passed, bool) or passed < 0:
        return 0
    return passed % gates


def plan_summary(message: dict) -> str:
    plan, scenario = message.get("plan"), message.get("scenario") or {}
    name = scenario.get("name", "?")
    if not isinstance(plan, dict):
        return f"scenario {name}: no plan yet (none in manual mode)"
    length = plan.get("length_m")
    size = f"{length:.2f} m" if isinstance(length, int | float) else "? m"
    timed = plan.get("trajectory")
    duration = timed.get("duration_s") if isinstance(timed, dict) else None
    extra = f", {duration:.1f} s" if isinstance(duration, int | float) else ""
    return f"scenario {name}: plan by {plan.get('planner')}, {size}{extra}"


class FoxgloveStream:
    """The live view's topics from ``NS/robot/plan`` messages and telemetry."""

    def __init__(self) -> None:
        self.share: dict | None = None
        self._open = 0
        self._log = LogLines()

    @property
    def scenario(self) -> dict | None:
        return None if self.share is None else self.share.get("scenario")

    def on_plan(self, message: dict, ns: int) -> Out:
        """A plan message (``{"version", "plan", "scenario"}``): both scenes and a log line."""
        if not isinstance(message, dict) or not isinstance(message.get("scenario"), dict):
            return []
        self.share = message
        return [*self.scenes(ns), (LOG, log_line(plan_summary(message), ns, name="plan"))]

    def scenes(self, ns: int) -> Out:
        if self.scenario is None:
            return []
        return [
            (ARENA, arena_scene(self.scenario, self._open, ns)),
            (PLAN, plan_scene(self.share.get("plan"), ns)),
        ]

    def on_telemetry(self, telemetry: dict, ns: int) -> Out:
        """One telemetry message: its transform, odometry pose, the object itself, any log
        lines, and ``/arena`` again when a gate opened or a lap closed them all."""
        if not is_telemetry(telemetry):
            return []
        out: Out = [
            (TF, transforms(telemetry, ns)),
            (POSE_ODOM, pose_odom(telemetry, ns)),
            (STATE, telemetry),
        ]
        out += [(LOG, line) for line in self._log.lines(telemetry, ns)]
        if self.scenario is not None:
            opened = open_gates(telemetry, len(self.scenario.get("gates", [])))
            if opened != self._open:
                self._open = opened
                out.append((ARENA, arena_scene(self.scenario, opened, ns)))
        return out


def decode_plan_message(payload: bytes) -> dict | None:
    """An ``NS/robot/plan`` message (``{"version": 1, "plan": {...} | null, "scenario":
    {...}}``) from its bytes, or None if it is not one."""
    try:
        message = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return None
    if not isinstance(message, dict) or message.get("version") != 1:
        return None
    if not isinstance(message.get("scenario"), dict):
        return None
    if message.get("plan") is not None and not isinstance(message["plan"], dict):
        return None
    return message
