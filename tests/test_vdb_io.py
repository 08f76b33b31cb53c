"""gv-bake vdb and gv-bake export-vdb on grids made here with pyopenvdb, through the CLI.

Round-trip tolerance: the density channel is f16, whose spacing is 2^-11 relative (half an
ulp is the rounding error), so vdb → gvo → vdb keeps |a − b| ≤ 2^-11·|a| at the finest level.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopenvdb as vdb
import pytest

from gv.format.layout import BRICK, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.tools.mesh_volume import integrated_density

F16_REL = 2.0**-11


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def transform(h: float, t: tuple[float, float, float]) -> vdb.Transform:
    return vdb.createLinearTransform([[h, 0, 0, 0], [0, h, 0, 0], [0, 0, h, 0], [*t, 1]])


def smooth_fog() -> vdb.FloatGrid:
    """A smooth blob of density (voxel 0.1, offset transform) plus a constant active tile."""
    n = 40
    i = np.arange(n, dtype=np.float32)
    x, y, z = np.meshgrid(i, i, i, indexing="ij")  # pyopenvdb arrays are [x, y, z]
    r2 = ((x - 18.3) ** 2 + (y - 21.7) ** 2 + (z - 17.1) ** 2) / 12.0**2
    values = np.where(r2 < 1.0, (1.0 - r2) ** 2 * (0.6 + 0.4 * np.sin(0.4 * x)), 0.0).astype(np.float32)
    g = vdb.FloatGrid()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.transform = transform(0.1, (1.0, 2.0, 3.0))
    g.copyFromArray(values, ijk=(-7, 3, 5))
    g.fill((40, 8, 8), (55, 23, 23), 0.5, True)  # 16³ of constant: terminal in the octree
    return g


def dense(grid: vdb.FloatGrid, lo, shape) -> np.ndarray:
    a = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(a, ijk=tuple(int(c) for c in lo))
    return a


@pytest.fixture(scope="module")
def fog(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("fog")
    src = d / "fog.vdb"
    g = smooth_fog()
    vel = vdb.Vec3SGrid()
    vel.name = "vel"
    vel.fill((0, 0, 0), (3, 3, 3), (1.0, 0.0, 0.0), True)
    vdb.write(str(src), [g, vel])
    out = gv_bake("vdb", str(src), "-o", str(d / "fog.gvo"))
    assert out.returncode == 0, out.stderr
    return {"dir": d, "vdb": src, "gvo": d / "fog.gvo", "grid": g}


def test_fog_bake_verifies_and_transform_is_honoured(fog) -> None:
    assert gv_bake("verify", str(fog["gvo"])).returncode == 0
    with GvoFile(fog["gvo"]) as f:
        h = f.size / (f.layout.brick_res << f.max_depth)
        assert h == pytest.approx(0.1, rel=1e-12)
        # The root cube's voxel centres lie on the grid's lattice: origin + h/2 = T(integer).
        idx = (np.asarray(f.origin) + h / 2 - np.array([1.0, 2.0, 3.0])) / 0.1
        assert np.allclose(idx, np.rint(idx), atol=1e-6)
        # The active bounding box (voxel centres ± h/2) lies inside the root cube.
        lo, hi = fog["grid"].evalActiveVoxelBoundingBox()
        lo_world = np.array([1.0, 2.0, 3.0]) + 0.1 * (np.asarray(lo) - 0.5)
        hi_world = np.array([1.0, 2.0, 3.0]) + 0.1 * (np.asarray(hi) + 0.5)
        assert np.all(np.asarray(f.origin) <= lo_world + 1e-9) and np.all(
            np.asarray(f.origin) + f.size >= hi_world - 1e-9
        )


def test_only_active_blocks_are_bricks_and_constant_is_terminal(fog) -> None:
    g = fog["grid"]
    with GvoFile(fog["gvo"]) as f:
        b, depth = f.layout.brick_res, f.max_depth
        h = f.size / (b << depth)
        index0 = np.rint((np.asarray(f.origin) + h / 2 - np.array([1.0, 2.0, 3.0])) / 0.1).astype(int)
        active = set()
        for item in g.citerOnValues():  # voxels, and tiles that may span several blocks
            lo, hi = ((np.asarray(item[k]) - index0) // b for k in ("min", "max"))
            active.update(itertools.product(*(range(a, z + 1) for a, z in zip(lo, hi, strict=True))))
        # Walk the tree to get each deepest brick's block coordinates.
        deepest, stack = [], [(0, np.zeros(3, dtype=int))]
        terminal_deepest = 0
        while stack:
            i, c = stack.pop()
            n = f.nodes[i]
            if n["level"] == depth:
                if n["kind"] == BRICK:
                    deepest.append(tuple(c))
                terminal_deepest += int(n["kind"] == TERMINAL)
            elif n["child"] != NONE:
                stack.extend((int(n["child"]) + k, 2 * c + [k & 1, (k >> 1) & 1, k >> 2]) for k in range(8))
        assert deepest and set(deepest) <= active
        assert terminal_deepest >= 1  # the interior of the constant tile
        # ... and every active block whose values vary is one of them.
        varying = {key for key in active if np.ptp(dense(g, index0 + b * np.asarray(key), (b, b, b))) > 0}
        assert varying <= set(deepest)


def test_coarser_levels_are_box_filtered(fog) -> None:
    with GvoFile(fog["gvo"]) as f:
        r, checked = f.layout.brick_res, 0
        for n in f.nodes:
            if n["kind"] != BRICK or n["child"] == NONE:
                continue
            parent = f.read_brick(int(n["brick"]))["density"][1:-1, 1:-1, 1:-1, 0]
            fine = np.zeros((2 * r,) * 3, dtype=np.float32)
            for k in range(8):
                kid = f.nodes[int(n["child"]) + k]
                x, y, z = (k & 1) * r, ((k >> 1) & 1) * r, (k >> 2) * r
                if kid["kind"] == BRICK:
                    fine[z : z + r, y : y + r, x : x + r] = f.read_brick(int(kid["brick"]))["density"][
                        1:-1, 1:-1, 1:-1, 0
                    ]
                else:
                    fine[z : z + r, y : y + r, x : x + r] = kid["value"][0]
            box = fine.reshape(r, 2, r, 2, r, 2).mean(axis=(1, 3, 5))
            # Children are stored as f16, and so is the parent: two roundings apart at most.
            assert np.allclose(parent, box, rtol=3 * F16_REL, atol=1e-6)
            checked += 1
        assert checked >= 5
    # Box filtering keeps the integral: every level holds the same mass.
    masses = [integrated_density(fog["gvo"], level) for level in range(4)]
    assert np.allclose(masses, masses[-1], rtol=2e-3)


def test_round_trip_within_f16(fog) -> None:
    out = fog["dir"] / "back.vdb"
    res = gv_bake("export-vdb", str(fog["gvo"]), "-o", str(out))
    assert res.returncode == 0, res.stderr
    back = vdb.read(str(out), "density")
    assert back.gridClass == vdb.GridClass.FOG_VOLUME
    assert back.transform.voxelSize()[0] == pytest.approx(0.1, rel=1e-9)
    orig = fog["grid"]
    # Same world position for corresponding voxels: index offset between the two lattices.
    shift = np.asarray(back.transform.worldToIndex((1.0, 2.0, 3.0)))
    assert np.allclose(shift, np.rint(shift), atol=1e-6)
    shift = np.rint(shift).astype(int)
    lo, hi = orig.evalActiveVoxelBoundingBox()
    shape = tuple(int(x) for x in np.asarray(hi) - lo + 1)
    a = dense(orig, lo, shape)
    b = dense(back, np.asarray(lo) + shift, shape)
    assert np.all(np.abs(a - b) <= F16_REL * np.abs(a) + 1e-7)
    assert back.activeVoxelCount() == np.count_nonzero(a)


def test_active_tiles_of_every_size_are_baked(tmp_path: Path) -> None:
    """Values held by tiles of the tree's upper nodes (128³ and 8³ here) and by leaves all
    come back: the blocks to read are found by probing the tree's nodes, not its voxels."""
    from gv.tools.vdb_bake import bake_vdb
    from gv.tools.vdb_export import export_level

    g = vdb.FloatGrid()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.fill((0, 0, 0), (127, 127, 127), 0.5, True)  # one tile of a 4096³ node
    g.fill((128, 0, 0), (135, 7, 7), 0.75, True)  # one tile of a 128³ node
    i = np.arange(12, dtype=np.float32)
    g.copyFromArray((0.1 + 0.05 * np.add.outer(np.add.outer(i, i), i) / 33).astype(np.float32), ijk=(131, 20, 17))
    acc = g.getConstAccessor()
    assert (acc.getValueDepth((5, 5, 5)), acc.getValueDepth((130, 3, 3)), acc.getValueDepth((135, 25, 20))) == (1, 2, 3)
    src, gvo, back = tmp_path / "tiles.vdb", tmp_path / "tiles.gvo", tmp_path / "back.vdb"
    vdb.write(str(src), [g])
    bake_vdb(src, gvo)
    export_level(gvo, back)
    out = vdb.read(str(back), "density")
    shift = np.rint(np.asarray(out.transform.worldToIndex(g.transform.indexToWorld((0, 0, 0))))).astype(int)
    lo, hi = g.evalActiveVoxelBoundingBox()
    shape = tuple(int(x) for x in np.asarray(hi) - lo + 1)
    a, b = dense(g, lo, shape), dense(out, np.asarray(lo) + shift, shape)
    assert np.all(np.abs(a - b) <= F16_REL * np.abs(a) + 1e-7)
    with GvoFile(gvo) as f:  # the big tile's inside is a few coarse constant nodes, not 16³ blocks
        n = f.nodes
        coarse = (n["kind"] == TERMINAL) & (n["level"] <= f.max_depth - 3) & (n["value"][:, 0] == 0.5)
        assert coarse.any()


def test_export_coarser_level_and_vdb_print(fog) -> None:
    out = fog["dir"] / "level1.vdb"
    res = gv_bake("export-vdb", str(fog["gvo"]), "--level", "1", "-o", str(out))
    assert res.returncode == 0, res.stderr
    with GvoFile(fog["gvo"]) as f:
        h1 = f.size / (f.layout.brick_res << 1)
        mass = integrated_density(fog["gvo"], 1)
    g = vdb.read(str(out), "density")
    assert g.transform.voxelSize()[0] == pytest.approx(h1, rel=1e-9)
    lo, hi = g.evalActiveVoxelBoundingBox()
    values = dense(g, lo, tuple(int(x) for x in np.asarray(hi) - lo + 1))
    assert float(values.sum(dtype=np.float64)) * h1**3 == pytest.approx(mass, rel=1e-5)
    printed = subprocess.run(["vdb_print", "-l", str(out)], capture_output=True, text=True)
    assert printed.returncode == 0, printed.stderr
    assert "density" in printed.stdout and "fog volume" in printed.stdout


def test_level_set_becomes_density(tmp_path: Path) -> None:
    g = vdb.createLevelSetSphere(radius=1.0, center=(0.2, -0.1, 0.3), voxelSize=0.04)
    g.name = "surface"
    vdb.write(str(tmp_path / "ls.vdb"), [g])
    out = gv_bake("vdb", str(tmp_path / "ls.vdb"), "-o", str(tmp_path / "ls.gvo"))
    assert out.returncode == 0, out.stderr
    assert "level set" in out.stdout
    # Volume of the density with the one-voxel ramp: the sphere's, to O(h²).
    assert integrated_density(tmp_path / "ls.gvo") == pytest.approx(4 / 3 * math.pi, rel=3e-3)
    with GvoFile(tmp_path / "ls.gvo") as f:
        kinds = f.kind_counts_per_level()[f.max_depth]
        assert kinds["terminal"] > 0 and kinds["empty"] > 0  # the core and the outside
    res = gv_bake("export-vdb", str(tmp_path / "ls.gvo"), "-o", str(tmp_path / "back.vdb"))
    assert res.returncode == 0, res.stderr
    back = vdb.read(str(tmp_path / "back.vdb"), "density")
    centre = np.rint(back.transform.worldToIndex((0.2, -0.1, 0.3))).astype(int)
    acc = back.getConstAccessor()
    assert acc.getValue(tuple(int(c) for c in centre)) == 1.0  # a terminal node, filled
    far = centre + int(1.5 / 0.04)
    assert acc.getValue(tuple(int(c) for c in far)) == 0.0


def test_surface_export_is_a_level_set_of_the_same_sphere(tmp_path: Path) -> None:
    g = vdb.createLevelSetSphere(radius=1.0, center=(0.0, 0.0, 0.0), voxelSize=0.04)
    g.name = "surface"
    vdb.write(str(tmp_path / "ls.vdb"), [g])
    assert gv_bake("vdb", str(tmp_path / "ls.vdb"), "-o", str(tmp_path / "ls.gvo")).returncode == 0
    res = gv_bake("export-vdb", str(tmp_path / "ls.gvo"), "--surface", "-o", str(tmp_path / "s.vdb"))
    assert res.returncode == 0, res.stderr
    surface = vdb.read(str(tmp_path / "s.vdb"), "surface")
    assert surface.gridClass == vdb.GridClass.LEVEL_SET
    h = surface.transform.voxelSize()[0]
    acc = surface.getConstAccessor()
    # along the axes and diagonals, φ changes sign within one voxel of radius 1 and is
    # negative deep inside (a terminal tile), positive far outside (the background)
    for direction in ((1, 0, 0), (0, -1, 0), (0.6, 0.8, 0.0), (0.577, 0.577, -0.577)):
        d = np.asarray(direction) / np.linalg.norm(direction)
        inside = acc.getValue(tuple(int(c) for c in np.rint(surface.transform.worldToIndex(tuple(d * (1 - 2 * h))))))
        outside = acc.getValue(tuple(int(c) for c in np.rint(surface.transform.worldToIndex(tuple(d * (1 + 2 * h))))))
        assert inside < 0 < outside
    assert acc.getValue(tuple(int(c) for c in np.rint(surface.transform.worldToIndex((0.0, 0.0, 0.0))))) < 0
    assert acc.getValue(tuple(int(c) for c in np.rint(surface.transform.worldToIndex((1.5, 0.0, 0.0))))) > 0
    printed = subprocess.run(["vdb_print", "-l", str(tmp_path / "s.vdb")], capture_output=True, text=True)
    assert "level set" in printed.stdout and "surface" in printed.stdout


@pytest.mark.slow
def test_refusals_exit_2_and_leave_nothing(fog, tmp_path: Path) -> None:
    out = tmp_path / "x.gvo"
    res = gv_bake("vdb", str(fog["vdb"]), "--grid", "nope", "-o", str(out))
    assert res.returncode == 2 and "'density'" in res.stderr and "'vel'" in res.stderr
    res = gv_bake("vdb", str(fog["vdb"]), "--grid", "vel", "-o", str(out))
    assert res.returncode == 2 and "vec3s" in res.stderr and "float" in res.stderr
    res = gv_bake("vdb", str(tmp_path / "missing.vdb"), "-o", str(out))
    assert res.returncode == 2 and "no such file" in res.stderr
    (tmp_path / "junk.vdb").write_bytes(b"not a vdb file at all")
    res = gv_bake("vdb", str(tmp_path / "junk.vdb"), "-o", str(out))
    assert res.returncode == 2
    res = gv_bake("export-vdb", str(fog["gvo"]), "--level", "9", "-o", str(tmp_path / "x.vdb"))
    assert res.returncode == 2 and "level 9" in res.stderr
    res = gv_bake("export-vdb", str(fog["gvo"]), "-o", str(tmp_path / "nowhere" / "x.vdb"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    empty = vdb.FloatGrid()
    empty.name = "density"
    vdb.write(str(tmp_path / "empty.vdb"), [empty])
    res = gv_bake("vdb", str(tmp_path / "empty.vdb"), "-o", str(out))
    assert res.returncode == 2 and "no active voxels" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.vdb", "junk.vdb"]


def test_rotated_fog_volume_is_resampled_and_keeps_its_mass(tmp_path: Path) -> None:
    """A fog volume with a rotated, non-uniform transform is honoured: resampled onto an
    axis-aligned lattice of its smallest voxel edge, it keeps its total density (mass)."""
    g = smooth_fog()
    g.transform = vdb.createLinearTransform(
        [
            [0.08 * math.cos(0.5), 0.08 * math.sin(0.5), 0, 0],
            [-0.1 * math.sin(0.5), 0.1 * math.cos(0.5), 0, 0],
            [0, 0, 0.09, 0],
            [1.0, 2.0, 3.0, 1],
        ]
    )
    vdb.write(str(tmp_path / "tilted.vdb"), [g])
    res = gv_bake("vdb", str(tmp_path / "tilted.vdb"), "-o", str(tmp_path / "t.gvo"))
    assert res.returncode == 0, res.stderr
    lo, hi = g.evalActiveVoxelBoundingBox()
    values = dense(g, lo, tuple(int(x) for x in np.asarray(hi) - lo + 1))
    voxel_volume = 0.08 * 0.1 * 0.09
    mass = float(values.sum(dtype=np.float64)) * voxel_volume
    assert integrated_density(tmp_path / "t.gvo") == pytest.approx(mass, rel=0.02)
    with GvoFile(tmp_path / "t.gvo") as f:  # the world position survives the rotation
        centre = np.asarray(f.origin) + f.size / 2
    blob = np.asarray(g.transform.indexToWorld((18.3 - 7, 21.7 + 3, 17.1 + 5)))
    assert np.linalg.norm(centre - blob) < f.size / 2


def test_rotated_level_set_sphere_keeps_its_volume(tmp_path: Path) -> None:
    g = vdb.createLevelSetSphere(radius=1.0, center=(0.0, 0.0, 0.0), voxelSize=0.05)
    g.name = "surface"
    g.transform.rotate(0.7, vdb.Axis.Y)
    vdb.write(str(tmp_path / "ls.vdb"), [g])
    res = gv_bake("vdb", str(tmp_path / "ls.vdb"), "-o", str(tmp_path / "ls.gvo"))
    assert res.returncode == 0, res.stderr
    assert integrated_density(tmp_path / "ls.gvo") == pytest.approx(4 / 3 * math.pi, rel=0.01)


def test_resampling_beyond_the_limit_is_refused(tmp_path: Path, monkeypatch) -> None:
    from gv.errors import GvInputError
    from gv.tools import vdb_io

    g = smooth_fog()
    g.transform.rotate(0.3, vdb.Axis.Z)
    vdb.write(str(tmp_path / "tilted.vdb"), [g])
    monkeypatch.setattr(vdb_io, "MAX_RESAMPLE_VOXELS", 1000)
    with pytest.raises(GvInputError, match="axis-aligned grid"):
        vdb_io.read_source(tmp_path / "tilted.vdb")


def test_export_never_leaves_a_half_written_file(fog, tmp_path: Path) -> None:
    target = tmp_path / "keep.vdb"
    target.write_bytes(b"previous contents")
    bad = tmp_path / "bad.gvo"
    with GvoFile(fog["gvo"]) as f:
        inside = int(f.bricks["offset"][-1]) + 3  # inside the last brick: export fails midway
    data = bytearray(fog["gvo"].read_bytes())
    data[inside] ^= 0xFF
    bad.write_bytes(bytes(data))
    res = gv_bake("export-vdb", str(bad), "-o", str(target))
    assert res.returncode == 2 and "checksum" in res.stderr
    assert target.read_bytes() == b"previous contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.gvo", "keep.vdb"]
