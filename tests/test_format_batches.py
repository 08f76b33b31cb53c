"""Nodes decided in batches give the file that one call per node gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvError, GvInputError
from gv.format.builder import BrickQueue, OctreeBuilder
from gv.format.channels import COLOR, DENSITY, NORMAL, BrickLayout
from gv.format.reader import GvoFile

LAYOUT = BrickLayout(8, 1, (DENSITY, COLOR, NORMAL))
SIDE = LAYOUT.side


def bricks(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "density": rng.random((n, SIDE, SIDE, SIDE), dtype=np.float32) * 3 - 1,
        "color": rng.random((n, SIDE, SIDE, SIDE, 4), dtype=np.float32) * 1.4 - 0.2,  # clipped to [0, 1]
        "normal": rng.random((n, SIDE, SIDE, SIDE, 3), dtype=np.float32) * 2 - 1,
    }


def build(path: Path, batched: bool) -> Path:
    """Root and level 1 bricks, level 2: every kind of node, decided one way or the other."""
    voxels = bricks(1 + 8 + 8)
    core = {"density": 1.0, "color": (0.2, 0.4, 0.6, 1.0)}
    with OctreeBuilder(path, LAYOUT, origin=(0, 0, 0), size=1.0) as b:
        if batched:
            b.set_bricks([b.root], {k: v[:1] for k, v in voxels.items()})
            kids = b.subdivide_many([b.root])[0]
            b.set_bricks(kids, {k: v[1:9] for k, v in voxels.items()})
            grand = b.subdivide_many(kids[[2, 5]]).reshape(-1)
            b.set_empties(grand[:3])
            b.set_terminals(grand[3:5], core)
            b.set_bricks(grand[5:13], {k: v[9:17] for k, v in voxels.items()})
            b.set_empties(grand[13:])
            b.set_empties([])  # an empty batch changes nothing
            b.set_bricks([], {k: v[:0] for k, v in voxels.items()})
        else:
            b.set_brick(b.root, {k: v[0] for k, v in voxels.items()})
            kids = b.subdivide(b.root)
            for i, kid in enumerate(kids):
                b.set_brick(kid, {k: v[1 + i] for k, v in voxels.items()})
            grand = b.subdivide(kids[2]) + b.subdivide(kids[5])
            for node in grand[:3] + grand[13:]:
                b.set_empty(node)
            for node in grand[3:5]:
                b.set_terminal(node, core)
            for i, node in enumerate(grand[5:13]):
                b.set_brick(node, {k: v[9 + i] for k, v in voxels.items()})
        b.finish()
    return path


def test_batches_write_the_same_bytes(tmp_path: Path) -> None:
    one = build(tmp_path / "one.gvo", batched=False)
    many = build(tmp_path / "many.gvo", batched=True)
    assert one.read_bytes() == many.read_bytes()


def test_node_stats_are_those_of_the_stored_values(tmp_path: Path) -> None:
    path = build(tmp_path / "s.gvo", batched=True)
    with GvoFile(path) as f:
        bricked = np.flatnonzero(f.nodes["brick"] != 0xFFFFFFFF)
        assert len(bricked) == 17
        for node in bricked:
            rec = f.nodes[node]
            stored = f.read_brick(int(rec["brick"]))
            flat = np.concatenate([stored[c.name].reshape(-1, c.components) for c in LAYOUT.channels], axis=1)
            inner = np.concatenate(
                [stored[c.name][1:9, 1:9, 1:9].reshape(-1, c.components) for c in LAYOUT.channels], axis=1
            )
            np.testing.assert_array_equal(rec["min"], flat.min(axis=0))
            np.testing.assert_array_equal(rec["max"], flat.max(axis=0))
            np.testing.assert_allclose(rec["value"], inner.mean(axis=0, dtype=np.float64), rtol=0, atol=1e-6)
        assert f.nodes["max"][bricked][:, 1:5].max() == 1.0  # colour clipped as stored


def test_bad_batches_are_refused_before_anything_is_written(tmp_path: Path) -> None:
    voxels = bricks(2)
    with OctreeBuilder(tmp_path / "bad.gvo", LAYOUT, origin=(0, 0, 0), size=1.0) as b:
        b.set_bricks([b.root], {k: v[:1] for k, v in voxels.items()})
        kids = b.subdivide_many([b.root])[0]
        with pytest.raises(GvInputError, match="2 bricks given for 3 nodes"):
            b.set_bricks(kids[:3], voxels)
        with pytest.raises(GvError, match="decided twice"):
            b.set_bricks([kids[0], kids[0]], voxels)
        with pytest.raises(GvError, match="already decided"):
            b.set_empties([kids[0], b.root])
        with pytest.raises(GvError, match="does not exist"):
            b.set_terminals([kids[0], 99], {"density": 1.0})
        bad = dict(voxels, density=np.where(np.arange(SIDE) == 3, np.nan, voxels["density"]))
        with pytest.raises(GvInputError, match="non-finite"):
            b.set_bricks(kids[:2], bad)
        with pytest.raises(GvInputError, match="shape"):
            b.set_bricks(kids[:2], dict(voxels, color=voxels["color"][..., :3]))
        assert b.brick_count == 1
        b.set_bricks(kids[:2], voxels)
        with pytest.raises(GvError, match="is not one"):
            b.subdivide_many(kids[:3])
        b.subdivide_many(kids[:1])
        with pytest.raises(GvError, match="already subdivided"):
            b.subdivide_many(kids[:2])
        assert b.brick_count == 3


@pytest.mark.parametrize("size", [1, 3, 100])
def test_a_queue_of_bricks_writes_what_single_calls_write(tmp_path: Path, size: int) -> None:
    voxels = bricks(9)
    with OctreeBuilder(tmp_path / "one.gvo", LAYOUT, origin=(0, 0, 0), size=1.0) as b:
        b.set_brick(b.root, {k: v[0] for k, v in voxels.items()})
        for i, kid in enumerate(b.subdivide(b.root)):
            b.set_brick(kid, {k: v[1 + i] for k, v in voxels.items()})
            for grand in b.subdivide(kid):
                b.set_empty(grand)
        b.finish()
    with OctreeBuilder(tmp_path / "queued.gvo", LAYOUT, origin=(0, 0, 0), size=1.0) as b:
        queue = BrickQueue(b, subdivide=True, size=size)
        queue.add(b.root, {k: v[0] for k, v in voxels.items()})
        kids = queue.finish()
        assert kids == list(range(1, 9))
        queue = BrickQueue(b, subdivide=True, size=size)
        for i, kid in enumerate(kids):
            queue.add(kid, {k: v[1 + i] for k, v in voxels.items()})
        b.set_empties(queue.finish())
        b.finish()
    assert (tmp_path / "one.gvo").read_bytes() == (tmp_path / "queued.gvo").read_bytes()
