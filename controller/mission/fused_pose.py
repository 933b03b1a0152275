"""The rig's estimator: odometry fused with motion capture, as the rigs use it.

A rig (:class:`~balancebot.controller.sim.rig.SimRig`, or the robot's
:class:`~balancebot.controller.robot.rig.RobotRig`) given a :class:`FusedPose` calls
``reset(pose, t)`` when its odometry restarts and ``update(rig)`` after every period; its
``pose`` is then this estimate. Capture samples come either from the simulator's stand-in
(``standin``: it samples the rig's truth in :meth:`update`) or from outside, through
:meth:`add` (the controller's ``NS/robot/mocap`` subscriber).
"""

from __future__ import annotations

from balancebot.controller.control.pose_fusion import FusionParams, PoseFusion
from balancebot.controller.sim.mocap import MocapFaults, MocapStandIn
from balancebot.interface.mocap import MocapSample


class FusedPose:
    """A :class:`PoseFusion` fed by a rig's odometry and, optionally, a capture stand-in."""

    def __init__(self, fusion: PoseFusion | None = None, standin: MocapStandIn | None = None):
        self.fusion = fusion if fusion is not None else PoseFusion()
        self.standin = standin

    @classmethod
    def simulated(
        cls, faults: MocapFaults, seed: int = 0, params: FusionParams | None = None
    ) -> FusedPose:
        """Fusion with the simulator's stand-in sampling the truth with ``faults``."""
        return cls(PoseFusion(params), MocapStandIn(faults, seed))

    def reset(self, pose: tuple[float, float, float], t: float) -> None:
        """The odometry restarted at ``pose`` at time ``t``: so does the estimate."""
        self.fusion.reset(pose, t)
        self.fusion.advance(t, pose)

    def update(self, rig) -> None:
        """After a period of ``rig``: its odometry's motion, then the samples delivered by now."""
        odometry = rig.odometry
        self.fusion.advance(rig.t, (odometry.x, odometry.y, odometry.theta))
        truth = rig.truth
        if self.standin is not None and truth is not None:
            for sample in self.standin.capture(rig.t, (truth.x, truth.y, truth.theta)):
                self.fusion.add(sample)

    def add(self, sample: MocapSample) -> bool:
        """A capture sample from outside (stamped in the rig's clock); True if accepted."""
        return self.fusion.add(sample)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.fusion.pose

    @property
    def source(self) -> str:
        return self.fusion.source

    def stats(self) -> dict:
        """What became of the samples (and, with a stand-in, of its captures)."""
        stats = self.fusion.stats.to_json()
        if self.standin is not None:
            stats.update(self.standin.stats())
        return stats
