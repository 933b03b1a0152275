"""Planning clearance: plan for a footprint a little wider than the robot, where it fits.

Shortest paths run tangent to the inflated obstacles, so a tracker that strays by a centimetre
touches a post. A mission planned with ``clearance_m`` keeps that much extra room on each side
(the footprint widened by ``2 * clearance_m``), like Nav2's inflation layer keeps robots off the
lethal cells. The margin is a preference: it is lowered to fit the narrowest gate (keeping part
of each gate's spare width), and
:func:`balancebot.planner_service.mission.planner.plan_mission` falls back to the true footprint
when the widened one cannot plan at all. A time plan keeps at least
:data:`TRACKING_MARGIN_M`.
"""

from __future__ import annotations

from dataclasses import replace

from balancebot.geometry.gates import make_gate
from balancebot.scenario.model import Scenario

TRACKING_MARGIN_M = 0.05
"""Room a time plan always keeps where it fits, m: the planner's own concern, whatever the
client asks (less asked never gives a slower plan, nor one the tracker cannot drive). The
trajectory tracker on the dynamic simulator stays within 2.3 cm of such a plan on every shipped
course at the limits; this doubles it. ``balancebot task gates`` plans with the same."""

GATE_SHARE = 0.45
"""Fraction of a gate's spare width (clear width minus the robot's width) the margin may take
on each side, so the widened footprint is never exactly as wide as the gate."""


def usable_clearance(scenario: Scenario, wanted_m: float) -> float:
    """``wanted_m`` lowered so the widened footprint still passes every gate (metres, >= 0)."""
    width = scenario.robot.max_width
    spare = [make_gate(g, 0.0).clear_width - width for g in scenario.gates]
    return max(0.0, min([wanted_m, *(GATE_SHARE * s for s in spare)]))


def widened(scenario: Scenario, clearance_m: float) -> Scenario:
    """The same mission for a footprint ``clearance_m`` wider on each side."""
    robot = replace(scenario.robot, max_width=scenario.robot.max_width + 2.0 * clearance_m)
    return replace(scenario, robot=robot)
