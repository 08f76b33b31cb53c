"""The writer is deterministic and atomic."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvError, GvInputError
from gv.format.builder import OctreeBuilder
from gv.format.channels import DENSITY, BrickLayout
from gv.format.reader import GvoFile
from gv.tools.sample import bake_sphere


def test_same_inputs_same_bytes(tmp_path: Path) -> None:
    a = bake_sphere(tmp_path / "a.gvo", depth=3)
    b = bake_sphere(tmp_path / "b.gvo", depth=3)
    assert a.read_bytes() == b.read_bytes()
    c = bake_sphere(tmp_path / "c.gvo", depth=3, radius=0.7)
    assert c.read_bytes() != a.read_bytes()


def test_file_mode_follows_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        p = bake_sphere(tmp_path / "m.gvo", depth=0)
    finally:
        os.umask(old)
    assert (p.stat().st_mode & 0o777) == 0o644


KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from gv.format.channels import BrickLayout, DENSITY
    from gv.format.writer import GvoWriter
    w = GvoWriter(sys.argv[1], BrickLayout(8, 1, (DENSITY,)), origin=(0, 0, 0), size=1.0)
    rng = np.random.default_rng(0)
    for i in range(100000):
        w.add_brick({"density": rng.random((10, 10, 10), dtype=np.float32)})
        if i == 10:
            print("writing", flush=True)
        time.sleep(0.001)
    """
)


@pytest.mark.parametrize("previous", [True, False])
def test_writer_killed_midway_leaves_previous_file(tmp_path: Path, previous: bool) -> None:
    target = tmp_path / "target.gvo"
    if previous:
        bake_sphere(target, depth=1)
    before = target.read_bytes() if previous else None
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(target)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    if previous:
        assert target.read_bytes() == before
        GvoFile(target).close()
    else:
        assert not target.exists()


def test_exception_midway_removes_temporary_and_keeps_target(tmp_path: Path) -> None:
    target = bake_sphere(tmp_path / "keep.gvo", depth=1)
    before = target.read_bytes()
    layout = BrickLayout(8, 1, (DENSITY,))
    with pytest.raises(GvInputError):
        with OctreeBuilder(target, layout, origin=(0, 0, 0), size=1.0) as b:
            b.set_brick(b.root, {"density": np.full((10, 10, 10), np.nan)})
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.gvo"]


def test_undecided_nodes_are_refused(tmp_path: Path) -> None:
    layout = BrickLayout(8, 1, (DENSITY,))
    with OctreeBuilder(tmp_path / "u.gvo", layout, origin=(0, 0, 0), size=1.0) as b:
        b.set_brick(b.root, {"density": np.zeros((10, 10, 10))})
        b.subdivide(b.root)
        with pytest.raises(GvError, match="never decided"):
            b.finish()
    assert list(tmp_path.iterdir()) == []


def test_missing_output_folder(tmp_path: Path) -> None:
    with pytest.raises(GvInputError, match="does not exist"):
        bake_sphere(tmp_path / "no" / "such" / "x.gvo")


def test_brick_geometry(tmp_path: Path) -> None:
    """Voxel centres follow docs/FILESPEC.md: border voxels continue the neighbour's lattice."""
    layout = BrickLayout(8, 1, (DENSITY,))
    with OctreeBuilder(tmp_path / "g.gvo", layout, origin=(-1.0, 0.0, 2.0), size=4.0) as b:
        b.set_brick(b.root, {"density": np.zeros((10, 10, 10))})
        kids = b.subdivide(b.root)
        c = b.voxel_centers(kids[1])  # child 1: +x half
        assert b.coords(kids[1]) == (1, 0, 0)
        np.testing.assert_allclose(c[1, 1, 1], [-1.0 + 2.0 + 0.125, 0.125, 2.125])
        np.testing.assert_allclose(c[1, 1, 0], [-1.0 + 2.0 - 0.125, 0.125, 2.125])  # border x = -1
        for k in kids:
            b.set_empty(k)
        b.finish()
