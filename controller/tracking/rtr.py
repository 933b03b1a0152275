"""Rotate-Translate-Rotate waypoint following (report section II.D.4) with tolerances.

For each waypoint in order: rotate on the spot until the robot faces it (heading loop only),
then translate to it (position loop on the signed along-track distance, heading loop on the
bearing so drift is corrected on the way), and once within ``position_tolerance`` go on to the
next waypoint, whose first rotation is the report's final "rotate to face the next target". An
optional ``final_heading`` adds a last rotation at the end.

The position loop is the report's Position Controller (distance -> linear velocity) and the
heading loop its Heading Controller (heading error -> turning velocity); their outputs
``(v_ref, omega_ref)`` feed the cascade, or the kinematic plant directly. References pass slew
limiters: a balancer must lean before it accelerates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from balancebot.controller.control.cascade import PoseLoops
from balancebot.controller.control.gains import GainProfile
from balancebot.controller.control.pid import SlewLimiter
from balancebot.geometry.angles import wrap_angle

Point = tuple[float, float]
PoseTuple = tuple[float, float, float]


@dataclass(frozen=True)
class RtrParams:
    """RTR tolerances and limits.

    position_tolerance: a waypoint is reached within this distance, metres.
    heading_tolerance: the rotate phase ends within this heading error, radians.
    max_speed: linear-velocity reference limit, m/s.
    max_turn_rate: turning-velocity reference limit, rad/s.
    max_accel: slew limit of the linear-velocity reference, m/s^2.
    max_turn_accel: slew limit of the turning-velocity reference, rad/s^2.
    steer_distance: beyond this distance to the target, the translate phase steers to its
        bearing (closer, the bearing is noisy, so the heading is held), metres.
    final_heading: heading to rotate to after the last waypoint, radians, or None.
    brake_decel: the translate phase slows down as if braking at this rate, m/s^2.
    arrive_speed: a waypoint counts as reached within the tolerance once the speed reference
        is below this, m/s (else the robot coasts through the tolerance circle and turns late).
    """

    position_tolerance: float = 0.03
    heading_tolerance: float = 0.04
    max_speed: float = 0.8
    max_turn_rate: float = 3.0
    max_accel: float = 1.0
    max_turn_accel: float = 10.0
    steer_distance: float = 0.10
    final_heading: float | None = None
    brake_decel: float = 0.6
    arrive_speed: float = 0.1


ROTATE, TRANSLATE, FINAL, DONE = "rotate", "translate", "final", "done"


class RtrTracker:
    """Drives a list of waypoints by RTR. ``step(dt, pose)`` returns ``(v_ref, omega_ref)``."""

    def __init__(
        self,
        waypoints: Sequence[Point],
        params: RtrParams,
        profile: GainProfile,
    ):
        if not waypoints:
            raise ValueError("RTR needs at least one waypoint")
        self.waypoints = [(float(x), float(y)) for x, y in waypoints]
        self.params = params
        self._loops = PoseLoops(profile)
        self._v = SlewLimiter(params.max_accel)
        self._omega = SlewLimiter(params.max_turn_accel)
        self.index = 0
        self.phase = ROTATE
        self._held_heading: float | None = None

    @property
    def done(self) -> bool:
        return self.phase == DONE

    @property
    def reached(self) -> int:
        """How many waypoints have been reached so far."""
        return self.index

    def _advance(self) -> None:
        self.index += 1
        self._loops.reset()
        self._held_heading = None
        if self.index < len(self.waypoints):
            self.phase = ROTATE
        elif self.params.final_heading is not None:
            self.phase = FINAL
        else:
            self.phase = DONE

    def _commands(self, dt: float, pose: PoseTuple) -> tuple[float, float]:
        x, y, theta = pose
        p = self.params
        if self.phase == FINAL:
            assert p.final_heading is not None
            if abs(wrap_angle(p.final_heading - theta)) < p.heading_tolerance:
                self.phase = DONE
                return 0.0, 0.0
            return 0.0, self._loops.turning_velocity(dt, theta, p.final_heading)
        tx, ty = self.waypoints[self.index]
        dx, dy = tx - x, ty - y
        distance = math.hypot(dx, dy)  # report eq. 7 prints a minus under the root: a misprint
        if distance < p.position_tolerance and abs(self._v.value) <= p.arrive_speed:
            self._advance()
            return 0.0, 0.0
        bearing = math.atan2(dy, dx)
        if self.phase == ROTATE:
            if abs(wrap_angle(bearing - theta)) < p.heading_tolerance:
                self.phase = TRANSLATE
                self._loops.heading.reset()
            else:
                return 0.0, self._loops.turning_velocity(dt, theta, bearing)
        along = dx * math.cos(theta) + dy * math.sin(theta)
        if distance > p.steer_distance:
            self._held_heading = None
            target_heading = bearing
        else:
            if self._held_heading is None:
                self._held_heading = theta
            target_heading = self._held_heading
        v = self._loops.linear_velocity(dt, along)
        # The speed from which braking at brake_decel stops at the waypoint: a balancer must
        # lean back to brake, so the position loop alone would overshoot.
        braking = math.sqrt(2.0 * p.brake_decel * max(abs(along) - 0.5 * p.position_tolerance, 0.0))
        v = max(-braking, min(braking, v)) if distance > p.position_tolerance else v
        return v, self._loops.turning_velocity(dt, theta, target_heading)

    def step(self, dt: float, pose: PoseTuple) -> tuple[float, float]:
        """One period: the slew-limited, clamped ``(v_ref, omega_ref)`` for ``pose``."""
        if self.phase == DONE:
            v, omega = 0.0, 0.0
        else:
            v, omega = self._commands(dt, pose)
        p = self.params
        v = max(-p.max_speed, min(p.max_speed, v))
        omega = max(-p.max_turn_rate, min(p.max_turn_rate, omega))
        return self._v.step(dt, v), self._omega.step(dt, omega)
