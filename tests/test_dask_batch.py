"""gv-bake batch on a Dask cluster (a real LocalCluster of 2 worker processes): the same
outputs and summary as local processes, a worker killed mid-batch, a batch killed and rerun."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gv.format.verify import verify
from gv.tools.batch import AssetResult, load_manifest, run_batch, write_summary
from gv.tools.batch_dask import dask_client, run_batch_on_cluster


def manifest_text(count: int, depth: int, broken: bool = False) -> str:
    text = '[batch]\noutput = "out"\n'
    for i in range(count):
        radius = 0.5 + 0.4 * i / max(1, count - 1)
        text += f'\n[[asset]]\nname = "s{i}"\nkind = "sample"\noptions = {{ depth = {depth}, radius = {radius:.3f} }}\n'
    if broken:
        text += '\n[[asset]]\nname = "broken"\nkind = "sample"\noptions = { depth = 99 }\n'
    return text


def write_manifest(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.toml").write_text(text)
    return folder / "m.toml"


def stamp(path: str) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_ino, st.st_mtime_ns


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as c:
        yield c


@pytest.mark.slow  # a LocalCluster's start and its bakes
def test_cluster_batch_gives_the_local_outputs_and_summary(tmp_path: Path) -> None:
    text = manifest_text(3, 2, broken=True)
    local = load_manifest(write_manifest(tmp_path / "local", text))
    local_results = run_batch(local, jobs=2)
    write_summary(local_results, local.output / "batch-summary.json")
    cli = write_manifest(tmp_path / "cluster", text)
    proc = subprocess.run(
        [sys.executable, "-m", "gv.tools.cli", "batch", str(cli), "--workers", "2"], capture_output=True, text=True
    )
    assert proc.returncode == 1, proc.stderr  # the broken asset fails there too, the others finish
    assert "[4/4]" in proc.stderr  # gv's progress lines

    def comparable(folder: Path) -> list[dict]:
        doc = json.loads((folder / "out" / "batch-summary.json").read_text())
        assets = doc["assets"]
        for a in assets:
            a.pop("seconds")
            a["output"] = Path(a["output"]).name
        return assets

    assert comparable(tmp_path / "cluster") == comparable(tmp_path / "local")
    for r in local_results:
        if r.status == "baked":
            assert (tmp_path / "cluster" / "out" / Path(r.output).name).read_bytes() == Path(r.output).read_bytes()
    assert {r.status for r in local_results} == {"baked", "failed"}


@pytest.mark.slow  # a LocalCluster's start and its bakes
@pytest.mark.slow
def test_a_worker_killed_mid_batch(tmp_path: Path, client) -> None:
    manifest = load_manifest(write_manifest(tmp_path, manifest_text(6, 4)))
    killed: list[str] = []
    done_before: dict[str, tuple[int, int]] = {}

    def kill_a_busy_worker(result: AssetResult, done: int, total: int) -> None:
        if killed:
            return
        done_before[result.name] = stamp(result.output)
        for _ in range(200):  # a worker is busy on a bake within moments of the first result
            # the busiest: one bake running, and as many finished ones held as can be (a
            # cluster that recomputed lost results would bake those again)
            held = client.has_what()
            busy = sorted(
                ((addr, keys) for addr, keys in client.processing().items() if keys),
                key=lambda item: -len(held.get(item[0], ())),
            )
            if busy:
                addr, keys = busy[0]
                os.kill(client.run(os.getpid, workers=[addr])[addr], signal.SIGKILL)
                killed.extend(str(k) for k in keys)
                return
            time.sleep(0.01)

    results = run_batch_on_cluster(manifest, client, progress=kill_a_busy_worker)
    assert killed, "no worker was busy to be killed"
    assert [r.status for r in results] == ["baked"] * 6, [r.error for r in results]
    for r in results:
        report = verify(r.output)
        assert report.ok, report
    for name, before in done_before.items():  # done before the kill: not baked again
        assert stamp(next(r.output for r in results if r.name == name)) == before


@pytest.mark.slow  # a LocalCluster's start and its bakes
@pytest.mark.slow
def test_a_rerun_after_a_killed_batch_bakes_only_what_is_missing(tmp_path: Path, client) -> None:
    manifest_path = write_manifest(tmp_path, manifest_text(5, 4))
    out = tmp_path / "out"
    batch = subprocess.Popen(
        [sys.executable, "-m", "gv.tools.cli", "batch", str(manifest_path), "--workers", "1", "-q"],
        start_new_session=True,  # its scheduler, worker and bakes: one process group, killed at once
    )
    deadline = time.monotonic() + 60
    while not list(out.glob("*.gvo")) and time.monotonic() < deadline and batch.poll() is None:
        time.sleep(0.05)
    os.killpg(batch.pid, signal.SIGKILL)
    batch.wait()
    present = {p.name: stamp(str(p)) for p in out.glob("*.gvo")}
    assert 1 <= len(present) < 5, present

    with dask_client(client.scheduler.address) as by_address:  # as `--scheduler ADDRESS` connects
        results = run_batch_on_cluster(load_manifest(manifest_path), by_address)
    status = {Path(r.output).name: r.status for r in results}
    assert status == {name: "cached" if name in present else "baked" for name in status}
    for r in results:
        assert verify(r.output).ok
        if r.status == "cached":
            assert stamp(r.output) == present[Path(r.output).name]


@pytest.mark.parametrize(
    "flags", [["--workers", "2", "--jobs", "2"], ["--workers", "0"], ["--scheduler", "tcp://h:1", "--workers", "2"]]
)
def test_contradictory_cluster_options_are_refused_before_any_bake(tmp_path: Path, flags: list[str]) -> None:
    manifest = write_manifest(tmp_path, manifest_text(1, 1))
    proc = subprocess.run(
        [sys.executable, "-m", "gv.tools.cli", "batch", str(manifest), *flags], capture_output=True, text=True
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "--" in proc.stderr
    assert not (tmp_path / "out").exists()
