"""``balancebot mocap``: a motion-capture system's rigid body on NS/robot/mocap (docs/interface.md,
"External pose").

Connects to the capture system with the motioncapture library, converts the body's pose to the
arena's frame (--axes, --origin, --yaw-offset, --body-yaw) and publishes
{"version": 1, "t", "x", "y", "theta", "frame": "world"} at most --rate times a second, stamped
with the frame's arrival time (UNIX seconds) minus --latency. The controller fuses it with its
odometry (its hosts' clocks synchronised, e.g. by chrony). Frames without the body publish
nothing. --raw prints the mapped pose for calibration instead of publishing. SIGINT or SIGTERM
stops it after the current frame.
"""

from __future__ import annotations

import math

from balancebot.cli.common import (
    ANGLE,
    ROBOT_TIME,
    add_json_flag,
    bounded_float,
    emit_json,
    formatter,
    info,
)
from balancebot.cli.zenoh_args import add_zenoh_arguments, peer_config_from_args
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import mocap_key
from balancebot.mocap.bridge import SYSTEMS, BridgeSetup, run_bridge, stop_on_signals
from balancebot.mocap.frames import FrameConversion
from balancebot.mocap.obstacles import ObstacleSetup, TrackedObstacle
from balancebot.transport import zconfig

DEFAULT_NAMESPACE = "balancebot"


def register(sub) -> None:
    parser = sub.add_parser(
        "mocap",
        help="bridge a motion-capture system's rigid body to NS/robot/mocap",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument("--system", choices=SYSTEMS, default="optitrack", help="capture system")
    parser.add_argument("--host", default="localhost", help="the capture server's address")
    parser.add_argument("--body", default="balancebot", metavar="NAME", help="rigid body's name")
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="more motioncapture settings, repeatable (interface_ip, port_command; for mock: "
        "rigid_bodies='NAME(x,y,z,qw,qx,qy,qz)', frequency)%(default).0s",
    )
    parser.add_argument(
        "--axes",
        default="x,y",
        metavar="AX,AY",
        help="the capture axes along the arena's +x and +y: x,y for Z-up systems (Vicon, "
        "Qualisys), x,-z for OptiTrack Motive's Y-up",
    )
    parser.add_argument(
        "--origin",
        type=bounded_float(-1000.0, 1000.0),
        nargs=2,
        default=(0.0, 0.0),
        metavar=("X", "Y"),
        help="the arena's origin in the mapped capture plane, m",
    )
    parser.add_argument(
        "--yaw-offset",
        type=ANGLE,
        default=0.0,
        metavar="RAD",
        help="turns the frame onto the arena",
    )
    parser.add_argument(
        "--body-yaw",
        type=ANGLE,
        default=0.0,
        metavar="RAD",
        help="the robot's forward, counter-clockwise from the rigid body's +x",
    )
    parser.add_argument(
        "--rate",
        type=bounded_float(0.0, 1000.0, open_lo=True),
        default=120.0,
        metavar="HZ",
        help="poses per second, at most",
    )
    parser.add_argument(
        "--latency",
        type=bounded_float(0.0, 10.0),
        default=0.0,
        metavar="S",
        help="capture-to-arrival delay",
    )
    parser.add_argument(
        "--duration", type=ROBOT_TIME, metavar="S", help="stop after this long%(default).0s"
    )
    parser.add_argument(
        "--raw", action="store_true", help="print the mapped pose twice a second; publish nothing"
    )
    parser.add_argument(
        "--obstacle",
        nargs=2,
        action="append",
        default=[],
        metavar=("BODY", "R"),
        help="a rigid body that is an obstacle: a disk of radius R m where it is, sent as an "
        "arena update (id mocap-BODY) of --arena-scenario's arena; repeatable%(default).0s",
    )
    parser.add_argument(
        "--arena-scenario",
        metavar="NAME",
        help="the scenario whose arena the --obstacle bodies change%(default).0s",
    )
    parser.add_argument(
        "--obstacle-period",
        type=bounded_float(0.05, 60.0),
        default=0.5,
        metavar="S",
        help="at most one arena update this often",
    )
    parser.add_argument(
        "--obstacle-move",
        type=bounded_float(0.0, 10.0),
        default=0.03,
        metavar="M",
        help="an obstacle is sent again once it moved farther than this",
    )
    add_zenoh_arguments(
        parser,
        listen_help="Zenoh endpoint to listen on, repeatable (default: none)",
        connect_help="Zenoh endpoint to connect to, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT})",
        default_mode=None,
    )
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key prefix")
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _options(pairs: list[str]) -> tuple[tuple[str, str], ...]:
    options = []
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"--option {pair!r}: expected KEY=VALUE", "--option"
            )
        options.append((key.strip(), value))
    return tuple(options)


def _obstacles(args) -> ObstacleSetup | None:
    """The bodies tracked as obstacles (``--obstacle``, ``--arena-scenario``), checked."""
    if not args.obstacle:
        return None
    if not args.arena_scenario:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "--obstacle needs --arena-scenario: the scenario whose arena it changes",
            "--arena-scenario",
        )
    tracked = []
    for body, radius in args.obstacle:
        try:
            value = float(radius)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and 0.0 < value <= 5.0):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"--obstacle {body}: the radius must be in (0, 5] m, got {radius}",
                "--obstacle",
            )
        if body == args.body:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"--obstacle {body} is the robot's own body (--body)",
                "--obstacle",
            )
        tracked.append(TrackedObstacle(body, value))
    return ObstacleSetup(
        args.arena_scenario,
        tuple(tracked),
        min_period_s=args.obstacle_period,
        move_m=args.obstacle_move,
    )


def setup_from_args(args) -> BridgeSetup:
    """The bridge's setup from the parsed options (every number checked)."""
    checks = (
        ("--rate", args.rate, args.rate > 0.0, "positive"),
        ("--latency", args.latency, 0.0 <= args.latency <= 1.0, "in [0, 1] s"),
        ("--duration", args.duration, args.duration is None or args.duration > 0.0, "positive"),
    )
    for flag, value, ok, expected in checks:
        if value is not None and not (math.isfinite(value) and ok):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"{flag} must be {expected}, got {value:g}", flag
            )
    try:
        conversion = FrameConversion(
            axes=args.axes,
            origin=tuple(args.origin),
            yaw_offset=args.yaw_offset,
            body_yaw=args.body_yaw,
        )
    except ValueError as exc:
        field = "--axes" if "axes" in str(exc) or "axis" in str(exc) else "--origin"
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, str(exc), field) from None
    return BridgeSetup(
        obstacles=_obstacles(args),
        system=args.system,
        host=args.host,
        body=args.body,
        conversion=conversion,
        rate_hz=args.rate,
        latency_s=args.latency,
        options=_options(args.option),
        duration_s=args.duration,
        raw=args.raw,
    )


def run(args) -> int:
    setup = setup_from_args(args)
    config = peer_config_from_args(args, zenoh_listen_default=False)
    key = mocap_key(args.namespace)
    info(
        f"balancebot mocap: body {setup.body!r} of the {setup.system} system at {setup.host} "
        f"-> {key}"
    )
    stats = run_bridge(setup, config, args.namespace, stop_on_signals(), show=info)
    result = {
        "ok": True,
        "key_expr": key,
        "system": setup.system,
        "body": setup.body,
        "frames": stats.frames,
        "published": stats.published,
        "missing": stats.missing,
        "bodies": list(stats.bodies),
        "arena_updates": stats.arena_updates,
    }
    if args.json:
        emit_json(result)
    else:
        info(
            f"balancebot mocap: {stats.published} poses published from {stats.frames} frames "
            f"({stats.missing} without {setup.body!r}; bodies seen: "
            f"{', '.join(stats.bodies) or 'none'})"
        )
    return 0
