"""What the commands report having skipped or loaded, as a user runs them: ``gv-bake
hypertexture`` against a dense bake of the same depth, ``gv-render`` against the file."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gv.format.reader import GvoFile

DEPTH, BRICK = 3, 8


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def gv_render(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_render", *args], capture_output=True, text=True)


def number(text: str) -> int:
    return int(text.replace(",", ""))


def bake(folder: Path, *extra: str) -> tuple[Path, dict, str]:
    path, summary = folder / "torus.gvo", folder / "torus.json"
    args = ("--max-depth", str(DEPTH), "--brick", str(BRICK), "-o", str(path), "--json", str(summary), *extra)
    out = gv_bake("hypertexture", "--shape", "torus", *args)
    assert out.returncode == 0, out.stderr
    return path, json.loads(summary.read_text(encoding="utf-8")), out.stdout


@pytest.fixture(scope="module")
def torus(tmp_path_factory) -> tuple[Path, dict, str]:
    return bake(tmp_path_factory.mktemp("reports"))


@pytest.mark.parametrize("normals", [False, True])
def test_bake_reports_what_it_skipped_against_a_dense_bake(torus, tmp_path, normals) -> None:
    path, doc, stdout = bake(tmp_path, "--normals") if normals else torus
    report = doc["against_dense"]
    assert (report["depth"], report["brick"]) == (DEPTH, BRICK)
    side = BRICK + 2 + (2 if normals else 0)  # the border voxel, and one more for the normals' gradients
    n = report["octaves"]
    for level, (lv, table) in enumerate(zip(report["levels"], doc["levels"], strict=True)):
        dense = 8**level * side**3  # every node of the level as a brick
        computed = table["brick"] + table["empty_sampled"] + table["terminal_sampled"]  # the shell nodes
        assert lv["dense_voxels"] == dense and lv["voxels"] + lv["skipped_voxels"] == dense
        assert lv["skipped_voxels"] == (8**level - computed) * side**3
        assert lv["dense_octaves"] == dense * n
        assert 0 <= lv["evaluated"] <= lv["voxels"] * n
        skipped = lv["skipped_nodes"] + lv["skipped_nyquist"] + lv["skipped_early_termination"]
        assert min(lv["skipped_nodes"], lv["skipped_nyquist"], lv["skipped_early_termination"]) >= 0
        assert lv["evaluated"] + skipped == lv["dense_octaves"]
    total = report["total"]
    assert report["levels"][0]["skipped_voxels"] == 0  # the root is always computed
    assert total["skipped_voxels"] > 0  # the torus's hole and surroundings are empty nodes at level 2
    assert total["evaluated"] == doc["octaves"] < total["dense_octaves"]
    with GvoFile(path) as f:
        assert len(f.bricks) == doc["bricks"]
    # the human summary says the same as the JSON document
    voxels = re.search(r"voxels: ([\d,]+) computed of ([\d,]+) in a dense bake of depth (\d+)", stdout)
    octaves = re.search(r"octaves: ([\d,]+) evaluated of ([\d,]+) in a dense bake", stdout)
    assert voxels and octaves, stdout
    assert (number(voxels[1]), number(voxels[2]), int(voxels[3])) == (total["voxels"], total["dense_voxels"], DEPTH)
    assert (number(octaves[1]), number(octaves[2])) == (total["evaluated"], total["dense_octaves"])
    assert f"{total['skipped_voxels']:,} skipped in empty/terminal nodes" in stdout


def view_stats(path: Path, distance: float, width: int) -> dict:
    out = gv_render(
        str(path), "--camera", f"orbit:{distance},30,35", "--width", str(width), "--height", str(width),
        "--density-scale", "10",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = dict(re.findall(r"^(\S.*?)\s{2,}(.+)$", out.stdout, flags=re.M))
    assert rows["converged"] == "yes"
    read = re.fullmatch(r"([\d,]+) of ([\d,]+) in the file \(.*%\)", rows["bytes read"])
    resident = re.fullmatch(r"([\d,]+) of ([\d,]+) in the file \(.*%\)", rows["bricks resident"])
    assert read and resident, out.stdout
    levels = {int(k): (int(a), int(b)) for k, a, b in re.findall(r"(\d+): (\d+)/(\d+)", rows["resident per level"])}
    return {
        "bytes_read": number(read[1]), "file_bytes": number(read[2]),
        "resident": number(resident[1]), "in_file": number(resident[2]),
        "levels": levels, "deepest": int(rows["deepest level resident"]),
    }  # fmt: skip


def test_render_reports_bytes_and_bricks_against_the_file(torus) -> None:
    path = torus[0]
    with GvoFile(path) as f:
        in_file = len(f.bricks)
    near, far = view_stats(path, 2.5, 64), view_stats(path, 30.0, 32)
    for v in (near, far):
        assert v["file_bytes"] == path.stat().st_size
        assert 0 < v["bytes_read"] <= v["file_bytes"]
        assert v["in_file"] == in_file and 0 < v["resident"] <= in_file
        assert sum(b for _, b in v["levels"].values()) == in_file
        assert sum(a for a, _ in v["levels"].values()) == v["resident"]
        assert all(a <= b for a, b in v["levels"].values())
    # a close view needs the finest level; from 30 units the whole torus is a few pixels wide
    assert near["deepest"] == DEPTH and far["deepest"] < DEPTH
    assert far["resident"] < near["resident"] and far["bytes_read"] < near["bytes_read"]
