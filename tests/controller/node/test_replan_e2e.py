"""Replanning through the whole chain: real ``serve`` and ``control`` processes on loopback, the
simulator as fast as it goes (``--rate 0``), the world's events reaching the controller.

Before: a box put down 1 m ahead at speed ran the robot into it (a gentle stop needing 1.4 m,
and a simulator living seconds of robot time while the service answered in wall time), and a
gate moved 0.2 m was skipped when the plan's reference had crossed its old place.
"""

from __future__ import annotations

from test_control_e2e import control_args, free_endpoint, namespace, start_service, summary_of

SCENARIO = "seed-gates-x10"
WORLD = """version: 1
events:
  - at: {passed: 1}
    gate_moves: {gate: next, offset: [0.14, 0.14]}
  - at: {passed: 2}
    obstacle_ahead: {distance_m: 1.0, radius: 0.05}
"""


def test_a_moved_gate_and_a_box_put_down_ahead_are_replanned_round_at_rate_0(procs, tmp_path):
    ns, service_ep = namespace(), free_endpoint()
    start_service(procs, service_ep, ns)
    world = tmp_path / "events.yaml"
    world.write_text(WORLD)
    control = procs.start(
        *control_args(ns, SCENARIO, connect=(service_ep,)),
        *("--rate", "0", "--world", str(world), "--max-time", "40", "--json"),
    )
    assert procs.finish(control, timeout=120) == 0, procs.output(control)[1][-2000:]
    summary = summary_of(procs, control)
    assert [e["applied"] for e in summary["events"]] == [True, True]
    assert summary["events"][0]["gate"] == "g2"
    assert summary["state"] == "done" and summary["ok"]
    assert summary["laps_completed"] == 1 and summary["gates_passed"] == 4
    assert not summary["contact"] and summary["min_clearance_m"] > 0.0
    g2 = [c for c in summary["crossings"] if c["gate"] == "g2"]
    assert g2[0]["result"] == "counted"
    assert g2[0]["point"][1] > 0.7  # where g2 is now (y 0.76-0.79), not where it was (0.62-0.65)
    replan = summary["replan"]
    assert replan["replans_used"] >= 2
    assert sum("world changed" in r for r in replan["replan_reasons"]) >= 2
