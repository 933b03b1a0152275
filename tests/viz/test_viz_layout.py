"""configs/foxglove/balancebot.json: a Foxglove layout whose every panel and topic exists."""

from __future__ import annotations

import json

from repo_paths import REPO

from balancebot.interface.telemetry import TELEMETRY_SCHEMA
from balancebot.interface.topics import SCHEMAS, STATE

LAYOUT = REPO / "configs" / "foxglove" / "balancebot.json"


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return leaves(node["first"]) + leaves(node["second"])


def test_the_layout_is_a_foxglove_layout_of_our_topics():
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    panels = layout["configById"]
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    kinds = {panel_id.split("!")[0] for panel_id in panels}
    assert {"3D", "Plot", "StateTransitions", "RosOut"} <= kinds
    three_d = next(c for i, c in panels.items() if i.startswith("3D!"))
    assert set(three_d["topics"]) <= set(SCHEMAS) and three_d["followTf"] == "world"
    assert next(c for i, c in panels.items() if i.startswith("RosOut!"))["topicToRender"] == "/log"
    paths = [p["value"] for i, c in panels.items() for p in c.get("paths", [])]
    assert paths, "no plotted path"
    for path in paths:
        topic, field = path.split(".", 1)
        assert topic == STATE and in_schema(field), path
    plotted = {p.split(".", 1)[1] for p in paths}
    assert {"pitch", "v", "omega", "state"} <= plotted
    # The replans (issue 25): how many, what the last took, what the events lost.
    assert {"replan.count", "replan.last_took_s", "replan.lost_s"} <= plotted


def in_schema(field: str) -> bool:
    """Whether the telemetry's schema names ``field`` (dotted: a field of an object field)."""
    node = TELEMETRY_SCHEMA
    for name in field.split("."):
        objects = [node, *node.get("anyOf", [])]
        found = [o["properties"][name] for o in objects if name in o.get("properties", {})]
        if not found:
            return False
        node = found[0]
    return True
