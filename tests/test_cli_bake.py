"""gv-bake info / verify / sample as a user runs them: exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gv.version import __version__


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "s.gvo"
    out = gv_bake("sample", "-o", str(path), "--depth", "2")
    assert out.returncode == 0, out.stderr
    return path


def test_version() -> None:
    out = gv_bake("--version")
    assert out.returncode == 0 and __version__ in out.stdout


def test_info_text_and_json(sample: Path) -> None:
    out = gv_bake("info", str(sample))
    assert out.returncode == 0
    assert "density f16x1" in out.stdout and "level" in out.stdout
    info = json.loads(gv_bake("info", "--json", str(sample)).stdout)
    assert info["levels"]["0"] == {"empty": 0, "terminal": 0, "brick": 1}
    assert info["nodes"] == sum(sum(v.values()) for v in info["levels"].values())
    assert info["provenance"]["tool"] == "gv-bake sample"
    assert info["compression_ratio"] > 1.0


def test_verify_ok(sample: Path) -> None:
    out = gv_bake("verify", str(sample))
    assert out.returncode == 0 and "ok" in out.stdout


def test_corrupt_file_exit_2_one_line(sample: Path, tmp_path: Path) -> None:
    data = bytearray(sample.read_bytes())
    data[5000] ^= 0x10  # inside the first brick
    bad = tmp_path / "bad.gvo"
    bad.write_bytes(bytes(data))
    out = gv_bake("verify", str(bad))
    assert out.returncode == 2
    assert "checksum" in out.stderr
    bad.write_bytes(bytes(data[:3000]))
    for cmd in ("info", "verify"):
        out = gv_bake(cmd, str(bad))
        assert out.returncode == 2
        assert out.stderr.count("\n") == 1 and out.stderr.startswith("gv-bake: error: ")


def test_bad_usage_exit_2(tmp_path: Path) -> None:
    assert gv_bake("no-such-command").returncode == 2
    assert gv_bake("sample").returncode == 2  # -o missing
    out = gv_bake("sample", "-o", str(tmp_path / "missing" / "x.gvo"))
    assert out.returncode == 2 and "does not exist" in out.stderr
    out = gv_bake("sample", "-o", str(tmp_path / "x.gvo"), "--depth", "99")
    assert out.returncode == 2
    assert not (tmp_path / "x.gvo").exists()
