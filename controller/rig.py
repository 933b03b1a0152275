"""What the mission runner, the guard and the control loop need of a rig: one Protocol.

A rig is a plant (simulated or the real robot) with its balance controller and odometry,
stepped one control period at a time. Two implement it: the simulator's
:class:`~balancebot.controller.sim.rig.SimRig` and the robot's
:class:`~balancebot.controller.robot.rig.RobotRig`; ``tests/controller/test_rig.py`` checks both
against this Protocol, so a third (or a changed one) cannot drift from it silently.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from balancebot.controller.control.cascade import BalanceController
from balancebot.controller.control.odometry import Odometry


@runtime_checkable
class Rig(Protocol):
    """A plant, its controller and odometry, stepped one control period (``dt`` s) at a time.

    kind: ``dynamic`` or ``kinematic`` (the simulator), ``robot`` (the real one).
    dt: the control period, s.
    plant: the plant; ``plant.disarm()`` cuts the motors at once.
    controller: the balance controller (its ``estop``, ``v``, ``pitch``).
    odometry: the odometry alone; :attr:`pose` is the estimator's when there is one.
    estimator: the pose estimator fused with motion capture, or None.
    truth: the simulator's ground truth (``x, y, theta, pitch, v, omega``), None on the robot.
    """

    kind: str
    dt: float
    plant: Any
    controller: BalanceController
    odometry: Odometry
    estimator: Any

    @property
    def t(self) -> float:
        """The rig's time, s."""

    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose (x, y, theta) the trackers steer by: m, m, rad."""

    @property
    def fallen(self) -> bool:
        """Whether the robot fell (or its controller tripped)."""

    @property
    def truth(self) -> Any:
        """Ground truth on the simulator; None on the robot."""

    @property
    def battery_v(self) -> float:
        """The battery voltage the controller reads (low-passed), V; NaN before a reading."""

    @property
    def realtime_factor(self) -> float:
        """Rig time over the wall time spent stepping it."""

    def start(self) -> None:
        """Reset and calibrate at rest; returns when ready to balance."""

    def step(self, v_ref: float, omega_ref: float, pitch_offset: float = 0.0) -> None:
        """One control period with these references (m/s, rad/s; pitch offset in rad)."""
