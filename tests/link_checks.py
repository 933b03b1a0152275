"""Measures of the controller's telemetry log under link faults: the loop's own timing, the
deadman, the estop, holding in place. Pure functions of the logged messages (each carries the
robot time ``t``, the wall ``stamp``, ``cmd_vel_age_s``, ``v_ref``, ``state``, the poses).

Figures are printed as ``FIGURE <fault>: name=value ...`` lines (``pytest -s`` shows them;
docs/security.md has the table).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from balancebot.controller.control.cascade import CascadeConfig
from balancebot.controller.mission.runner import MissionParams

DT = CascadeConfig().dt
"""The control period, s."""


def figure(fault: str, **values) -> None:
    shown = " ".join(
        f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()
    )
    print(f"FIGURE {fault}: {shown}")


def between(messages: list[dict], start: float, end: float) -> list[dict]:
    """The messages stamped in [start, end] (wall time, s)."""
    return [m for m in messages if start <= m["stamp"] <= end]


@dataclass(frozen=True)
class LoopTiming:
    """The control loop's pace over a window of its log.

    max_gap_s: the longest wall time between two logged messages (25 Hz: 0.04 s);
    max_slip_s: the most the loop fell behind robot time between two messages (wall gap minus
        robot-time gap): how long one pass was held up;
    rate: robot seconds per wall second over the window (``--rate``, 1 by default);
    max_abs_pitch: rad; fell: whether the robot fell.
    """

    max_gap_s: float
    max_slip_s: float
    rate: float
    max_abs_pitch: float
    fell: bool


def loop_timing(window: list[dict]) -> LoopTiming:
    assert len(window) >= 2, "no log over the window"
    pairs = list(itertools.pairwise(window))
    wall = window[-1]["stamp"] - window[0]["stamp"]
    return LoopTiming(
        max_gap_s=max(b["stamp"] - a["stamp"] for a, b in pairs),
        max_slip_s=max((b["stamp"] - a["stamp"]) - (b["t"] - a["t"]) for a, b in pairs),
        rate=(window[-1]["t"] - window[0]["t"]) / wall,
        max_abs_pitch=max(abs(m["pitch"]) for m in window),
        fell=any(m["state"] == "fallen" for m in window),
    )


@dataclass(frozen=True)
class DeadmanStop:
    """The deadman after the last ``cmd_vel`` the controller received (all times from it, s).

    engaged_s: the first period whose set-point fell back to zero, from the first logged
        period whose reference is below the command (the slew limiter takes max_accel * dt
        off it each period, so that many periods came before this one);
    zero_s: the reference at zero;
    stopped_s: the robot at rest (true speed under STOPPED_MPS);
    """

    engaged_s: float
    zero_s: float
    stopped_s: float


STOPPED_MPS = 0.03


def last_arrival(messages: list[dict]) -> float:
    """Wall time the last ``cmd_vel`` arrived at the controller, from the log."""
    return max(m["stamp"] - m["cmd_vel_age_s"] for m in messages if m["cmd_vel_age_s"] is not None)


def deadman_stop(messages: list[dict], commanded: float, arrived: float) -> DeadmanStop:
    """Measure the deadman on the messages logged after the arrival at ``arrived``."""
    after = [m for m in messages if m["stamp"] >= arrived]
    engaged = next(m for m in after if m["v_ref"] < commanded - 1e-6)
    periods = round((commanded - engaged["v_ref"]) / (MissionParams().max_accel * DT))
    began = engaged["stamp"] - (periods - 1) * DT
    zero = next(m for m in after if abs(m["v_ref"]) < 1e-9)
    stopped = next(
        b
        for a, b in itertools.pairwise(after)
        if b["stamp"] >= zero["stamp"] and true_speed(a, b) < STOPPED_MPS
    )
    return DeadmanStop(
        engaged_s=began - arrived,
        zero_s=zero["stamp"] - arrived,
        stopped_s=stopped["stamp"] - arrived,
    )


def true_speed(a: dict, b: dict) -> float:
    """m/s between two messages, from the simulator's true poses."""
    pa, pb = a["pose_true"], b["pose_true"]
    return math.dist((pa["x"], pa["y"]), (pb["x"], pb["y"])) / max(b["t"] - a["t"], 1e-9)


def drift(window: list[dict]) -> float:
    """How far the robot moved over ``window``, m (true poses)."""
    first = window[0]["pose_true"]
    return max(
        math.dist((first["x"], first["y"]), (m["pose_true"]["x"], m["pose_true"]["y"]))
        for m in window
    )
