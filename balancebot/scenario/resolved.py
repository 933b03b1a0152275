"""The resolved scenario: the file's fields plus each gate's centre, normal, width and enter/exit
points (docs/interface.md, "The command line", ``scenario show``), as plain JSON data. ``balancebot
scenario show``
prints it; the controller sends it with its plan on ``NS/robot/plan`` for viewers."""

from __future__ import annotations

from balancebot.geometry.gates import make_gate
from balancebot.scenario.model import Scenario


def resolved(scenario: Scenario) -> dict:
    """The interface's ``scenario show`` object."""
    data = scenario.to_mapping()
    data["robot"] = {"max_width": scenario.robot.max_width, "radius": scenario.robot.radius}
    data["start"] = {"x": scenario.start.x, "y": scenario.start.y, "theta": scenario.start.theta}
    data["gates"] = [make_gate(g, scenario.robot.radius).to_json() for g in scenario.gates]
    return data
