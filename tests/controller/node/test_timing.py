"""The control loop's timing: compute time without the plant's wait, lateness, missed periods."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from balancebot.controller.node import timing
from balancebot.controller.node.timing import LoopTiming

DT = 0.01


class Clock:
    """Wall and CPU clocks the test moves by hand."""

    def __init__(self, monkeypatch) -> None:
        self.wall = 100.0
        self.cpu = 5.0
        monkeypatch.setattr(timing.time, "perf_counter", lambda: self.wall)
        monkeypatch.setattr(timing.time, "thread_time", lambda: self.cpu)

    def work(self, wall: float, cpu: float | None = None) -> None:
        self.wall += wall
        self.cpu += wall if cpu is None else cpu


def run_period(t: float, clock: Clock, loop: LoopTiming, work: float, plant=None) -> None:
    loop.begin(t)
    clock.work(work)
    loop.end(plant)


def test_compute_leaves_out_the_plants_wait(monkeypatch):
    clock = Clock(monkeypatch)
    excluded = [0.0]
    loop = LoopTiming(DT, 1.0, record=True, excluded_cpu=lambda: excluded[0])
    loop.begin(0.0)
    clock.work(0.009, cpu=0.0005)  # 8.5 ms blocked in the IMU read, 0.5 ms of work
    excluded[0] += 0.0001  # of which a stand-in's model took 0.1 ms
    loop.end(SimpleNamespace(read_wall_s=0.0085))
    assert loop.compute_s == pytest.approx(0.0005)
    assert loop.cpu_s == pytest.approx(0.0004)
    assert loop.samples == [(pytest.approx(0.0004), pytest.approx(0.0005))]
    message = loop.telemetry()
    assert message["compute_ms"] == pytest.approx(0.5) and message["missed"] == 0


def test_cpu_time_is_measured_only_when_recording(monkeypatch):
    clock = Clock(monkeypatch)
    calls = []
    monkeypatch.setattr(timing.time, "thread_time", lambda: calls.append(1) or clock.cpu)
    loop = LoopTiming(DT, 1.0)
    run_period(0.0, clock, loop, work=0.001)
    assert calls == [] and loop.cpu_s == 0.0 and "cpu_ms" not in loop.telemetry()


def test_a_loop_on_schedule_is_never_late(monkeypatch):
    clock = Clock(monkeypatch)
    loop = LoopTiming(DT, 1.0)
    for k in range(100):
        run_period(k * DT, clock, loop, work=0.002)
        clock.work(DT - 0.002)  # waits for the next sample
    assert loop.missed == 0 and loop.max_late_s == pytest.approx(0.0, abs=1e-12)
    assert loop.warning() is None


def test_an_overrun_counts_the_periods_it_missed_once(monkeypatch):
    clock = Clock(monkeypatch)
    loop = LoopTiming(DT, 1.0)
    run_period(0.0, clock, loop, work=0.001)
    clock.work(DT - 0.001)
    run_period(DT, clock, loop, work=0.025)  # 25 ms of work: two samples go by
    run_period(2 * DT, clock, loop, work=0.001)  # due at 20 ms, begins at 35 ms
    assert loop.missed == 1
    assert loop.telemetry()["late_ms"] == pytest.approx(15.0)
    warning = loop.warning()
    assert warning is not None and "missed 1 period" in warning
    assert loop.warning() is None  # once only
    # The schedule starts afresh: the robot stays one sample behind without more misses.
    clock.work(DT - 0.001)
    for k in range(3, 20):
        run_period(k * DT, clock, loop, work=0.001)
        clock.work(DT - 0.001)
    assert loop.missed == 1


def test_the_schedule_follows_the_rate(monkeypatch):
    clock = Clock(monkeypatch)
    loop = LoopTiming(DT, 4.0)  # a simulator at 4x: a period every 2.5 ms of wall time
    run_period(0.0, clock, loop, work=0.001)
    run_period(DT, clock, loop, work=0.001)  # 1 ms after the last began: 1.5 ms early
    assert loop.late_s == 0.0
    clock.work(0.004)
    run_period(2 * DT, clock, loop, work=0.001)  # due at 5 ms, begins at 6 ms
    assert loop.late_s == pytest.approx(0.001) and loop.missed == 0


def test_an_unpaced_loop_is_never_late(monkeypatch):
    clock = Clock(monkeypatch)
    loop = LoopTiming(DT, 0.0)
    run_period(0.0, clock, loop, work=0.001)
    clock.work(5.0)
    run_period(DT, clock, loop, work=0.001)
    assert loop.late_s == 0.0 and loop.missed == 0 and loop.samples is None
