"""The time plan's path shaped for time (issue 26, the racing line): on every shipped course it
is never slower than the elastic band's path alone, it keeps the footprint plus the least
margin clear of every post and obstacle, and it crosses each gate forward, inside its clear
width, once a lap."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.geometry.gates import line_crossings, make_gate
from balancebot.geometry.shapes import obstacle_shapes
from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.planner_service.mission import shaping
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.trajectory.obstacles import Obstacles
from balancebot.planner_service.trajectory.racing_line import RacingOptions
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario

TIME = PlanOptions(objective="time")


def duration(plan) -> float:
    return plan.extra["trajectory"]["duration_s"]


def xy_of(plan) -> np.ndarray:
    traj = from_wire(plan.extra["trajectory"])
    return np.column_stack([traj.x, traj.y])


@pytest.fixture
def band_only(monkeypatch):
    """Time plans shaped by the elastic band alone (the racing line given no rounds)."""
    shaping._SHAPED.clear()
    monkeypatch.setattr(shaping, "RACING", RacingOptions(knot_spacing_m=()))
    yield
    shaping._SHAPED.clear()


@pytest.mark.parametrize("name", catalog.valid_names())
def test_the_racing_line_is_never_slower_than_the_band(name, band_only, monkeypatch):
    scenario = load_scenario(name)
    band = duration(plan_mission(scenario, TIME))
    monkeypatch.setattr(shaping, "RACING", RacingOptions())
    shaping._SHAPED.clear()
    assert duration(plan_mission(scenario, TIME)) <= band


def test_the_racing_line_pays_where_the_posts_are_turned(band_only, monkeypatch):
    scenario = load_scenario("task4-gates-3laps")
    band = duration(plan_mission(scenario, TIME))
    monkeypatch.setattr(shaping, "RACING", RacingOptions())
    shaping._SHAPED.clear()
    assert duration(plan_mission(scenario, TIME)) < 0.97 * band


@pytest.mark.parametrize("name", [n for n in catalog.valid_names() if load_scenario(n).gates])
def test_the_time_plan_keeps_its_least_margin_and_passes_every_gate_inside(name):
    scenario = load_scenario(name)
    plan = plan_mission(scenario, TIME)
    xy = xy_of(plan)
    shapes = obstacle_shapes(scenario)
    posts = Obstacles.build(shapes.disks, (), shapes.polygons)
    d, _ = posts.distance(xy)
    kept = plan.extra["clearance_m"]
    least = min(kept, RacingOptions().margin_slow_m)
    # The samples of the trajectory lie on the verified path's chords (1 mm of sampling).
    assert d.min() - scenario.robot.radius >= least - 1e-3
    for spec in scenario.gates:
        gate = make_gate(spec, scenario.robot.radius)
        forward = [step for step, way in line_crossings(xy, gate) if way > 0]
        assert len(forward) == scenario.laps
        a, b = np.asarray(gate.right), np.asarray(gate.left)
        for step in forward:
            p, q = xy[step], xy[step + 1]
            sp, sq = (p - a) @ gate.normal, (q - a) @ gate.normal
            at = p + sp / (sp - sq) * (q - p)
            along = float((at - a) @ (b - a) / gate.width)
            inset = gate.post_radius + scenario.robot.radius
            assert inset - 1e-3 <= along <= gate.width - inset + 1e-3
