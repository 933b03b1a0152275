"""``balancebot bench robust``: one mission driven in many worlds that differ from the model.

Each run ``i`` of seed ``K`` draws a world from :data:`DISTRIBUTION` with
``numpy.random.default_rng((K, i))`` (so any run can be redone alone, in any order, on any
machine), plans the scenario in-process for the voltage that world's robot reads at rest, drives
it on the dynamic simulator with the trajectory tracker (battery watch and world events on, as
``balancebot task gates --world``) and records the outcome. The nominal world (the task robot,
ideal 11.1 V supply) is run once as the reference time (run ``"nominal"``).

The distribution (docs/interface.md, "bench robust"): each parameter uniform in its range, for
the reason given; ROB550 spreads from research/balancing-robot.md where it has them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from balancebot.scenario.world import BatterySpec, MotorDeviation, RobotDeviation, World


@dataclass(frozen=True)
class Spread:
    """A parameter drawn uniformly in ``[lo, hi]``, and why that range."""

    lo: float
    hi: float
    why: str


DISTRIBUTION: dict[str, Spread] = {
    "battery.initial_voltage": Spread(
        9.9, 12.6, "3-cell LiPo from full (4.2 V a cell) to late in a run (3.3 V a cell)"
    ),
    "battery.internal_resistance": Spread(
        0.05, 0.3, "tens of milliohms a cell for a small pack, more when cold or old (x 3 cells)"
    ),
    "robot.body_mass_scale": Spread(
        0.95, 1.2, "Team 5 weighed 1.089 kg, LQR.m 1.112 kg; markers, a bigger pack: +20 %"
    ),
    "robot.com_height_scale": Spread(0.9, 1.25, "where the pack and the board sit: +-1 cm of 8.4"),
    "robot.pitch_inertia_scale": Spread(
        0.8, 1.25, "bifilar measurements differ between teams by tens of per cent"
    ),
    "robot.yaw_inertia_scale": Spread(0.8, 1.25, "Team 5 Jzz 0.0043, Team 8 0.0068 kg m^2"),
    "robot.left_motor.resistance_scale": Spread(
        0.9, 1.2, "Team 8 measured 5.5-7 ohm; report Table 1 4.7 and 5.5 ohm (+ warm windings)"
    ),
    "robot.right_motor.resistance_scale": Spread(0.9, 1.2, "as the left motor, drawn alone"),
    "robot.left_motor.torque_constant_scale": Spread(
        0.88, 1.05, "Team 5 K 0.2274 / 0.2231 (2 %); worn magnets and gearboxes lose more"
    ),
    "robot.right_motor.torque_constant_scale": Spread(0.88, 1.05, "as the left motor"),
    "robot.gearbox_friction_scale": Spread(0.5, 2.0, "Team 5's b = 0.0004 only: assumed"),
    "robot.wheel_diameter_mismatch": Spread(-0.01, 0.01, "Team 5's UMBmark E_d = 1.01"),
    "robot.turn_slip": Spread(0.0, 0.04, "scrub on turns; the report blames slip at vertices"),
    "robot.gyro_bias_yaw": Spread(-0.003, 0.003, "MPU9250 residual bias, about 0.17 deg/s"),
    "robot.imu_mount_offset": Spread(-0.05, 0.08, "the board's tilt on its standoffs (3 deg)"),
    "robot.sensor_latency_s": Spread(0.0, 0.01, "a DMP sample up to one period old"),
}
"""Each world parameter's range and why (the bench's documented distribution)."""

OUTCOMES = ("finished", "fell", "contact", "incomplete")


def draw_world(seed: int, run: int) -> tuple[World, dict[str, float]]:
    """Run ``run`` of ``seed``'s world, and the values drawn (keys of :data:`DISTRIBUTION`)."""
    rng = np.random.default_rng((seed, run))
    v = {k: float(rng.uniform(s.lo, s.hi)) for k, s in DISTRIBUTION.items()}
    v["robot.sensor_latency_s"] = 0.01 if v["robot.sensor_latency_s"] >= 0.005 else 0.0
    side = {
        s: MotorDeviation(
            v[f"robot.{s}_motor.resistance_scale"], v[f"robot.{s}_motor.torque_constant_scale"]
        )
        for s in ("left", "right")
    }
    robot = RobotDeviation(
        body_mass_scale=v["robot.body_mass_scale"],
        com_height_scale=v["robot.com_height_scale"],
        pitch_inertia_scale=v["robot.pitch_inertia_scale"],
        yaw_inertia_scale=v["robot.yaw_inertia_scale"],
        left_motor=side["left"],
        right_motor=side["right"],
        gearbox_friction_scale=v["robot.gearbox_friction_scale"],
        wheel_diameter_mismatch=v["robot.wheel_diameter_mismatch"],
        turn_slip=v["robot.turn_slip"],
        gyro_bias_yaw=v["robot.gyro_bias_yaw"],
        imu_mount_offset=v["robot.imu_mount_offset"],
        sensor_latency_s=v["robot.sensor_latency_s"],
    )
    battery = BatterySpec(v["battery.initial_voltage"], v["battery.internal_resistance"])
    return World(f"robust-{seed}-{run}", "", robot, battery), v


@dataclass(frozen=True)
class RobustJob:
    """One run to do: picklable, so processes and Dask workers take it as it is."""

    scenario: str
    seed: int
    run: int | str
    """The run's index, or ``"nominal"`` for the reference world."""
    extra: World | None = None
    """A world file applied on top of every drawn one (``--world``: its events, say)."""
    controller: str = "cascade"
    """The balance controller (``cascade`` or ``lqr``)."""


def run_job(job: RobustJob) -> dict:
    """Draw, plan, drive and score one world; the results file's record (docs/interface.md)."""
    from balancebot.controller.mission.options import TaskOptions, task_robot
    from balancebot.controller.sim.world import world_robot
    from balancebot.evaluation.gates_task import plan_gates, plan_voltage, run_gates
    from balancebot.scenario.loader import load_scenario

    began, cpu = time.perf_counter(), time.process_time()
    if job.run == "nominal":
        world, drawn = None, {}
    else:
        world, drawn = draw_world(job.seed, int(job.run))
        if job.extra is not None:
            world = World(world.name, "", world.robot, world.battery, job.extra.events)
    robot = world_robot(task_robot(), world)
    options = TaskOptions(
        tracker="trajectory", robot=robot, world=world, seed=job.seed, controller=job.controller
    )
    scenario = load_scenario(job.scenario)
    volts = plan_voltage(options)
    plan, margin = plan_gates(scenario, battery_v=volts)
    result = run_gates(options, scenario, plan, margin)
    return {
        "scenario": job.scenario,
        "seed": job.seed,
        "run": job.run,
        "controller": job.controller,
        "outcome": outcome(result),
        "laps": result.laps_completed,
        "laps_requested": result.laps_requested,
        "time_s": result.duration_s,
        "planned_time_s": result.planned_time_s,
        "min_clearance_m": result.min_clearance_m,
        "fell": result.fell,
        "contact": result.contact,
        "plan_battery_v": volts,
        "min_battery_v": (result.battery or {}).get("min_battery_v"),
        "min_time_scale": (result.battery or {}).get("min_time_scale"),
        "world": drawn,
        "wall_s": time.perf_counter() - began,
        "cpu_s": time.process_time() - cpu,
    }


def outcome(result) -> str:
    """One word for a run: a fall first, then a contact, then laps left undone."""
    if result.fell:
        return "fell"
    if result.contact:
        return "contact"
    return "finished" if result.laps_completed >= result.laps_requested else "incomplete"


TARGETS = {"finish_rate": 0.99, "falls": 0, "contacts": 0, "p95_over_nominal": 1.15}
"""Issue 24's targets for task4-gates-3laps (``summary``'s ``targets_met``)."""


def summary(records: list[dict]) -> dict:
    """The bench's figures over the drawn runs, against the nominal run's time."""
    runs = [r for r in records if r["run"] != "nominal"]
    nominal = next((r for r in records if r["run"] == "nominal"), None)
    finished = [r for r in runs if r["outcome"] == "finished"]
    times = np.array([r["time_s"] for r in finished], dtype=float)
    nominal_time = None if nominal is None else nominal["time_s"]
    p95 = float(np.percentile(times, 95)) if len(times) else None
    ratio = None if p95 is None or not nominal_time else p95 / nominal_time
    clearances = [r["min_clearance_m"] for r in runs if math.isfinite(r["min_clearance_m"])]
    figures = {
        "runs": len(runs),
        "finished": len(finished),
        "finish_rate": len(finished) / len(runs) if runs else 0.0,
        "falls": sum(r["fell"] for r in runs),
        "contacts": sum(r["contact"] for r in runs),
        "outcomes": {k: sum(r["outcome"] == k for r in runs) for k in OUTCOMES},
        "nominal_time_s": nominal_time,
        "time_p50_s": float(np.percentile(times, 50)) if len(times) else None,
        "time_p95_s": p95,
        "time_max_s": float(times.max()) if len(times) else None,
        "p95_over_nominal": ratio,
        "least_clearance_m": min(clearances) if clearances else None,
        "lowest_battery_v": min((r["plan_battery_v"] for r in runs), default=None),
        "run_wall_s": float(np.mean([r["wall_s"] for r in records])) if records else None,
        "run_cpu_s": float(np.mean([r["cpu_s"] for r in records])) if records else None,
    }
    figures["targets_met"] = bool(
        runs
        and figures["finish_rate"] >= TARGETS["finish_rate"]
        and figures["falls"] == 0
        and figures["contacts"] == 0
        and ratio is not None
        and ratio <= TARGETS["p95_over_nominal"]
    )
    return figures


def save_plot(records: list[dict], path) -> None:
    """Mission time against the initial battery voltage, coloured by outcome; and the times'
    histogram against the nominal's and the 1.15 x target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in records if r["run"] != "nominal"]
    nominal = next((r["time_s"] for r in records if r["run"] == "nominal"), None)
    colours = {"finished": "tab:green", "fell": "tab:red", "contact": "tab:orange"}
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind in OUTCOMES:
        sel = [r for r in runs if r["outcome"] == kind]
        if sel:
            volts = [r["world"]["battery.initial_voltage"] for r in sel]
            left.scatter(
                volts,
                [r["time_s"] for r in sel],
                s=14,
                label=f"{kind} ({len(sel)})",
                color=colours.get(kind, "tab:gray"),
            )
    finished = [r["time_s"] for r in runs if r["outcome"] == "finished"]
    right.hist(finished, bins=20, color="tab:green", alpha=0.7)
    for axis in (left, right):
        if nominal:
            line = axis.axhline if axis is left else axis.axvline
            line(nominal, color="k", lw=1, label="nominal")
            line(1.15 * nominal, color="tab:red", lw=1, ls="--", label="1.15 x nominal")
    left.set(xlabel="initial battery voltage, V", ylabel="mission time, s")
    right.set(xlabel="mission time of finished runs, s", ylabel="runs")
    left.legend(fontsize=8)
    right.legend(fontsize=8)
    fig.suptitle(f"bench robust: {runs[0]['scenario'] if runs else ''}, {len(runs)} worlds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
