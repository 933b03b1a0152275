"""From a capture system's frame to the arena's: axes, a yaw offset and an origin.

Capture systems disagree on their axes: Vicon and Qualisys are Z-up (``x,y``: the capture x
and y axes are the arena's x and y), OptiTrack's Motive streams Y-up (``x,-z``: the capture x
is the arena's x, and the arena's y, to the left, is the capture's -z). :class:`FrameConversion`
maps a rigid body's position and orientation in three dimensions to the arena's (x, y, theta):

1. ``axes``: two signed capture axes, the arena's +x and +y (they must differ; their cross
   product is the arena's up);
2. position: its components along them (the *mapped* plane), minus ``origin``, turned by
   ``yaw_offset`` about it: ``arena = R(yaw_offset) (mapped - origin)``;
3. heading: the body's forward axis (its own +x, turned by ``body_yaw``) rotated by the body's
   orientation and projected on the floor, plus ``yaw_offset``. Projecting the forward axis
   keeps the heading exact while the robot leans (it pitches about its wheel axis).

Calibration, with ``balancebot mocap --raw`` (the mapped pose, no origin or offsets): put the
robot at the arena's origin facing +x and read (x0, y0, h0): ``origin`` is (x0, y0). Push it
straight ahead: the direction of its motion in the mapped plane is ``phi``; ``yaw_offset`` is
``-phi`` and ``body_yaw`` is ``phi - h0`` (zero when the rigid body was defined facing forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AXES = {"x": 0, "y": 1, "z": 2}


def parse_axis(text: str) -> np.ndarray:
    """A signed capture axis (``x``, ``-z``, ``+y``) as a unit vector."""
    text = text.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    name = text.lstrip("+-")
    if name not in AXES or len(text) - len(name) > 1:
        raise ValueError(f"{text!r} is not an axis: use x, y or z, optionally signed (-z)")
    v = np.zeros(3)
    v[AXES[name]] = sign
    return v


def rotation_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The rotation of the unit quaternion (w, x, y, z) (normalised first)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError("the quaternion is zero or not finite")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class FrameConversion:
    """The capture frame to the arena's (see the module docstring).

    axes: "AX,AY", the signed capture axes along the arena's +x and +y.
    origin: the arena's origin in the mapped plane, m.
    yaw_offset: added to headings; positions turn by it about the origin, rad.
    body_yaw: the robot's forward axis, rad counter-clockwise from the body's own +x.
    """

    axes: str = "x,y"
    origin: tuple[float, float] = (0.0, 0.0)
    yaw_offset: float = 0.0
    body_yaw: float = 0.0

    def __post_init__(self) -> None:
        parts = self.axes.split(",")
        if len(parts) != 2:
            raise ValueError(f"axes {self.axes!r}: give two axes, the arena's x and y (x,y)")
        ax, ay = (parse_axis(p) for p in parts)
        if abs(float(ax @ ay)) > 0.0:
            raise ValueError(f"axes {self.axes!r}: the arena's x and y must be different axes")
        values = (*self.origin, self.yaw_offset, self.body_yaw)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("origin, yaw_offset and body_yaw must be finite")

    @property
    def basis(self) -> np.ndarray:
        """Rows: the arena's x, y and up as capture-frame unit vectors."""
        ax, ay = (parse_axis(p) for p in self.axes.split(","))
        return np.vstack([ax, ay, np.cross(ax, ay)])

    def convert(
        self, position, quaternion: tuple[float, float, float, float]
    ) -> tuple[float, float, float]:
        """Arena (x, y, theta) of a body at ``position`` (capture m) with rotation
        ``quaternion`` (w, x, y, z)."""
        basis = self.basis
        p = basis @ np.asarray(position, dtype=float)
        c, s = math.cos(self.yaw_offset), math.sin(self.yaw_offset)
        dx, dy = p[0] - self.origin[0], p[1] - self.origin[1]
        forward_body = math.cos(self.body_yaw) * basis[0] + math.sin(self.body_yaw) * basis[1]
        forward = basis @ (rotation_matrix(*quaternion) @ forward_body)
        if math.hypot(forward[0], forward[1]) < 1e-6:
            raise ValueError("the body points straight up or down: no heading")
        heading = math.atan2(forward[1], forward[0]) + self.yaw_offset
        theta = (heading + math.pi) % (2.0 * math.pi) - math.pi
        return (c * dx - s * dy, s * dx + c * dy, theta)
