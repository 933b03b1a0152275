"""The sensor sample: what every plant (the simulators, the real robot) hands the controller.

Numbers only, no model: the simulators' encoder and IMU models (``controller/sim/sensors.py``)
and the rcpy plant (``controller/robot/plant.py``) both build it, and the cascade reads it, so
the robot's install needs nothing of the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Sensors:
    """One sample of everything the controller can read."""

    t: float
    """Time of the sample (simulated, or DMP samples times the period on the robot), s."""
    enc_left: int
    """Cumulative left encoder count since reset, counts (+ forward)."""
    enc_right: int
    """Cumulative right encoder count since reset, counts (+ forward)."""
    pitch_raw: float
    """DMP pitch before the report's calibration, rad in [−π, π) (near ±π upright)."""
    gyro_pitch: float
    """Body pitch rate, rad/s (+ tipping forward)."""
    gyro_yaw: float
    """Body-z rate, rad/s (+ counter-clockwise seen from above)."""
    accel_x: float
    """Specific force along body x (forward), m/s²."""
    accel_y: float
    """Specific force along body y (left), m/s²."""
    accel_z: float
    """Specific force along body z (up the body), m/s²."""
    battery_v: float = math.nan
    """Battery voltage the board measures, V (NaN: not measured; then the controller assumes
    the nominal 11.1 V)."""
