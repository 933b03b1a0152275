"""A world file (``balancebot/scenario/world.py``) applied to the simulator.

:func:`world_robot` turns a world's ``robot:`` and ``battery:`` sections into the
:class:`RobotParams` the plants simulate. Everything a world names is modelled:

- body mass, centre-of-mass height, pitch, roll and yaw inertias: ``BodyParams`` (the dynamic
  plant's mechanics; the kinematic plant has none and ignores them);
- each motor's R and K, the gearbox friction: ``MotorParams`` (dynamic plant);
- wheel-diameter mismatch, turn slip, random slip: ``SimParams`` (encoders; both plants);
- IMU gyro biases and mounting offset: ``ImuParams``; sensor latency: ``SimParams`` (the
  dynamic plant hands the controller samples that many control periods old);
- the battery: ``RobotParams.battery`` (dynamic plant: the voltage sags with the current and
  the charge drawn; kinematic plant: reads its initial voltage).

:class:`WorldEvents` applies ``events:`` while a mission is driven, at their time or when the
true path passes their gate, and records each: a push (``DynamicPlant.apply_push``), an
obstacle that appears (where the world says, or on the path ahead of the robot's true
position) and a gate that moves (a named one, or the next on the true path) in the true world,
which the score measures clearance against from then on, and a motion-capture dropout (the
simulated capture system, when the mission steers by it). The controller learns of a changed
world at once, as if it had been published on NS/arena/update (``controller/node/process.py``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from balancebot.model.params import BatteryParams, RobotParams
from balancebot.scenario.model import CircleObstacle, GateSpec, Scenario
from balancebot.scenario.world import (
    NEXT_GATE,
    Event,
    GateMoves,
    MocapDropout,
    ObstacleAhead,
    ObstacleAppears,
    Push,
    World,
)


def world_robot(robot: RobotParams, world: World | None) -> RobotParams:
    """``robot`` as ``world`` makes it (None: unchanged)."""
    if world is None:
        return robot
    d = world.robot
    b = robot.body
    body = replace(
        b,
        body_mass=b.body_mass * d.body_mass_scale,
        com_height=b.com_height * d.com_height_scale,
        pitch_inertia=b.pitch_inertia * d.pitch_inertia_scale,
        roll_inertia=b.roll_inertia * d.roll_inertia_scale,
        yaw_inertia=b.yaw_inertia * d.yaw_inertia_scale,
    )

    def motor(m, dev):
        return replace(
            m,
            resistance=m.resistance * dev.resistance_scale,
            torque_constant=m.torque_constant * dev.torque_constant_scale,
            viscous_friction=m.viscous_friction * d.gearbox_friction_scale,
        )

    sim = robot.sim
    sim = replace(
        sim,
        diameter_mismatch=_keep(d.wheel_diameter_mismatch, sim.diameter_mismatch),
        turn_slip=_keep(d.turn_slip, sim.turn_slip),
        slip_noise_std=_keep(d.slip_noise, sim.slip_noise_std),
        sensor_latency_s=d.sensor_latency_s,
    )
    imu = replace(
        robot.imu,
        gyro_bias_pitch=d.gyro_bias_pitch,
        gyro_bias_yaw=d.gyro_bias_yaw,
        mount_offset=_keep(d.imu_mount_offset, robot.imu.mount_offset),
    )
    battery = robot.battery
    if world.battery is not None:
        spec = world.battery
        given = {
            k: v
            for k, v in (
                ("internal_resistance", spec.internal_resistance),
                ("capacity_ah", spec.capacity_ah),
            )
            if v is not None
        }
        battery = BatteryParams(initial_voltage=spec.initial_voltage, **given)
    return replace(
        robot,
        left=motor(robot.left, d.left_motor),
        right=motor(robot.right, d.right_motor),
        body=body,
        sim=sim,
        imu=imu,
        battery=battery,
    )


def _keep(value, default):
    return default if value is None else value


class WorldEvents:
    """Applies a world's events to a rig driving ``scenario``; :attr:`applied` records them and
    :attr:`scenario` is the true world now (obstacles appeared, gates moved)."""

    def __init__(self, world: World | None, scenario: Scenario, on_change=None) -> None:
        """``on_change(scenario)`` is told each new true world (a mission's metrics)."""
        self.events: tuple[Event, ...] = () if world is None else world.events
        self._on_change = on_change
        self.scenario = scenario
        self.applied: list[dict] = []
        self.changes: list[tuple[float, Scenario]] = []
        """(time, the true world from then on) for each obstacle or gate change."""
        self._done = [False] * len(self.events)
        self._met: list[float | None] = [None] * len(self.events)
        self._path = None
        self._scorer = None
        if any(e.gate is not None or e.passed or _next_gate(e.what) for e in self.events):
            from balancebot.controller.mission.gate_scoring import GateScorer

            self._scorer = GateScorer.for_scenario(scenario)

    def update(self, rig, t: float, path=None) -> None:
        """Apply the events due at mission time ``t`` (s), the rig's truth having moved.
        ``path()``: the path the robot is driving, (n, 2) m from near its pose on (None: not
        driving a path; an obstacle ahead then goes straight along the true heading)."""
        if not self.events:
            return
        self._path = path
        truth = rig.truth
        passes = 0
        if self._scorer is not None and truth is not None:
            before = self._scorer.gates_passed
            self._scorer.update(t, truth.x, truth.y)
            passes = self._scorer.gates_passed - before
        for i, event in enumerate(self.events):
            if self._done[i]:
                continue
            if self._met[i] is None and self._due(event, t, passes):
                self._met[i] = t  # its gate or count came: due after_s from now
            if self._met[i] is None or t < self._met[i] + event.after_s - 1e-9:
                continue
            self._done[i] = True
            self.applied.append({"t": t, "kind": event.kind, **self._apply(event.what, rig, t)})

    def _due(self, event: Event, t: float, passes: int) -> bool:
        if event.time_s is not None:
            return t >= event.time_s - 1e-9
        if self._scorer is None or passes == 0:
            return False
        if event.passed is not None:
            return self._scorer.gates_passed >= event.passed
        n = len(self.scenario.gates)
        index = next(k for k, g in enumerate(self.scenario.gates) if g.name == event.gate)
        # The pass just counted: gates_passed - 1, lap by lap in the scenario's order.
        done = self._scorer.gates_passed - 1
        return done == (event.lap - 1) * n + index

    def _apply(self, what, rig, t: float) -> dict:
        if isinstance(what, Push):
            plant = rig.plant
            if hasattr(plant, "apply_push"):
                plant.apply_push(what.impulse_ns, what.height_m, what.direction_rad)
                return {"applied": True}
            return {"applied": False, "why": "the kinematic plant has no body to push"}
        if isinstance(what, ObstacleAppears):
            scenario = replace(self.scenario, obstacles=(*self.scenario.obstacles, what.obstacle))
            return self._change(t, scenario)
        if isinstance(what, ObstacleAhead):
            center = self._ahead(rig, what.distance_m)
            obstacle = CircleObstacle(center, what.radius)
            scenario = replace(self.scenario, obstacles=(*self.scenario.obstacles, obstacle))
            return {**self._change(t, scenario), "center": list(center)}
        if isinstance(what, GateMoves):
            dx, dy = what.offset
            name = what.gate
            if name == NEXT_GATE:
                gates = self.scenario.gates
                name = gates[self._scorer.next_index % len(gates)].name
            gates = tuple(_moved(g, dx, dy) if g.name == name else g for g in self.scenario.gates)
            return {**self._change(t, replace(self.scenario, gates=gates)), "gate": name}
        assert isinstance(what, MocapDropout)
        standin = getattr(rig.estimator, "standin", None)
        if standin is None:
            return {"applied": False, "why": "the mission does not steer by motion capture"}
        standin.black_out(rig.t, what.duration_s)
        return {"applied": True}

    def _ahead(self, rig, distance: float) -> tuple[float, float]:
        """The point ``distance`` m along the path ahead of the robot's true position."""
        truth = rig.truth
        here = np.array([truth.x, truth.y])
        path = None if self._path is None else np.asarray(self._path(), dtype=float)
        if path is None or len(path) < 2:
            heading = np.array([np.cos(truth.theta), np.sin(truth.theta)])
            return tuple(float(c) for c in here + distance * heading)
        points = np.vstack([here, path])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
        if s[-1] < distance:  # the path ends sooner: on along its last direction
            last = points[-1] - points[-2]
            last = last / max(float(np.hypot(*last)), 1e-9)
            return tuple(float(c) for c in points[-1] + (distance - s[-1]) * last)
        return tuple(float(np.interp(distance, s, points[:, k])) for k in (0, 1))

    def _change(self, t: float, scenario: Scenario) -> dict:
        self.scenario = scenario
        self.changes.append((t, scenario))
        if self._on_change is not None:
            self._on_change(scenario)
        return {"applied": True}


def _next_gate(what) -> bool:
    return isinstance(what, GateMoves) and what.gate == NEXT_GATE


def _moved(gate: GateSpec, dx: float, dy: float) -> GateSpec:
    left, right = np.add(gate.left, (dx, dy)), np.add(gate.right, (dx, dy))
    return replace(
        gate, left=(float(left[0]), float(left[1])), right=(float(right[0]), float(right[1]))
    )
