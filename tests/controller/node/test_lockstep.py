"""A simulated robot keeps to the wall clock while a replan is out (controller/node/loop.py,
ControlLoop._lockstep): at --rate 0 the simulator would otherwise live seconds of robot time
in the wall time the service takes to answer, which no robot does."""

from __future__ import annotations

import time
import types

from balancebot.controller.node.loop import ControlLoop


class _Stop:
    def __init__(self) -> None:
        self.waited: list[float] = []

    def wait(self, seconds: float) -> bool:
        self.waited.append(seconds)
        return False

    def is_set(self) -> bool:
        return False


def _loop(simulated: bool) -> tuple[ControlLoop, _Stop]:
    stop = _Stop()
    rig = types.SimpleNamespace(t=0.0, dt=0.01)
    loop = ControlLoop(rig=rig, runner=None, metrics=None, rate=0.0, stop=stop, simulated=simulated)
    return loop, stop


def test_a_fast_simulator_waits_for_an_outstanding_replan_in_wall_time():
    loop, stop = _loop(simulated=True)
    asked_wall = time.monotonic()
    loop.replanner = types.SimpleNamespace(out_since=(1.0, asked_wall))
    loop.rig.t = 1.5  # half a robot second since the ask, far less wall time
    loop._lockstep()
    assert len(stop.waited) == 1
    assert 0.4 < stop.waited[0] <= 0.5  # until as much wall time has passed
    loop.replanner = types.SimpleNamespace(out_since=None)  # answered: as fast as it can
    loop._lockstep()
    assert len(stop.waited) == 1


def test_the_robot_never_waits_on_a_replan():
    loop, stop = _loop(simulated=False)
    loop.replanner = types.SimpleNamespace(out_since=(1.0, time.monotonic()))
    loop.rig.t = 1.5
    loop._lockstep()
    assert stop.waited == []
