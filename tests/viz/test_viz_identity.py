"""The viewer's own identity in configs/zenoh-secure/: it may stop the robot, not drive it.

A real ``balancebot router`` runs the sample router config on a free loopback port; the
controller's side is a session with the ``controller`` identity (subscribers of estop and
cmd_vel, and the real :class:`PlanShare`), the viewer's the real :class:`ViewerEdge` with the
``viewer`` identity. A dropped cmd_vel is told from a late one by order: the viewer sends it
first and the estop after, on the same link, so once the estop has arrived a cmd_vel the router
had let through would have arrived before it.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import pytest
import zenoh
from repo_paths import REPO
from zenoh_fixtures import loopback_endpoint

from balancebot.controller.node.plan_share import PlanShare
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.viz.edge import ViewerEdge

SECURE = REPO / "configs" / "zenoh-secure" / "usrpwd"  # the TLS set has the same rules
NS = "balancebot"  # the namespace the sample rules are written for
WAIT_S = 60.0


@pytest.fixture(scope="module")
def secure_router():
    endpoint = loopback_endpoint()
    command = [sys.executable, "-m", "balancebot.cli.main", "router"]
    command += ["--zenoh-config", str(SECURE / "router.json5"), "--listen", endpoint]
    proc = subprocess.Popen(
        command, cwd=REPO, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()
    assert "routing on" in line, line + proc.stderr.read()
    yield endpoint
    proc.terminate()
    assert proc.wait(30) == 0
    proc.stderr.close()


def identity(endpoint: str, who: str) -> zenoh.Config:
    return zconfig.build_config(
        mode="client", connect=[endpoint], config_file=SECURE / f"{who}.json5"
    )


class Heard:
    def __init__(self) -> None:
        self.keys: list[str] = []
        self.cond = threading.Condition()

    def on(self, sample: zenoh.Sample) -> None:
        with self.cond:
            self.keys.append(str(sample.key_expr))
            self.cond.notify_all()

    def wait_for(self, key: str, timeout: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: key in self.keys, timeout)


def test_the_viewer_identity_gets_the_plan_and_may_estop_but_not_drive(secure_router):
    heard, plans = Heard(), []
    got_plan = threading.Event()

    def on_plan(message: dict) -> None:
        plans.append(message)
        if message["plan"] is not None:
            got_plan.set()

    with zenoh.open(identity(secure_router, "controller")) as controller:
        subscribers = [
            controller.declare_subscriber(f"{NS}/robot/{key}", heard.on)
            for key in ("estop", "cmd_vel", "resume")
        ]
        share = PlanShare(controller, NS, load_scenario("seed-gates-x10"))
        share.publish({"planner": "astar", "waypoints": [], "length_m": 1.0}, 0.0)
        with zenoh.open(identity(secure_router, "viewer")) as session:
            # --allow-drive: the viewer tries; the router drops it, and the viewer can tell.
            edge = ViewerEdge(session, NS, lambda _m: None, on_plan, allow_drive=True)
            try:
                assert got_plan.wait(WAIT_S), plans  # its query of NS/robot/plan was answered
                assert plans[-1]["scenario"]["name"] == "seed-gates-x10"
                delivered = {"cmd_vel": [], "resume": [], "estop": []}
                for _ in range(int(WAIT_S / 0.2)):
                    delivered["cmd_vel"].append(edge.cmd_vel(0.3, 0.0))
                    delivered["resume"].append(edge.resume())
                    delivered["estop"].append(edge.estop())
                    if heard.wait_for(f"{NS}/robot/estop", 0.2) and delivered["estop"][-1]:
                        break
                assert f"{NS}/robot/estop" in heard.keys
                assert f"{NS}/robot/cmd_vel" not in heard.keys
                assert f"{NS}/robot/resume" not in heard.keys
                # The console is told: its set-points and resumes are "not delivered" (the
                # router hides the controller's subscribers from this identity), its estop is.
                assert not any(delivered["cmd_vel"]) and not any(delivered["resume"])
                assert delivered["estop"][-1] is True
            finally:
                edge.close()
        share.close()
        for subscriber in subscribers:
            subscriber.undeclare()


def test_the_sample_files_name_the_viewer():
    users = (SECURE / "users.txt").read_text().split()
    assert any(u.startswith("viewer:") for u in users)
    text = (SECURE / "viewer.json5").read_text()
    password = next(u.split(":", 1)[1] for u in users if u.startswith("viewer:"))
    assert f'user: "viewer", password: "{password}"' in text
    assert json.dumps("viewer") in (SECURE / "router.json5").read_text()
