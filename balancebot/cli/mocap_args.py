"""The simulator's motion-capture options (``--mocap RATE`` and its faults), shared by ``task``,
``control`` and ``demo``: the parsing and checking only."""

from __future__ import annotations

import math

from balancebot.cli.common import bounded_float
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.errors import BalanceBotError, ErrorCode

DEFAULTS = MocapFaults()


def add_mocap_arguments(parser) -> None:
    """``--mocap RATE`` and the stand-in's faults."""
    group = parser.add_argument_group(
        "motion capture (simulated plants)",
        "the simulator's stand-in for a capture system: the true pose at RATE Hz with noise "
        f"({1000 * DEFAULTS.noise_xy_m:g} mm, {DEFAULTS.noise_theta_rad:g} rad), latency, "
        "dropouts and outliers, fused with odometry into the pose the controller steers by",
    )
    group.add_argument(
        "--mocap",
        type=bounded_float(0.0, 1000.0, open_lo=True),
        default=None,
        metavar="RATE",
        help="capture rate in Hz (default: no motion capture, odometry alone)",
    )
    group.add_argument(
        "--mocap-latency",
        type=bounded_float(0.0, 0.4),
        default=DEFAULTS.latency_s,
        metavar="S",
        help="seconds from capture to delivery",
    )
    group.add_argument(
        "--mocap-dropout-every",
        type=bounded_float(0.0, 3600.0),
        default=DEFAULTS.dropout_every_s,
        metavar="S",
        help="the body is lost for --mocap-dropout seconds once in every window this long "
        "(0: never)",
    )
    group.add_argument(
        "--mocap-dropout",
        type=bounded_float(0.0, 3600.0),
        default=DEFAULTS.dropout_s,
        metavar="S",
        help="seconds each dropout lasts",
    )
    group.add_argument(
        "--mocap-outliers",
        type=bounded_float(0.0, 1.0),
        default=DEFAULTS.outlier_probability,
        metavar="P",
        help=f"chance that a capture is an outlier ({DEFAULTS.outlier_m:g} m off, heading wrong)",
    )


def mocap_faults(args) -> MocapFaults | None:
    """The stand-in's faults from the parsed options, or None without ``--mocap``."""
    if args.mocap is None:
        return None
    checks = (
        ("--mocap", args.mocap, 0.0 < args.mocap <= 1000.0, "a rate in (0, 1000] Hz"),
        ("--mocap-latency", args.mocap_latency, 0.0 <= args.mocap_latency <= 0.4, "in [0, 0.4] s"),
        ("--mocap-dropout", args.mocap_dropout, args.mocap_dropout >= 0.0, ">= 0 s"),
        (
            "--mocap-dropout-every",
            args.mocap_dropout_every,
            args.mocap_dropout_every == 0.0 or args.mocap_dropout_every > args.mocap_dropout,
            "0 or longer than --mocap-dropout",
        ),
        ("--mocap-outliers", args.mocap_outliers, 0.0 <= args.mocap_outliers <= 1.0, "in [0, 1]"),
    )
    for flag, value, ok, expected in checks:
        if not (math.isfinite(value) and ok):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"{flag} must be {expected}, got {value:g}", flag
            )
    return MocapFaults(
        rate_hz=args.mocap,
        latency_s=args.mocap_latency,
        dropout_every_s=args.mocap_dropout_every,
        dropout_s=args.mocap_dropout,
        outlier_probability=args.mocap_outliers,
    )


def mocap_argv(args) -> list[str]:
    """The same options as a command line (``demo`` hands them to ``control``)."""
    if args.mocap is None:
        return []
    return [
        "--mocap",
        repr(args.mocap),
        "--mocap-latency",
        repr(args.mocap_latency),
        "--mocap-dropout-every",
        repr(args.mocap_dropout_every),
        "--mocap-dropout",
        repr(args.mocap_dropout),
        "--mocap-outliers",
        repr(args.mocap_outliers),
    ]
