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

EVENTS: dict[str, Spread] = {
    "shove.time_s": Spread(2.0, 20.0, "mid-lap, on any of task4's three laps (23.6 s nominal)"),
    "shove.impulse_ns": Spread(
        0.05, 0.2, "a hand's shove at speed; the hold test's pushes at rest are 0.2-0.4 N s"
    ),
    "shove.height_m": Spread(0.08, 0.16, "somewhere on the body, the axle at 0"),
    "shove.direction_rad": Spread(
        -0.3,
        0.3,
        "from behind or the front (half the draws each), up to 17 degrees off the "
        "heading: a sideways skid shows in no encoder, and the bench drives on odometry",
    ),
    "obstacle.time_s": Spread(3.0, 15.0, "within the first two laps"),
    "obstacle.radius_m": Spread(0.03, 0.06, "a box or a bottle put down"),
}
"""``--events``: each run also gets :data:`SHOVES` shoves and one obstacle drawn from these
ranges; the obstacle is put down on the plan's path where the robot should be
:data:`OBSTACLE_AHEAD_S` later, at least :data:`OBSTACLE_CLEAR_M` from every gate post."""
SHOVES = 2
OBSTACLE_AHEAD_S = 1.0
"""Seconds of the plan ahead of the event's time where the obstacle appears (about 1 m)."""
OBSTACLE_CLEAR_M = 0.35
"""Least distance from an obstacle put down to any gate post, m: the way around it stays open."""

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


def draw_events(seed: int, run: int, scenario, rows: np.ndarray) -> tuple[tuple, dict]:
    """Run ``run`` of ``seed``'s events (``--events``) on the plan whose trajectory is ``rows``
    (t, x, y, theta, v, omega), and the values drawn."""
    from balancebot.scenario.model import CircleObstacle
    from balancebot.scenario.world import Event, ObstacleAppears, Push

    rng = np.random.default_rng((seed, run, 1))
    drawn: dict[str, float] = {}
    events = []
    for k in range(SHOVES):
        v = {key: _draw(rng, f"shove.{key}") for key in _SHOVE_KEYS}
        if rng.uniform() < 0.5:
            v["direction_rad"] += math.pi
        events.append(Event(Push(v["impulse_ns"], v["height_m"], v["direction_rad"]), v["time_s"]))
        drawn.update({f"shove{k}.{key}": value for key, value in v.items()})
    t_ob = _draw(rng, "obstacle.time_s")
    radius = _draw(rng, "obstacle.radius_m")
    posts = np.array([p for g in scenario.gates for p in (g.left, g.right)], dtype=float)
    i = int(np.searchsorted(rows[:, 0], t_ob + OBSTACLE_AHEAD_S))
    for j in range(min(i, len(rows) - 1), len(rows)):
        xy = rows[j, 1:3]
        if len(posts) == 0 or np.min(np.hypot(*(posts - xy).T)) >= OBSTACLE_CLEAR_M:
            centre = (float(xy[0]), float(xy[1]))
            events.append(Event(ObstacleAppears(CircleObstacle(centre, radius)), t_ob))
            drawn.update({"obstacle.time_s": t_ob, "obstacle.radius_m": radius})
            drawn.update({"obstacle.x": centre[0], "obstacle.y": centre[1]})
            break
    return tuple(events), drawn


_SHOVE_KEYS = ("time_s", "impulse_ns", "height_m", "direction_rad")


def _draw(rng: np.random.Generator, key: str) -> float:
    spread = EVENTS[key]
    return float(rng.uniform(spread.lo, spread.hi))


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
    events: bool = False
    """Shoves and an obstacle drawn into the world (``--events``, :data:`EVENTS`), and the same
    world driven without them for the time lost."""


def run_job(job: RobustJob) -> dict:
    """Draw, plan, drive and score one world; the results file's record (docs/interface.md)."""
    from balancebot.controller.mission.options import TaskOptions, task_robot
    from balancebot.controller.sim.world import world_robot
    from balancebot.evaluation.gates_task import PLAN_MARGIN, plan_voltage
    from balancebot.evaluation.mission_drive import drive_mission, plan_request, timed_plan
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
    request = plan_request(scenario, volts, PLAN_MARGIN)
    plan = timed_plan(request)
    undisturbed, events = None, {}
    if job.events and job.run != "nominal":
        undisturbed = drive_mission(options, scenario, request, plan)
        rows = _rows(plan)
        extra, events = draw_events(job.seed, int(job.run), scenario, rows)
        world = World(world.name, "", world.robot, world.battery, (*world.events, *extra))
        options = TaskOptions(
            tracker="trajectory", robot=robot, world=world, seed=job.seed, controller=job.controller
        )
    result = drive_mission(options, scenario, request, plan)
    record = {
        "scenario": job.scenario,
        "seed": job.seed,
        "run": job.run,
        "controller": job.controller,
        "with_events": job.events,
        "outcome": outcome(result),
        "laps": result.laps_completed,
        "laps_requested": result.laps_requested,
        "time_s": result.mission_time_s,
        "planned_time_s": result.planned_time_s,
        "min_clearance_m": result.min_clearance_m,
        "fell": result.fell,
        "contact": result.contact,
        "plan_battery_v": volts,
        "min_battery_v": (result.battery or {}).get("min_battery_v"),
        "min_time_scale": (result.battery or {}).get("min_time_scale"),
        "min_effort_scale": (result.effort or {}).get("min_effort_scale"),
        "saturated_share": (result.effort or {}).get("saturated_share"),
        "replans": result.replan["replans"],
        "replans_used": result.replan["replans_used"],
        "replan_took_s": result.replan["replan_took_s"],
        "replan_compute_s": result.replan["replan_compute_s"],
        "replan_reasons": result.replan["replan_reasons"],
        "replan_refusals": result.replan["replan_refusals"],
        "events": result.events,
        "undisturbed_time_s": None if undisturbed is None else undisturbed.mission_time_s,
        "time_lost_s": None,
        "time_lost_per_event_s": None,
        "world": {**drawn, **events},
    }
    if undisturbed is not None and outcome(undisturbed) == "finished" and result.events:
        lost = result.mission_time_s - undisturbed.mission_time_s
        record["time_lost_s"] = lost
        record["time_lost_per_event_s"] = lost / len(result.events)
    record["wall_s"] = time.perf_counter() - began
    record["cpu_s"] = time.process_time() - cpu
    return record


def _rows(plan: dict) -> np.ndarray:
    from balancebot.interface.trajectory import from_wire

    return from_wire(plan["trajectory"]).rows()


def outcome(result) -> str:
    """One word for a run: a fall first, then a contact, then laps left undone."""
    if result.fell:
        return "fell"
    if result.contact:
        return "contact"
    return "finished" if result.ok else "incomplete"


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
        "p50_over_nominal": None,
        "lowest_battery_v": min((r["plan_battery_v"] for r in runs), default=None),
        "slowed_by_effort": sum((r.get("min_effort_scale") or 1.0) < 1.0 for r in runs),
        **replan_figures(runs),
        "run_wall_s": float(np.mean([r["wall_s"] for r in records])) if records else None,
        "run_cpu_s": float(np.mean([r["cpu_s"] for r in records])) if records else None,
    }
    if figures["time_p50_s"] is not None and nominal_time:
        figures["p50_over_nominal"] = figures["time_p50_s"] / nominal_time
    figures["targets_met"] = bool(
        runs
        and figures["finish_rate"] >= TARGETS["finish_rate"]
        and figures["falls"] == 0
        and figures["contacts"] == 0
        and ratio is not None
        and ratio <= TARGETS["p95_over_nominal"]
    )
    return figures


def replan_figures(runs: list[dict]) -> dict:
    """The replans over the runs: how many, how many were driven, the robot time each answer
    took and the planner's compute time (p50, p95, max, s), and the time lost per event
    against the same world undisturbed (``--events``; median and max, s)."""

    def spread(values: list[float]) -> dict | None:
        if not values:
            return None
        a = np.asarray(values, dtype=float)
        return {"p50": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": a.max()}

    lost = [r["time_lost_per_event_s"] for r in runs if r.get("time_lost_per_event_s") is not None]
    return {
        "replans": sum(r.get("replans", 0) for r in runs),
        "replans_used": sum(r.get("replans_used", 0) for r in runs),
        "runs_replanned": sum(r.get("replans", 0) > 0 for r in runs),
        "replan_took_s": spread([t for r in runs for t in r.get("replan_took_s", [])]),
        "replan_compute_s": spread([t for r in runs for t in r.get("replan_compute_s", [])]),
        "events_applied": sum(len(r.get("events", [])) for r in runs),
        "time_lost_per_event_s": spread(lost),
    }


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
