"""Issue 25's targets, scenario by event, in process and through the whole chain.

    .venv/bin/python scripts/replan_table.py [--scenarios A,B] [--events E,F] [--modes M,N]
        [--out results.jsonl]

Each event is a shipped world (``worlds/``), so any row can be run again by hand:

- ``inprocess``: ``balancebot.evaluation.replan_drive.drive_with_replans`` (the controller's
  runner and replanner, replans planned by the service's own ``plan_from_state``, their wall
  time lived in robot time);
- ``chain``: ``balancebot serve`` (started once, loopback) and ``balancebot control SCENARIO
  --world W --rate 0 --json`` (``--mocap 120`` for the captured shove);
- ``demo``: ``balancebot demo --world W --rate 0 --no-viz --json`` (seed-gates-x10, 3 laps).

Every outcome is scored from the true path (laps, contact, fall), never from the plan's count.
The time lost is against the same mode's undisturbed run. Rows go to stdout as Markdown and, one
JSON object a line, to ``--out``. Minutes per scenario on this machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = str(Path(sys.executable).with_name("balancebot"))
SCENARIOS = (
    "task4-gates-3laps",
    "seed-gates-x10",
    "task3-manual-gates",
    "cluttered-field",
    "slalom",
    "u-turns",
    "tight-gates",
)
EVENTS = {  # world name: (mocap, what the target asks)
    "nominal": (False, "undisturbed"),
    "push-ahead": (False, "replans, finishes, no contact"),
    "shove-sideways": (True, "replans, finishes, no contact, <= 2 s lost"),
    "shove-sideways-odometry": (False, "outcome told truthfully"),
    "obstacle-ahead": (False, "stop or detour, no contact, finishes"),
    "gate-moved": (False, "moved gate passed where it is, counted"),
}
PORT = "tcp/127.0.0.1:17483"
NAMESPACE = "replantable"


def world_of(event: str) -> str:
    return "shove-sideways" if event == "shove-sideways-odometry" else event


def in_process(scenario: str, event: str) -> dict:
    from balancebot.evaluation.replan_drive import drive_with_replans
    from balancebot.scenario.world import load_world

    mocap, _ = EVENTS[event]
    drive = drive_with_replans(scenario, load_world(world_of(event)), mocap=mocap)
    out = drive.summary()
    laps = drive.runner.guard.scenario.laps
    told_ok = out["state"] == "done" and out["laps_completed"] == laps and not out["contact"]
    return {
        "finished": told_ok,
        "told_ok": told_ok,
        "laps": f"{out['laps_completed']}/{laps}",
        "fell": out["state"] == "fallen",
        "contact": out["contact"],
        "gates": out["gates_passed"],
        "time_s": out["mission_time_s"],
        "replans": out["replan"]["replans"],
        "reasons": out["replan"]["replan_reasons"],
        "events": out["events"],
        "command": (
            f"python -c 'from balancebot.evaluation.replan_drive import drive_with_replans; "
            f"from balancebot.scenario.world import load_world; print(drive_with_replans("
            f'"{scenario}", load_world("{world_of(event)}"), mocap={mocap}).summary())\''
        ),
    }


def _from_summary(s: dict, command: list[str]) -> dict:
    laps = s.get("laps_requested") or 1
    truth_ok = (
        s.get("laps_completed") == laps
        and not s.get("contact")
        and not s.get("fell")
        and s.get("state") == "done"
    )
    replan = s.get("replan") or {}
    return {
        "finished": truth_ok,
        "told_ok": bool(s.get("ok")),
        "laps": f"{s.get('laps_completed')}/{laps}",
        "fell": bool(s.get("fell")),
        "contact": bool(s.get("contact")),
        "gates": s.get("gates_passed"),
        "time_s": s.get("mission_time_s"),
        "replans": replan.get("replans", 0),
        "reasons": replan.get("replan_reasons", []),
        "events": s.get("events", []),
        "command": " ".join(["balancebot", *command[1:]]),
    }


def chain(scenario: str, event: str) -> dict:
    mocap, _ = EVENTS[event]
    command = [BIN, "-q", "control", scenario, "--connect", PORT, "--listen"]
    command += ["tcp/127.0.0.1:0", "--namespace", NAMESPACE, "--rate", "0", "--json"]
    command += ["--world", world_of(event), "--max-time", "90"]
    if mocap:
        command += ["--mocap", "120"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    if not done.stdout.strip():
        return {"error": done.stderr[-400:], "command": " ".join(command)}
    return _from_summary(json.loads(done.stdout), [c for c in command if c != "-q"])


def demo(scenario: str, event: str) -> dict:
    mocap, _ = EVENTS[event]
    with tempfile.TemporaryDirectory() as out:
        command = [BIN, "-q", "demo", "--world", world_of(event), "--rate", "0", "--no-viz"]
        command += ["--json", "--out", out]
        if mocap:
            command += ["--mocap", "120"]
        done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    if not done.stdout.strip():
        return {"error": done.stderr[-400:], "command": " ".join(command)}
    body = json.loads(done.stdout)
    summary = body.get("controller") or body.get("summary") or body
    row = _from_summary(summary, [c for c in command if c not in ("-q",)])
    row["told_ok"] = bool(body.get("ok", row["told_ok"]))
    return row


MODES = {"inprocess": in_process, "chain": chain, "demo": demo}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--events", default=",".join(EVENTS))
    parser.add_argument("--modes", default="inprocess,chain,demo")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    modes = args.modes.split(",")
    serve = None
    if "chain" in modes:
        serve = subprocess.Popen(
            [BIN, "-q", "serve", "--listen", PORT, "--namespace", NAMESPACE],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    sink = open(args.out, "a") if args.out else None  # noqa: SIM115
    try:
        print("| scenario | event | mode | laps | contact | fell | replans | lost s | told ok |")
        print("|---|---|---|---|---|---|---|---|---|")
        for mode in modes:
            scenarios = ["seed-gates-x10 (demo, 3 laps)"] if mode == "demo" else None
            for scenario in scenarios or args.scenarios.split(","):
                base = None
                for event in ["nominal", *[e for e in args.events.split(",") if e != "nominal"]]:
                    row = {"scenario": scenario, "event": event, "mode": mode}
                    row.update(MODES[mode](scenario.split(" ")[0], event))
                    if event == "nominal":
                        base = row.get("time_s")
                    t = row.get("time_s")
                    row["lost_s"] = None if t is None or base is None else t - base
                    lost = "-" if row["lost_s"] is None else f"{row['lost_s']:.2f}"
                    print(
                        f"| {scenario} | {event} | {mode} | {row.get('laps')} | "
                        f"{row.get('contact')} | {row.get('fell')} | {row.get('replans')} | "
                        f"{lost} | {row.get('told_ok')} |",
                        flush=True,
                    )
                    if sink is not None:
                        sink.write(json.dumps(row, default=str) + "\n")
                        sink.flush()
    finally:
        if serve is not None:
            serve.terminate()
            serve.wait(timeout=30)
        if sink is not None:
            sink.close()


if __name__ == "__main__":
    main()
