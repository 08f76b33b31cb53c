"""The reader's fuzz target (tests/fuzz/fuzz_reader.py, atheris) over a seed corpus of small
real files and of the hostile files that once crashed the reader: each input ends in a
GvoFormatError or a result, in bounded memory (libFuzzer's RSS limit) and time (its
per-input timeout); any other exception, an out-of-memory or a hang fails the run.

The budget is a fixed number of inputs with a fixed seed, capped in wall time, so that a run
is short on CI's two cores and mostly the same from run to run.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.hostile import declared_bomb, rebuild, steal_brick_owner, zstd_rle_frame

from gv.tools.sample import bake_sphere

pytest.importorskip("atheris")

TARGET = Path(__file__).parent / "fuzz" / "fuzz_reader.py"
RUNS = 20000  # inputs per test run (about 1,000 a second on one core of a 2-core EPYC)
SECONDS = 25  # and at most this long
LIBFUZZER = ["-rss_limit_mb=1024", "-timeout=10", "-max_len=32768", "-print_final_stats=1"]


# libFuzzer's -rss_limit_mb reads the process's peak RSS, which Linux carries across exec
# from the process that forked it (pytest, holding what the suite's earlier tests used): a
# small shell forks the target, so the peak it reads is its own.
OWN_PEAK = ["/bin/sh", "-c", '"$@"; exit $?', "fuzz"]


def fuzz(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*OWN_PEAK, sys.executable, str(TARGET), *map(str, args), *LIBFUZZER, f"-artifact_prefix={cwd}/"],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=10 * SECONDS,
    )


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> list[Path]:
    """Small real files (both codecs), and the crashing inputs: a zstd bomb claiming 2^62
    bytes, one producing 4 MiB undeclared, 1,500 nested brackets of provenance, a brick table
    whose owner is wrong with every checksum valid."""
    folder = tmp_path_factory.mktemp("seeds")
    zstd = bake_sphere(folder / "zstd.gvo", depth=1, brick_res=4)
    raw = bake_sphere(folder / "raw.gvo", depth=1, brick_res=4, codec="none")
    return [
        zstd,
        raw,
        rebuild(zstd, folder / "bomb_claimed.gvo", stored={0: declared_bomb()}),
        rebuild(zstd, folder / "bomb_rle.gvo", stored={0: zstd_rle_frame(32, declared=None)}),
        rebuild(zstd, folder / "nested_provenance.gvo", provenance=b"[" * 1500 + b"]" * 1500),
        rebuild(zstd, folder / "wrong_owner.gvo", edit=steal_brick_owner),
    ]


def test_crashing_inputs_are_refused_by_the_fuzz_target(seeds: list[Path], tmp_path: Path) -> None:
    """Each seed run once through the target: the regression corpus."""
    out = fuzz(*seeds, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-4000:]
    assert out.stderr.count("Executed ") == len(seeds), out.stderr[-4000:]


@pytest.mark.slow
def test_fuzzing_the_reader_finds_nothing(seeds: list[Path], tmp_path: Path) -> None:
    corpus, found = tmp_path / "seeds", tmp_path / "found"
    corpus.mkdir()
    found.mkdir()
    for seed in seeds:
        (corpus / seed.name).write_bytes(seed.read_bytes())
    out = fuzz(found, corpus, f"-runs={RUNS}", "-seed=1", f"-max_total_time={SECONDS}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-4000:]
    runs = re.search(r"Done (\d+) runs", out.stderr)
    assert runs and int(runs.group(1)) > 0, out.stderr[-4000:]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(("crash-", "oom-", "timeout-", "leak-"))]
