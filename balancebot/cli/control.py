"""``balancebot control SCENARIO``: the controller process. It asks the planning service for the
plan, drives it with the cascade and RTR (or pure pursuit) and publishes NS/robot/telemetry.

While it drives it publishes telemetry at 25 Hz of wall time and of robot time, obeys
NS/robot/cmd_vel (manual mode: the set-points replace the plan; deadman: back to zero 0.5 s
after the last message) and NS/robot/estop (disarm at once), and checks the service's health
every 0.5 s: when the service is lost it balances in place and says so, and drives on when the
service is back. The simulators start when the plan arrives, so a run is reproducible.
It fuses the poses on NS/robot/mocap (balancebot mocap, or the simulator's stand-in with
--mocap RATE) with its odometry, and says which pose it steers by (telemetry pose_source).
SIGINT or SIGTERM stops it: motors zeroed, the --log file finalised, exit status 0.

Every command, by hand or from the tracker, goes through a collision monitor on its way to the
cascade (--guard); gates are scored from the pose in every mode (gates_passed, laps,
lap_times_s, next_gate, wrong_way in the telemetry and the summary).

Exit status: 0 mission complete or stopped by a signal; 2 bad input, no service or no plan;
3 the robot fell, was estopped, touched a post or obstacle (contact) or crossed a gate the
wrong way.
"""

from __future__ import annotations

import math
from dataclasses import replace

from balancebot.cli.common import (
    CLEARANCE,
    LAPS,
    RATE,
    ROBOT_TIME,
    SEED,
    SPEED,
    WAIT,
    add_controller_argument,
    add_json_flag,
    bounded_float,
    emit_json,
    formatter,
)
from balancebot.cli.guard_args import add_guard_argument, guard_modes
from balancebot.cli.mocap_args import add_mocap_arguments, mocap_faults
from balancebot.cli.world_args import add_world_argument, world_from_args
from balancebot.cli.zenoh_args import add_zenoh_arguments, peer_config_from_args
from balancebot.controller.control.odometry import HEADING_SOURCES
from balancebot.controller.mission.options import TRACKERS, TaskOptions, task_robot
from balancebot.controller.node.process import NodeSetup, run_controller
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_request
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.interface.plan import OBJECTIVES, PLANNER_IDS
from balancebot.model.params import default_robot
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig

PLANTS = ("dynamic", "kinematic", "robot")
DEFAULT_MARGIN = 0.06
"""Metres added to each side of the footprint when planning: room for tracking error and the
odometry's drift over three laps (the score uses the true footprint)."""
MISSION_FAILED = 3


def register(sub) -> None:
    parser = sub.add_parser(
        "control",
        help="the controller process: fetch the plan from the service and drive it",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument("scenario", metavar="SCENARIO", help="a shipped scenario or a YAML file")
    parser.add_argument("--plant", choices=PLANTS, default="dynamic", help="what to drive")
    add_zenoh_arguments(
        parser,
        listen_help="Zenoh endpoint to listen on, repeatable (default: Zenoh's, a random TCP "
        "port on every interface, so teleop and viewers can reach this process)",
        connect_help="Zenoh endpoint to connect to, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT}, where `balancebot serve` listens)",
        default_mode=None,
    )
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key prefix")
    parser.add_argument("--planner", choices=PLANNER_IDS, default="astar", help="planner id")
    parser.add_argument(
        "--time-limit",
        type=bounded_float(0.0, plan_request.MAX_TIME_LIMIT_S, open_lo=True),
        default=5.0,
        metavar="S",
        help="the planner's time budget",
    )
    parser.add_argument(
        "--plan-timeout",
        type=WAIT,
        default=30.0,
        metavar="S",
        help="seconds to get the plan; requests without a reply are re-sent every second",
    )
    parser.add_argument(
        "--clearance",
        "--margin",
        dest="margin",
        type=CLEARANCE,
        default=DEFAULT_MARGIN,
        metavar="M",
        help="metres of room the plan keeps from obstacles where it fits, for tracking error "
        "(the planner's clearance_m; lowered to fit narrow gates)",
    )
    parser.add_argument(
        "--laps",
        type=LAPS,
        metavar="N",
        help="laps to drive (default: the scenario's)%(default).0s",
    )
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="time",
        help="what the plan minimises: time (a trajectory driven at speed) or length",
    )
    parser.add_argument(
        "--tracker",
        choices=TRACKERS,
        default=None,
        help="path tracker; when omitted trajectory for objective time, else rtr%(default).0s",
    )
    parser.add_argument("--speed", type=SPEED, default=0.6, metavar="V", help="cruise speed, m/s")
    parser.add_argument(
        "--heading",
        choices=HEADING_SOURCES,
        default="gyro",
        help="odometry heading source (the gyro keeps the heading over laps; the encoders "
        "over-read turns by 1 %% in the simulator, as on the report's robot)",
    )
    add_controller_argument(parser)
    parser.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    parser.add_argument(
        "--rate",
        type=RATE,
        default=1.0,
        metavar="R",
        help="simulated seconds per wall second (0: as fast as possible); the robot runs at 1",
    )
    parser.add_argument(
        "--manual",
        action="store_true",
        help="no plan: drive by cmd_vel only (balancebot teleop), balancing in place meanwhile",
    )
    parser.add_argument(
        "--max-time",
        type=ROBOT_TIME,
        metavar="S",
        help="stop after this many seconds of driving (robot time) if not done%(default).0s",
    )
    parser.add_argument(
        "--log", metavar="FILE.mcap", help="write the telemetry to an MCAP file%(default).0s"
    )
    add_guard_argument(parser)
    add_mocap_arguments(parser)
    add_world_argument(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _check(args) -> None:
    problems = [
        (args.rate < 0 or not math.isfinite(args.rate), "--rate must be >= 0", "--rate"),
        (args.plant == "robot" and args.rate != 1.0, "--rate is for the simulators", "--rate"),
        (not 0 < args.speed <= 1.5, "--speed must be in (0, 1.5] m/s", "--speed"),
        (args.laps is not None and args.laps < 1, "--laps must be at least 1", "--laps"),
        (not args.plan_timeout > 0, "--plan-timeout must be positive", "--plan-timeout"),
        (not args.time_limit > 0, "--time-limit must be positive", "--time-limit"),
        (not 0 <= args.margin <= 0.5, "--clearance must be in [0, 0.5] m", "--clearance"),
        (
            args.plant == "robot" and args.mocap is not None,
            "--mocap is the simulator's capture system; on the robot run `balancebot mocap`",
            "--mocap",
        ),
        (
            args.plant == "robot" and args.world is not None,
            "--world is for the simulated plants: the robot is the world",
            "--world",
        ),
        (
            args.max_time is not None and not args.max_time > 0,
            "--max-time must be positive",
            "--max-time",
        ),
    ]
    for bad, message, field in problems:
        if bad:
            raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, message, field)


def request_for(args, scenario) -> dict:
    """The plan request for ``scenario`` as loaded: a shipped scenario goes by name unless
    ``--laps`` changes it; the clearance travels as the planner's ``clearance_m`` option."""
    laps = args.laps if args.laps is not None else scenario.laps
    if args.scenario in catalog.names() and laps == scenario.laps:
        ref = args.scenario
    else:
        ref = replace(scenario, laps=laps).to_mapping()
    return plan_request.build_request(
        ref,
        planner=args.planner,
        time_limit_s=args.time_limit,
        seed=args.seed,
        clearance_m=args.margin or None,
        objective=args.objective,
    )


def _tracker(args) -> str:
    if args.tracker is not None:
        return args.tracker
    return "trajectory" if args.objective == "time" and not args.manual else "rtr"


def run(args) -> int:
    _check(args)
    # On the robot the schema only: the service checks the geometry when it plans (the
    # geometric checks need shapely, which the robot's install lacks).
    scenario = load_scenario(args.scenario, geometry=args.plant != "robot")
    request = None if args.manual else request_for(args, scenario)
    if args.laps is not None:
        scenario = replace(scenario, laps=args.laps)
    world = world_from_args(args)
    robot = task_robot() if args.plant != "robot" else default_robot()
    if world is not None:  # the simulators only (_check): the robot never loads them
        from balancebot.controller.sim.world import world_robot

        world.check_scenario(scenario)
        robot = world_robot(robot, world)
    options = TaskOptions(
        plant=args.plant if args.plant != "robot" else "dynamic",
        tracker=_tracker(args),
        heading=args.heading,
        seed=args.seed,
        speed=args.speed,
        robot=robot,
        world=world,
        controller=args.controller,
    )
    setup = NodeSetup(
        plant=args.plant,
        rate=args.rate,
        max_time_s=args.max_time,
        manual=args.manual,
        listen=args.listen,
        namespace=args.namespace,
        plan_timeout_s=args.plan_timeout,
        log_path=args.log,
        guard=guard_modes(args),
        mocap=mocap_faults(args),
    )
    config = peer_config_from_args(args, zenoh_listen_default=True)
    run_ = run_controller(scenario, options, setup, config, request)
    result = run_.summary(tracker=options.tracker)
    if args.json:
        emit_json(result)
    else:
        print(text_summary(result))
    return MISSION_FAILED if run_.failed else 0


def text_summary(result: dict) -> str:
    keys = (
        "state",
        "gates_passed",
        "laps",
        "next_gate",
        "wrong_way",
        "contact",
        "mission_time_s",
        "laps_completed",
        "laps_requested",
        "lap_times_s",
        "fell",
        "duration_s",
        "planned_length_m",
        "driven_length_m",
        "min_clearance_m",
        "max_abs_pitch",
        "odometry_drift_m",
    )
    lines = [f"balancebot control: {result['scenario']} on the {result['plant']} plant"]
    for key in keys:
        value = result.get(key)
        if isinstance(value, float):
            value = f"{value:.3f}"
        elif isinstance(value, list):
            value = ", ".join(f"{v:.1f}" for v in value) or "-"
        lines.append(f"  {key:<18} {value}")
    return "\n".join(lines)
