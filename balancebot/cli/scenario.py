"""``balancebot scenario list|validate|show|plot|generate``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from balancebot.cli.common import (
    LAPS,
    SEED,
    Parser,
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.errors import BalanceBotError
from balancebot.scenario import catalog
from balancebot.scenario.generate import MAX_GENERATED_GATES, LayoutOptions, generate_layout
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.resolved import resolved


def register(sub) -> None:
    parser = sub.add_parser(
        "scenario",
        help="list, check, inspect, draw and generate scenarios",
        formatter_class=formatter,
    )
    inner = parser.add_subparsers(dest="action", metavar="ACTION", parser_class=Parser)
    inner.required = True

    p = inner.add_parser("list", help="the shipped scenarios", formatter_class=formatter)
    add_json_flag(p)
    p.set_defaults(func=run_list)

    p = inner.add_parser(
        "validate", help="check a scenario; every problem with its field", formatter_class=formatter
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a YAML path or a shipped name")
    add_json_flag(p)
    p.set_defaults(func=run_validate)

    p = inner.add_parser(
        "show",
        help="the resolved scenario: gates with centre, normal, width, enter/exit points",
        formatter_class=formatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a YAML path or a shipped name")
    add_json_flag(p)
    p.set_defaults(func=run_show)

    p = inner.add_parser(
        "plot",
        help="draw the arena, posts, C-space, gates and their order",
        formatter_class=formatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a YAML path or a shipped name")
    p.add_argument("-o", "--output", required=True, metavar="FILE.png", help="PNG to write")
    add_json_flag(p)
    p.set_defaults(func=run_plot)

    p = inner.add_parser(
        "generate", help="a random, feasible gate layout", formatter_class=formatter
    )
    p.add_argument("--seed", type=SEED, required=True, help="random seed (same seed, same layout)")
    p.add_argument(
        "--gates", type=bounded_int(0, MAX_GENERATED_GATES), required=True, help="number of gates"
    )
    p.add_argument(
        "--obstacles", type=bounded_int(0, 200), default=0, help="number of circle obstacles"
    )
    p.add_argument("--laps", type=LAPS, default=1, help="laps of the mission")
    p.add_argument(
        "--max-width", type=bounded_float(0.0, 1.0), default=0.245, help="robot width in metres"
    )
    p.add_argument("-o", "--output", metavar="FILE", help="write the YAML here (default stdout)")
    add_json_flag(p)
    p.set_defaults(func=run_generate)


def run_list(args: argparse.Namespace) -> int:
    rows = catalog.describe_all()
    if args.json:
        emit_json({"ok": True, "scenarios": [{"name": n, "description": d} for n, d in rows]})
        return 0
    width = max(len(n) for n, _ in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    return 0


def run_validate(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
    except BalanceBotError as exc:
        if args.json:
            emit_json(
                {
                    "ok": False,
                    "error": exc.to_json(),
                    "problems": [p.to_json() for p in exc.problems],
                }
            )
        for problem in exc.problems:
            print(f"balancebot: error: {problem}", file=sys.stderr)
        return 2
    if args.json:
        emit_json({"ok": True, "name": scenario.name})
    else:
        print(f"{scenario.name}: valid ({len(scenario.gates)} gates, {scenario.laps} laps)")
    return 0


def run_show(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    data = resolved(scenario)
    if args.json:
        emit_json({"ok": True, "scenario": data})
        return 0
    a = scenario.arena
    print(f"{scenario.name}: {scenario.description}")
    print(
        f"arena x {a.xmin:g}..{a.xmax:g}, y {a.ymin:g}..{a.ymax:g}; robot width "
        f"{scenario.robot.max_width:g} m; {scenario.laps} lap(s)"
    )
    s = scenario.start
    print(
        f"start ({s.x:g}, {s.y:g}, {s.theta:.3f} rad); goal ({scenario.goal.x:g}, "
        f"{scenario.goal.y:g})"
    )
    for g in data["gates"]:
        c, n, e, x = g["center"], g["normal"], g["enter"], g["exit"]
        print(
            f"  {g['name']}: centre ({c[0]:.3f}, {c[1]:.3f}) normal ({n[0]:.3f}, {n[1]:.3f}) "
            f"width {g['width']:.3f} (clear {g['clear_width']:.3f}) enter ({e[0]:.3f}, "
            f"{e[1]:.3f}) exit ({x[0]:.3f}, {x[1]:.3f})"
        )
    if scenario.waypoints:
        print("waypoints: " + ", ".join(f"({x:g}, {y:g})" for x, y in scenario.waypoints))
    if scenario.obstacles:
        print(f"{len(scenario.obstacles)} obstacle(s)")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from balancebot.geometry.plot import save_scenario_plot

    scenario = load_scenario(args.scenario)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_scenario_plot(scenario, out)
    if args.json:
        emit_json({"ok": True, "path": str(out)})
    else:
        info(f"wrote {out}")
    return 0


def run_generate(args: argparse.Namespace) -> int:
    options = LayoutOptions(
        gates=args.gates, obstacles=args.obstacles, laps=args.laps, max_width=args.max_width
    )
    scenario = generate_layout(args.seed, options)
    text = yaml.safe_dump(scenario.to_mapping(), sort_keys=False, default_flow_style=None)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        if args.json:
            emit_json({"ok": True, "path": args.output})
        else:
            info(f"wrote {args.output}")
    elif args.json:
        emit_json({"ok": True, "path": None, "scenario": scenario.to_mapping()})
    else:
        sys.stdout.write(text)
    return 0
