"""``balancebot demo``: the whole mission end to end, with nothing running beforehand.

Starts the planning service (``balancebot serve``) and the controller (``balancebot control``)
as two processes that find each other over Zenoh on loopback (peer mode, explicit
tcp/127.0.0.1 endpoints, multicast scouting off), drives seed-gates-x10 on the
dynamic simulator, shows the progress from the telemetry, prints a summary table and writes
plan.png, trajectory.png, telemetry.mcap and summary.json under --out. It also starts the live
viewer (``balancebot viz``, unless --no-viz) and prints its two addresses before the run: the
Foxglove WebSocket and the web console (--rate 1 lets a person watch in real time). A default
port already in use is replaced by a free one.

Ports: the demo listens on tcp/127.0.0.1:0 (the kernel picks a free port as it binds) and reads
the port from its own Zenoh session; the service and the controller connect to it, listen on
port 0 themselves, and find each other through it. No port is chosen before it is bound.

No process is left behind: the children run in their own process groups, get SIGTERM when the
demo ends (normally, by Ctrl-C, SIGTERM or SIGHUP, or an error; the kernel sends it too if the
demo is killed) and SIGKILL after a grace period. A signal that comes while a child is being
started is acted on once the child is registered, so no interrupt can orphan one. Exit status 0
when every lap was completed without a fall, 3 when the mission failed, 130 when interrupted.
"""

from __future__ import annotations

import atexit
import json
import signal
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.text import Text

from balancebot.cli.common import (
    LAPS,
    PORT,
    RATE,
    ROBOT_TIME,
    SEED,
    add_json_flag,
    emit_json,
    formatter,
)
from balancebot.cli.demo_viewer import viz_args, wait_for_viewer
from balancebot.cli.mocap_args import add_mocap_arguments, mocap_argv, mocap_faults
from balancebot.cli.world_args import add_world_argument, world_argv, world_from_args
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation import demo_report
from balancebot.interface.plan import OBJECTIVES
from balancebot.processes import ChildGroup, Interrupted
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.transport.planner_client import PlannerClient

SCENARIO = "seed-gates-x10"
NAMESPACE = "balancebot-demo"
SERVICE_START_S = 120.0
"""Seconds the service may take to answer health (its first start compiles the planners)."""
GRACE_S = 10.0
"""Seconds a child gets to stop after SIGTERM before SIGKILL."""
MISSION_FAILED = 3
ANY_PORT = "tcp/127.0.0.1:0"
"""Listen on loopback, on whatever port the kernel gives as the socket binds."""


def register(sub) -> None:
    parser = sub.add_parser(
        "demo",
        help="the whole mission end to end: service + controller on loopback",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument("--out", default="out/demo", metavar="DIR", help="output directory")
    parser.add_argument("--laps", type=LAPS, default=3, metavar="N", help="laps to drive")
    parser.add_argument(
        "--rate",
        type=RATE,
        default=3.0,
        metavar="R",
        help="simulated seconds per wall second (0: as fast as possible)",
    )
    parser.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="time",
        help="time: the fastest trajectory, driven by the trajectory tracker; length: the "
        "shortest path, driven by RTR",
    )
    parser.add_argument(
        "--max-time", type=ROBOT_TIME, default=600.0, metavar="S", help="mission budget, robot time"
    )
    parser.add_argument("--no-viz", action="store_true", help="do not start the live viewer")
    parser.add_argument(
        "--foxglove-port", type=PORT, default=8765, metavar="P", help="the viewer's Foxglove port"
    )
    parser.add_argument(
        "--http-port", type=PORT, default=8080, metavar="P", help="the viewer's console port"
    )
    add_mocap_arguments(parser)
    add_world_argument(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


class Progress:
    """The latest telemetry, drawn as one status line."""

    def __init__(self, laps: int) -> None:
        self.laps = laps
        self.latest: dict | None = None
        self.count = 0
        self._lock = threading.Lock()

    def on_sample(self, sample) -> None:
        try:
            message = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self._lock:
            self.latest = message
            self.count += 1

    def render(self, phase: str) -> Text:
        with self._lock:
            m = self.latest
        if m is None:
            return Text(f"{phase}…", style="cyan")
        done, total = m.get("waypoint", 0), max(1, m.get("waypoints", 0))
        width = 30
        filled = round(width * min(1.0, done / total)) if m.get("waypoints") else 0
        bar = "█" * filled + "░" * (width - filled)
        pose = m["pose_odom"]
        return Text.assemble(
            (f"{m['state']:<16}", "bold cyan"),
            f" lap {min(m.get('laps', 0) + 1, self.laps)}/{self.laps} ",
            (bar, "green"),
            f" {done}/{m.get('waypoints', 0)} waypoints · gates {m.get('gates_passed', 0)}",
            f" · t {m['t']:6.1f} s · x {pose['x']:+.2f} y {pose['y']:+.2f} m",
            f" · pitch {m['pitch'] or 0.0:+.3f} rad",
        )


def run(args) -> int:
    if args.laps < 1:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--laps must be at least 1", "--laps")
    if not args.rate >= 0:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--rate must be >= 0", "--rate")
    mocap_faults(args)  # checked here, before any process starts
    world = world_from_args(args)
    if world is not None:
        world.check_scenario(load_scenario(SCENARIO))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot create {out}: {exc.strerror}", "--out"
        ) from None
    with tempfile.TemporaryDirectory(prefix="balancebot-demo-") as logs:
        children = ChildGroup(
            Path(logs), stop_order=("control", "viz", "serve"), grace_s=GRACE_S
        )  # control first: it finalises the log
        atexit.register(children.stop_all)
        previous = _install_handlers(children)
        try:
            return _demo(args, out, children)
        except Interrupted:
            children.stop_all()
            print("balancebot demo: interrupted; every process stopped", file=sys.stderr)
            return 130
        finally:
            children.stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            atexit.unregister(children.stop_all)


def _install_handlers(children: ChildGroup) -> dict:
    """:meth:`balancebot.processes.ChildGroup.on_signal` for SIGINT, SIGTERM and SIGHUP; the
    handlers it replaced."""
    return {
        sig: signal.signal(sig, children.on_signal)
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    }


def _demo(args, out: Path, children: ChildGroup) -> int:
    console = Console(stderr=True)
    began = time.monotonic()
    log_path = out / "telemetry.mcap"
    progress = Progress(args.laps)
    # The demo listens and both children connect to it, so no telemetry is missed; they find
    # each other through it (Zenoh's gossip) and talk directly.
    config = zconfig.reporting_locators(zconfig.peer_config([], [ANY_PORT]))
    session = zconfig.open_session(config, what="the demo")
    try:
        (demo_ep,) = zconfig.listening_locators(session)
        subscriber = session.declare_subscriber(f"{NAMESPACE}/robot/telemetry", progress.on_sample)
        serve = ["serve", "--listen", ANY_PORT, "--connect", demo_ep, "--namespace", NAMESPACE]
        children.start("serve", [*serve, "--workers", "1"])
        if not args.no_viz:
            children.start("viz", [*viz_args(args, ANY_PORT, NAMESPACE), "--connect", demo_ep])
        with console.status("starting the planning service…"):
            _wait_for_service(session, children)
        console.print(f"planning service up, via {demo_ep}", style="green")
        if not args.no_viz:
            urls = wait_for_viewer(children, _check_alive)
            console.print(f"live view: Foxglove {urls['foxglove']}", style="green")
            console.print(f"live view: console  {urls['console']}", style="green")
        control = children.start("control", _control_args(args, [demo_ep], ANY_PORT, log_path))
        with Live(progress.render("starting the controller"), console=console) as live:
            while control.poll() is None:
                _check_alive(children, "serve")
                live.update(progress.render("waiting for telemetry"))
                time.sleep(0.1)  # the display's refresh, not a synchronisation
            live.update(progress.render("finished"))
        if not console.is_terminal:
            console.line()  # Live ends its last render without a newline off a terminal
        subscriber.undeclare()
    finally:
        session.close()
    children.stop("serve")
    return _report(args, out, children, control.returncode, time.monotonic() - began, console)


def _control_args(args, connect: list[str], control_ep: str, log_path: Path) -> list[str]:
    return [
        "control",
        SCENARIO,
        "--plant",
        "dynamic",
        *(part for endpoint in connect for part in ("--connect", endpoint)),
        "--listen",
        control_ep,
        "--namespace",
        NAMESPACE,
        "--laps",
        str(args.laps),
        "--rate",
        str(args.rate),
        "--seed",
        str(args.seed),
        "--max-time",
        str(args.max_time),
        "--objective",
        args.objective,
        "--log",
        str(log_path),
        *mocap_argv(args),
        *world_argv(args),
        "--json",
    ]


def _wait_for_service(session, children: ChildGroup) -> None:
    client = PlannerClient(session, NAMESPACE)
    try:
        deadline = time.monotonic() + SERVICE_START_S
        while True:
            _check_alive(children, "serve")
            try:
                client.wait_for_service(1, timeout=1.0)
                return
            except BalanceBotError:
                if time.monotonic() > deadline:
                    raise
    finally:
        client.close()


def _check_alive(children: ChildGroup, name: str) -> None:
    proc = children.procs[name]
    if proc.poll() is not None:
        raise BalanceBotError.of(
            ErrorCode.INTERNAL,
            f"the {name} process stopped (status {proc.returncode}): {children.tail(name, 3)}",
        )


def _report(args, out: Path, children, status: int, wall_s: float, console: Console) -> int:
    try:
        control = json.loads(children.output("control").strip().splitlines()[-1])
    except (IndexError, ValueError):
        control = {}
    if "scenario" not in control:  # no summary at all: the controller itself failed
        console.print(f"the controller failed (status {status}):\n{children.tail('control')}")
        return MISSION_FAILED
    scenario = replace(load_scenario(SCENARIO), laps=args.laps)
    plan = control.get("plan")
    files = {"telemetry": str(out / "telemetry.mcap"), "summary": str(out / "summary.json")}
    if plan is not None:
        demo_report.write_plan_png(scenario, plan, out / "plan.png")
        files["plan"] = str(out / "plan.png")
    demo_report.write_trajectory_png(scenario, plan, out / "telemetry.mcap", out / "trajectory.png")
    demo_report.write_speed_png(scenario, plan, out / "telemetry.mcap", out / "speed.png")
    files["trajectory"] = str(out / "trajectory.png")
    files["speed"] = str(out / "speed.png")
    summary = demo_report.demo_summary(
        control, laps=args.laps, wall_time_s=wall_s, rate=args.rate, files=files
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    table = demo_report.summary_table(summary)
    if args.json:
        console.print(table)
        emit_json(summary)
    else:
        Console().print(table)
        print("wrote " + ", ".join(files.values()))
    return 0 if summary["ok"] else MISSION_FAILED
