"""gv-bake batch: content-hash caching, failures that do not stop the others, resumption."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gv.errors import GvInputError
from gv.tools.batch import load_manifest

MANIFEST = """
[batch]
output = "out"
jobs = 2

[[asset]]
name = "small"
kind = "sample"
options = { depth = 1 }

[[asset]]
name = "soft"
kind = "sample"
options = { depth = 2, shell = 0.3, brick-res = 8 }

[[asset]]
name = "broken"
kind = "sample"
options = { depth = 99 }
"""


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.tools.cli", *args], capture_output=True, text=True)


def summary(folder: Path) -> dict:
    return json.loads((folder / "out" / "batch-summary.json").read_text())


def test_batch_bakes_caches_and_reports(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text(MANIFEST)
    first = gv_bake("batch", str(manifest))
    assert first.returncode == 1, first.stderr  # one asset fails, the others still finish
    s = summary(tmp_path)
    status = {a["name"]: a["status"] for a in s["assets"]}
    assert status == {"small": "baked", "soft": "baked", "broken": "failed"}
    broken = next(a for a in s["assets"] if a["name"] == "broken")
    assert "depth 99" in broken["error"]
    outputs = sorted(p.name for p in (tmp_path / "out").glob("*.gvo"))
    assert len(outputs) == 2 and all(n.startswith(("small-", "soft-")) for n in outputs)
    for a in s["assets"]:
        if a["status"] == "baked":
            assert gv_bake("verify", a["output"]).returncode == 0
            assert a["bytes"] == Path(a["output"]).stat().st_size

    second = gv_bake("batch", str(manifest), "--jobs", "1")
    assert second.returncode == 1
    assert {a["name"]: a["status"] for a in summary(tmp_path)["assets"]} == {
        "small": "cached",
        "soft": "cached",
        "broken": "failed",
    }

    # an edited asset gets a new hash and is baked again; the unchanged one is not
    manifest.write_text(MANIFEST.replace("depth = 99", "depth = 1, radius = 0.5"))
    third = gv_bake("batch", str(manifest))
    assert third.returncode == 0, third.stderr
    assert {a["name"]: a["status"] for a in summary(tmp_path)["assets"]} == {
        "small": "cached",
        "soft": "cached",
        "broken": "baked",
    }


def test_interrupted_batch_redoes_only_what_is_missing(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text(MANIFEST.replace("depth = 99", "depth = 1"))
    assert gv_bake("batch", str(manifest)).returncode == 0
    outputs = {a["name"]: Path(a["output"]) for a in summary(tmp_path)["assets"]}
    # as if the batch had died before finishing "soft": its output is missing, and a
    # half-written temporary of it is lying around
    outputs["soft"].unlink()
    (tmp_path / "out" / f".{outputs['soft'].name}.abc.tmp").write_bytes(b"partial")
    before = outputs["small"].stat().st_mtime_ns
    assert gv_bake("batch", str(manifest)).returncode == 0
    status = {a["name"]: a["status"] for a in summary(tmp_path)["assets"]}
    assert status == {"small": "cached", "soft": "baked", "broken": "cached"}
    assert outputs["small"].stat().st_mtime_ns == before


def test_same_bytes_whatever_the_job_count(tmp_path: Path) -> None:
    for jobs in ("1", "2"):
        folder = tmp_path / jobs
        folder.mkdir()
        (folder / "m.toml").write_text(MANIFEST.replace("depth = 99", "depth = 1"))
        assert gv_bake("batch", str(folder / "m.toml"), "--jobs", jobs).returncode == 0
    a = sorted((tmp_path / "1" / "out").glob("*.gvo"))
    b = sorted((tmp_path / "2" / "out").glob("*.gvo"))
    assert [p.name for p in a] == [p.name for p in b]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize(
    "text, message",
    [
        ("[batch]\nouput = 'x'\n[[asset]]\nname='a'\nkind='sample'\n", "batch.ouput: unknown key"),
        ("[[asset]]\nname='a'\nkind='sample'\ncolour = 1\n", r"asset\[0\]\.colour: unknown key"),
        ("[[asset]]\nname='a'\nkind='sample'\n[[asset]]\nname='a'\nkind='sample'\n", "used twice"),
        ("[batch]\njobs = 0\n[[asset]]\nname='a'\nkind='sample'\n", "batch.jobs"),
        ("[batch]\n", "no \\[\\[asset\\]\\]"),
        ("[[asset]\n", "not valid TOML"),
    ],
)
def test_bad_manifests(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GvInputError, match=message) as err:
        load_manifest(path)
    assert str(path) in str(err.value)
    out = gv_bake("batch", str(path))
    assert out.returncode == 2 and out.stderr.count("\n") == 1


def test_unknown_key_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[batch]\noutput = 'x'\n\n[[asset]]\nname = 'a'\nkind = 'sample'\nflavour = 'x'\n")
    with pytest.raises(GvInputError, match=r"bad\.toml:7: asset\[0\]\.flavour"):
        load_manifest(path)
