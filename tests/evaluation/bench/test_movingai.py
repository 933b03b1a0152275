"""MovingAI readers (format pitfalls), optimality on a sample of real rows, and the bench CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from repo_paths import MOVINGAI

from balancebot.cli.main import main
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench.movingai import read_map, read_scen
from balancebot.planner_service.planners.grid_astar import GridAStar

SAMPLE_MAPS = ("Berlin_0_256", "den011d", "arena2", "maze512-1-0", "random512-10-0", "8room_000")
SAMPLE_ROWS = 204


def tolerance(length: float) -> float:
    return 1e-5 * length + 1e-4


MAP_TEXT = "type octile\nheight 3\nwidth 4\nmap\n.@G.\nOT..\n....\n"


def write(tmp_path: Path, name: str, text: str, newline: str = "\n") -> Path:
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode("ascii"))
    return path


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_map_terrain_and_line_endings(tmp_path, newline):
    grid = read_map(write(tmp_path, "m.map", MAP_TEXT + "\n\n", newline))
    expected = [[1, 0, 1, 1], [0, 0, 1, 1], [1, 1, 1, 1]]
    assert grid.free.dtype == np.bool_ and grid.free.astype(int).tolist() == expected
    assert (grid.height, grid.width) == (3, 4)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (MAP_TEXT.replace("OT..", "OT.."[:3]), "3 characters"),
        (MAP_TEXT.replace(".@G.", ".@S."), "swamp"),
        (MAP_TEXT.replace(".@G.", ".@W."), "water"),
        (MAP_TEXT.replace(".@G.", ".@?."), "unknown"),
        (MAP_TEXT.replace("height 3", "height 4"), "map rows"),
        (MAP_TEXT.replace("type octile", "type tile"), "type octile"),
        (MAP_TEXT.replace("width 4", "width x"), "width"),
    ],
)
def test_map_errors_name_the_line(tmp_path, text, message):
    with pytest.raises(BalanceBotError) as info:
        read_map(write(tmp_path, "bad.map", text))
    assert info.value.code == ErrorCode.INVALID_REQUEST
    assert message in info.value.message and "bad.map:" in info.value.message


SCEN_TEXT = (
    "version 1\n"
    "0\tmaps/x y.map\t4\t3\t0\t0\t3\t2\t3.41421\n"
    "1\tmaps/x y.map\t4\t3\t3\t0\t0\t2\t4.24264\n"
)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_scen_rows_columns_and_trailing_blank_lines(tmp_path, newline):
    rows = read_scen(write(tmp_path, "s.scen", SCEN_TEXT + "\n\n", newline))
    assert len(rows) == 2
    first = rows[0]
    assert first.map_name == "maps/x y.map" and (first.width, first.height) == (4, 3)
    assert first.start == (0, 0) and first.goal == (2, 3)  # (row, col) = (y, x)
    assert rows[1].start == (0, 3) and rows[1].optimal_length == pytest.approx(4.24264)


@pytest.mark.parametrize(
    "text",
    [
        SCEN_TEXT.replace("version 1", "version 2"),
        SCEN_TEXT.replace("\t3.41421", ""),
        SCEN_TEXT.replace("\t3\t2\t", "\t9\t2\t"),
        SCEN_TEXT.replace("3.41421", "abc"),
    ],
)
def test_scen_errors(tmp_path, text):
    with pytest.raises(BalanceBotError) as info:
        read_scen(write(tmp_path, "bad.scen", text))
    assert info.value.code == ErrorCode.INVALID_REQUEST


def test_berlin_is_crlf_and_parses():
    path = MOVINGAI / "Berlin_0_256.map"
    assert b"\r\n" in path.read_bytes()[:64]
    grid = read_map(path)
    assert grid.free.shape == (256, 256) and 0 < grid.free.mean() < 1


def test_sample_of_benchmark_rows_is_optimal():
    per_map = SAMPLE_ROWS // len(SAMPLE_MAPS)
    checked = 0
    for name in SAMPLE_MAPS:
        grid = read_map(MOVINGAI / f"{name}.map")
        rows = sorted(read_scen(MOVINGAI / f"{name}.map.scen"), key=lambda r: r.bucket)
        solver = GridAStar(grid.free)
        # Evenly spaced over the rows sorted by bucket: short and long queries alike.
        for i in np.linspace(0, len(rows) - 1, per_map).round().astype(int):
            row = rows[i]
            cells, cost = solver.solve(row.start, row.goal)
            assert abs(cost - row.optimal_length) <= tolerance(row.optimal_length), (name, i)
            assert grid.free[cells[:, 0], cells[:, 1]].all()
            checked += 1
    assert checked == per_map * len(SAMPLE_MAPS)


@pytest.mark.parametrize("peer", [True, False])
def test_bench_grid_cli_json(capsys, peer):
    m = MOVINGAI / "den011d.map"
    argv = ["bench", "grid", str(m), f"{m}.scen", "--limit", "4", "--json"]
    assert main(argv + ([] if peer else ["--no-peer"])) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is True and out["map"] == "den011d.map"
    assert out["queries"] == 4 and out["mismatches"] == 0
    assert 0 <= out["max_abs_error"] <= tolerance(10.0)
    assert 0 < out["time_per_query_ms"]["median"] <= out["time_per_query_ms"]["p90"]
    if peer:
        pytest.importorskip("pyastar2d")
        assert out["peer"]["name"] == "pyastar2d"
        assert out["peer"]["time_per_query_ms"]["median"] > 0
    else:
        assert out["peer"] is None


def test_bench_grid_cli_counts_mismatches(tmp_path, capsys):
    m = MOVINGAI / "den011d.map"
    lines = (MOVINGAI / "den011d.map.scen").read_text().splitlines()[:3]
    fields = lines[2].split("\t")
    fields[8] = str(float(fields[8]) + 1.0)  # a wrong optimum must be reported
    scen = write(tmp_path, "wrong.scen", "\n".join([*lines[:2], "\t".join(fields)]) + "\n")
    assert main(["bench", "grid", str(m), str(scen), "--no-peer", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["queries"] == 2 and out["mismatches"] == 1
    assert out["max_abs_error"] == pytest.approx(1.0, abs=1e-4)
    assert out["mismatch_examples"][0]["row"] == 1


def test_bench_grid_cli_bad_limit(capsys):
    m = MOVINGAI / "den011d.map"
    assert main(["bench", "grid", str(m), f"{m}.scen", "--limit", "0", "--json"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and out["error"]["code"] == "INVALID_REQUEST"
