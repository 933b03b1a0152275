"""``balancebot task square|line|gates``: the report's tasks 1, 2 and 4 in simulation, scored."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from balancebot.cli.common import (
    CLEARANCE,
    LAPS,
    SEED,
    SPEED,
    add_controller_argument,
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.cli.guard_args import add_guard_argument, guard_modes
from balancebot.cli.mocap_args import add_mocap_arguments, mocap_faults
from balancebot.cli.world_args import add_world_argument, refuse_gate_events, world_from_args
from balancebot.controller.control.gains import load_profile
from balancebot.controller.control.odometry import HEADING_SOURCES
from balancebot.controller.mission.options import TRACKERS, TaskOptions, task_robot
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.experiments import PLANTS
from balancebot.evaluation.gates_task import (
    PLAN_MARGIN,
    plan_gates,
    plan_voltage,
    run_gates,
    trajectory_rows,
)
from balancebot.evaluation.plots import plot_trajectory
from balancebot.evaluation.pushes import HOLDS, SCHEDULES
from balancebot.evaluation.tasks import (
    LINE_OPTIONS,
    post_disks,
    run_line,
    run_square,
    run_umbmark,
)
from balancebot.interface.plan import OBJECTIVES

TASKS = ("square", "line", "gates", "umbmark", "hold")
MISSION_FAILED = 3
"""Exit status of a task that did not succeed (a fall, a contact, laps left undone)."""


def register(sub) -> None:
    parser = sub.add_parser(
        "task",
        help="the report's tasks 1, 2 and 4 in simulation, scored",
        description="square: task 1, a 1 m square driven LAPS times by RTR on odometry, scored "
        "by truth - odometry (Table 4). line: task 2, LENGTH m straight and stop. gates: task "
        "4, plan SCENARIO in-process and drive it; laps the true path completes and its "
        "minimum clearance to the posts. umbmark: calibrate the odometry's wheel diameters "
        "and base from CW and CCW squares (Borenstein & Feng), PASSES times. With --mocap, "
        "the trackers steer by odometry fused with the simulator's motion capture, and square "
        "and gates report mean_diff (truth - that pose), mean_diff_odometry (odometry alone) "
        "and final_pose_error_m. hold: ROB550's hold test on the dynamic simulator: SECONDS at "
        "the mark while random pushes (RATE per second on average, seeded) shove it; the "
        "largest distance from the mark, within 10 cm or not, time off balance.",
        formatter_class=formatter,
    )
    parser.add_argument("task", choices=TASKS, metavar="TASK", help=" | ".join(TASKS))
    parser.add_argument("--plant", choices=PLANTS, default="dynamic", help="simulator")
    parser.add_argument(
        "--tracker",
        choices=TRACKERS,
        default=None,
        help="path follower; when omitted: trajectory for gates with objective time, "
        "pursuit for line, rtr otherwise",
    )
    parser.add_argument(
        "--heading", choices=HEADING_SOURCES, default="gyrodometry", help="odometry heading source"
    )
    parser.add_argument(
        "--speed",
        type=SPEED,
        default=None,
        metavar="M/S",
        help="cruise speed; when omitted 0.6, or 1.35 for line",
    )
    parser.add_argument(
        "--gains",
        default="default",
        metavar="NAME|FILE",
        help="gain profile name or a JSON file from 'balancebot tune --save'",
    )
    add_controller_argument(parser)
    parser.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    parser.add_argument(
        "--laps",
        type=LAPS,
        default=None,
        metavar="N",
        help="laps; when omitted 4 for square, the scenario's for gates",
    )
    parser.add_argument(
        "--length",
        type=bounded_float(0.0, 100.0, open_lo=True),
        default=11.0,
        metavar="M",
        help="line length",
    )
    parser.add_argument(
        "--scenario",
        default="task4-gates-3laps",
        metavar="SCENARIO",
        help="gates: a YAML path or a shipped scenario name",
    )
    parser.add_argument("--planner", default="astar", metavar="P", help="gates: planner id")
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="time",
        help="gates: time (the fastest trajectory, driven by the trajectory tracker) or length "
        "(the shortest path)",
    )
    parser.add_argument(
        "--margin",
        type=CLEARANCE,
        default=PLAN_MARGIN,
        metavar="M",
        help="gates: tracking margin the plan keeps from the posts",
    )
    add_guard_argument(parser)
    parser.add_argument(
        "--passes",
        type=bounded_int(1, 20),
        default=2,
        metavar="N",
        help="umbmark: calibration passes (each drives one CW and one CCW lap)",
    )
    parser.add_argument(
        "--plot-dir",
        metavar="DIR",
        help="write TASK.png (truth vs odometry, like the report's Fig. 8)",
    )
    parser.add_argument(
        "--seconds",
        type=bounded_float(0.1, 600.0),
        default=20.0,
        metavar="S",
        help="hold: seconds at the mark",
    )
    parser.add_argument(
        "--pushes",
        type=bounded_float(0.0, 10.0),
        default=0.5,
        metavar="RATE",
        help="hold: pushes per second on average (0.5: one every 2 s)",
    )
    parser.add_argument(
        "--schedule",
        choices=SCHEDULES,
        default="paced",
        help="hold: paced (gaps 0.5-1.5 times the mean) or poisson (exponential gaps, bursts)",
    )
    parser.add_argument(
        "--push-min",
        type=bounded_float(0.0, 10.0),
        default=0.2,
        metavar="NS",
        help="hold: smallest push, N s",
    )
    parser.add_argument(
        "--push-max",
        type=bounded_float(0.0, 10.0),
        default=0.4,
        metavar="NS",
        help="hold: largest push, N s",
    )
    parser.add_argument(
        "--push-height",
        type=bounded_float(0.0, 1.0),
        default=0.0844,
        metavar="M",
        help="hold: height of the pushes above the axle, m (default: the centre of mass)",
    )
    parser.add_argument(
        "--hold",
        choices=HOLDS,
        default="auto",
        help="hold: how the mark is held: pose (the runner's position loop), zero "
        "(references zero), auto (zero for lqr, pose for cascade)",
    )
    add_mocap_arguments(parser)
    add_world_argument(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _options(args: argparse.Namespace) -> TaskOptions:
    if args.speed is not None and args.speed <= 0.0:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--speed must be positive", "speed")
    if args.laps is not None and args.laps < 1:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--laps must be at least 1", "laps")
    defaults = LINE_OPTIONS if args.task == "line" else {"tracker": "rtr", "speed": 0.6}
    if args.task == "gates" and args.objective == "time":
        defaults = {**defaults, "tracker": "trajectory"}
    if args.task != "gates" and args.tracker == "trajectory":
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "--tracker trajectory follows a planned trajectory: task gates only",
            "tracker",
        )
    from balancebot.controller.sim.world import world_robot

    world = world_from_args(args)
    if args.task != "gates":
        refuse_gate_events(world, args.task)
    return TaskOptions(
        plant=args.plant,
        tracker=args.tracker or defaults["tracker"],
        heading=args.heading,
        seed=args.seed,
        speed=args.speed or defaults["speed"],
        profile=load_profile(args.gains),
        robot=world_robot(task_robot(), world),
        mocap=mocap_faults(args),
        world=world,
        controller=args.controller,
    )


def _plot(args, result, title: str, scenario=None, plan=None) -> None:
    if not args.plot_dir:
        return
    out = Path(args.plot_dir) / f"{args.task}.png"
    plan_xy = None if plan is None else np.array([(w.x, w.y) for w in plan.waypoints])
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        disks = None if scenario is None else post_disks(scenario)
        plot_trajectory(result.drive.rig.trace, str(out), title, disks, plan_xy)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {out}: {exc.strerror or exc}", "plot_dir"
        ) from None
    info(f"wrote {out}")


def _square(args, options: TaskOptions) -> dict:
    result = run_square(options, laps=args.laps or 4)
    _plot(args, result, f"task 1: square x{args.laps or 4} ({options.plant}, {options.tracker})")
    obj = result.to_json()
    if not args.json:
        d, e = result.mean_diff, result.final_error
        print(
            f"square: {result.laps} laps in {result.duration_s:.1f} s, fell={result.fell}, "
            f"{result.realtime_factor:.0f}x real time"
        )
        print(f"  mean truth - {result.pose['pose_source']:<9} " + _xyt(d))
        print(f"  final error            {_xyt(e)}")
        if options.mocap is not None:
            print(f"  mean truth - odometry  {_xyt(result.pose['mean_diff_odometry'].values())}")
    return obj


def _xyt(d) -> str:
    x, y, theta = d
    return f"x {x:+.4f} m  y {y:+.4f} m  theta {theta:+.4f} rad"


def _line(args, options: TaskOptions) -> dict:
    if args.length <= 0.0:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--length must be positive", "length")
    result = run_line(options, length=args.length)
    _plot(args, result, f"task 2: {args.length:g} m line ({options.plant}, {options.tracker})")
    if not args.json:
        print(
            f"line: {result.distance_m:.3f} m (true) in {result.duration_s:.2f} s, lateral "
            f"error {100 * result.lateral_error_m:.1f} cm, fell={result.fell}, "
            f"{result.realtime_factor:.0f}x real time"
        )
    return result.to_json()


def _gates(args, options: TaskOptions) -> dict:
    from balancebot.scenario.loader import load_scenario

    scenario = load_scenario(args.scenario)
    if args.laps:
        scenario = replace(scenario, laps=args.laps)
    if args.margin < 0.0:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--margin must be >= 0", "margin")
    if options.world is not None:
        options.world.check_scenario(scenario)
    volts = plan_voltage(options)
    plan, margin = plan_gates(
        scenario,
        args.planner,
        margin=args.margin,
        seed=args.seed,
        objective=args.objective,
        battery_v=volts,
    )
    info(
        f"planned {plan.length_m:.2f} m, {len(plan.waypoints)} waypoints with {plan.planner}, "
        f"{100 * margin:.1f} cm tracking margin, limits for {volts:.2f} V"
    )
    result = run_gates(options, scenario, plan, margin, guard_modes(args))
    title = f"task 4: {scenario.name} ({options.plant}, {options.tracker})"
    _plot(args, result, title, scenario, plan)
    _speed_plot(args, result, scenario, plan, title)
    if not args.json:
        print(
            f"gates: {result.laps_completed}/{scenario.laps} laps in {result.duration_s:.1f} "
            f"s (planned {result.planned_time_s or 0:.1f} s), min clearance "
            f"{100 * result.min_clearance_m:.1f} cm, contact={result.contact}, "
            f"wrong_way={result.wrong_way}, fell={result.fell}, "
            f"{result.realtime_factor:.0f}x real time"
        )
        if options.mocap is not None:
            pose = result.pose
            print(f"  mean truth - fused     {_xyt(pose['mean_diff'].values())}")
            print(f"  mean truth - odometry  {_xyt(pose['mean_diff_odometry'].values())}")
            print(f"  final pose error       {1000 * pose['final_pose_error_m']:.1f} mm")
    return result.to_json()


def _speed_plot(args, result, scenario, plan, title: str) -> None:
    """``gates-speed.png``: the true path coloured by speed, and speed against time."""
    if not args.plot_dir:
        return
    from balancebot.geometry.speed_plot import save_speed_plot

    trace = result.drive.rig.trace
    truth = trace.array("truth")
    driven = np.column_stack([np.asarray(trace.t), truth[:, 0], truth[:, 1], truth[:, 4]])
    out = Path(args.plot_dir) / "gates-speed.png"
    try:
        save_speed_plot(scenario, driven, trajectory_rows(plan), out, title)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {out}: {exc.strerror or exc}", "plot_dir"
        ) from None
    info(f"wrote {out}")


def _umbmark(args, options: TaskOptions) -> dict:
    if args.passes < 1:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--passes must be at least 1", "passes")
    history = run_umbmark(options, passes=args.passes)
    final = history[-1].params
    if not args.json:
        for k, h in enumerate(history, 1):
            print(f"pass {k}: E_max,syst {h.e_max_syst:.4f} m, E_d {h.e_d:.5f}, E_b {h.e_b:.5f}")
        print(
            f"calibrated: D_L {1000 * final.wheel_diameter_left:.3f} mm, D_R "
            f"{1000 * final.wheel_diameter_right:.3f} mm, b {1000 * final.wheel_base:.3f} mm"
        )
    return {
        "ok": True,
        "task": "umbmark",
        "passes": [h.to_json() for h in history],
        "wheel_diameter_left": final.wheel_diameter_left,
        "wheel_diameter_right": final.wheel_diameter_right,
        "wheel_base": final.wheel_base,
    }


def _hold(args, options: TaskOptions) -> dict:
    from balancebot.evaluation.pushes import HoldOptions, run_hold

    if args.push_min > args.push_max:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--push-min must not exceed --push-max", "push_min"
        )
    if options.plant != "dynamic":
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "the hold test needs --plant dynamic (pushes)", "plant"
        )
    hold = HoldOptions(
        seconds=args.seconds,
        rate=args.pushes,
        impulse_range=(args.push_min, args.push_max),
        height_m=args.push_height,
        seed=args.seed,
        hold=args.hold,
        schedule=args.schedule,
    )
    result = run_hold(hold, options.controller, options.profile)
    if not args.json:
        print(
            f"hold ({options.controller}): {len(result.pushes)} pushes in {args.seconds:g} s, "
            f"at most {100 * result.max_distance_m:.1f} cm from the mark (limit "
            f"{100 * hold.limit_m:g} cm), fell={result.fell}, off balance "
            f"{result.off_balance_s:.2f} s: {'PASS' if result.within_limit else 'FAIL'}"
        )
    return result.to_json()


def run(args: argparse.Namespace) -> int:
    options = _options(args)
    tasks = {
        "square": _square,
        "line": _line,
        "gates": _gates,
        "umbmark": _umbmark,
        "hold": _hold,
    }
    obj = tasks[args.task](args, options)
    if args.json:
        emit_json(obj)
    return 0 if obj["ok"] else MISSION_FAILED
