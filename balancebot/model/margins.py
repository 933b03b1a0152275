"""The margin policy: the room the robot's limits and its collision monitor keep for a robot
that is not the nominal model (docs/interface.md, "Timed trajectories" and "The collision
monitor").

**Planned acceleration.** ``derive_limits`` keeps 10 % of the steady-lean acceleration for the
lean's non-minimum-phase lag (1.46 m/s^2), measured on the nominal robot. On the robots
``balancebot bench robust`` draws, a higher centre of mass and a larger pitch inertia make the
lean lag more, and stiffer gearboxes and a sagging battery take duty: leaving an S-bend at that
acceleration the body over-leans (0.28 rad where 0.15 was fed forward), both duties saturate
for 0.3 s while the wheels catch it, the turn is lost and the footprint runs 13 cm off its path
into a post (seed 0, runs 7 and 9: -0.8 and -1.0 cm with the plan's 5 cm margin; each of the
three causes alone removed makes it pass). A wider uniform margin is no cure (at 9 cm run 9
still touched), nor a lower lateral bound (the wheel bound keeps ``|v omega|`` under 4.0 m/s^2
anyway): a plan's trajectory asks :data:`PLANNED_ACCEL_SHARE` of the derived acceleration and
braking (:func:`planned_limits`), which keeps both worlds clear and costs the nominal robot 1.5
% of task4's time (23.26 to 23.61 s).

**The collision monitor.**
A fixed 1 cm stop margin stops the robot short of any gate that leaves less than 1 cm a side
(``tight-gates``: 7.5 mm), however slowly it would pass. What the robot may stray before it
has stopped grows with the speed (measured on the dynamic simulator with the trajectory
tracker: 2.3 cm off its path at 1.3 m/s on the nominal robot, under 1 cm when slow), so the
margin does too: :data:`STOP_MARGIN_FLOOR_M` at rest, growing by
:data:`STOP_MARGIN_PER_SPEED_S` per m/s up to the :data:`PLAN_STOP_MARGIN_M` it keeps at speed.
The monitor (``controller/tracking/collision_monitor.py``) checks a blocked command again at
the speed whose own margin fits the room there, and lets that creep through.

**The room a plan's speed needs.** A plan slows where the room is small
(``planner_service/mission/room.py``): at every point its footprint keeps the tracker's error
at the planned speed (:data:`TRACKING_ERROR_FLOOR_M` plus :data:`TRACKING_ERROR_PER_SPEED_S`
per m/s) and the monitor's margin at that speed out to the monitor's braking distance
(:func:`braking_distance`, the monitor's own reaction and braking), so the monitor lets the
planned speed through. Before this cap ``tight-gates`` was timed through its gates at 0.58 m/s,
the monitor cut the speed under the tracker for 20 s of its 36, and the robot, behind its
reference, cut the bends into the posts (9 cm deep).

Ground layer, numpy-free: the controller imports it on the robot.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the monitor imports this module: no motor model on its per-period path
    from balancebot.model.limits import DriveLimits

PLANNED_ACCEL_SHARE = 0.85
"""Share of the derived forward acceleration and braking a plan's trajectory asks (above)."""


def planned_limits(limits: DriveLimits) -> DriveLimits:
    """The limits a plan's trajectory is timed at: ``limits`` with :data:`PLANNED_ACCEL_SHARE` of
    their acceleration and braking (the rest is room for a robot that leans slower)."""
    return replace(
        limits,
        accel_mps2=PLANNED_ACCEL_SHARE * limits.accel_mps2,
        decel_mps2=PLANNED_ACCEL_SHARE * limits.decel_mps2,
    )


STOP_MARGIN_FLOOR_M = 0.002
"""The plan monitor's margin at rest, m: rounding and the disk's chords, little more."""
STOP_MARGIN_PER_SPEED_S = 0.05
"""Metres of plan monitor margin per m/s of the speed checked: the full margin is reached at
0.16 m/s; a 7.5 mm gap is crept through at up to 0.11 m/s."""
PLAN_STOP_MARGIN_M = 0.01
"""The plan monitor's margin at speed, m (a last guard behind the plan's own margin)."""


def stop_margin(speed_mps: float) -> float:
    """The clearance the plan's collision monitor keeps checking a command of ``speed_mps``
    (m/s, its magnitude), m."""
    grown = STOP_MARGIN_FLOOR_M + STOP_MARGIN_PER_SPEED_S * abs(speed_mps)
    return min(PLAN_STOP_MARGIN_M, grown)


TRACKING_ERROR_FLOOR_M = 0.003
"""How far the trajectory tracker strays from its path when slow, m (on the dynamic simulator,
steering by the true pose: within 2.7 mm of its path through ``tight-gates``)."""
TRACKING_ERROR_PER_SPEED_S = 0.015
"""Metres more it strays per m/s of planned speed (2.3 cm at 1.3 m/s on the nominal robot)."""

MONITOR_REACTION_S = 0.3
"""Seconds of travel at the commanded speed before the monitor's braking takes hold (its
``MonitorParams.reaction_s``: a balancing robot must first roll forward to lean back)."""
MONITOR_DECEL_MPS2 = 1.45
"""The braking the monitor counts on, m/s² (its ``MonitorParams.decel_mps2``)."""


def braking_distance(speed_mps: float) -> float:
    """Metres the monitor counts from ``speed_mps`` (m/s) until stopped: reaction, braking."""
    v = abs(speed_mps)
    return v * MONITOR_REACTION_S + v * v / (2.0 * MONITOR_DECEL_MPS2)


def stopping_speed(distance_m):
    """The speed, m/s, whose :func:`braking_distance` is ``distance_m`` (m, >= 0; a float or
    a numpy array alike)."""
    a, t = MONITOR_DECEL_MPS2, MONITOR_REACTION_S
    return a * ((t * t + 2.0 * distance_m / a) ** 0.5 - t)


def full_margin_speed() -> float:
    """The speed from which the plan monitor keeps its whole margin, m/s (0.16)."""
    return (PLAN_STOP_MARGIN_M - STOP_MARGIN_FLOOR_M) / STOP_MARGIN_PER_SPEED_S
