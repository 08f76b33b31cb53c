"""OpenVDB round trips that keep everything: a level set that is a signed distance over the
standard narrow band, colour as a vec3 ``Cd`` grid both ways, normals on request, the first
float grid taken when neither ``density`` nor ``surface`` is there, gv -> vdb -> gv.

Tolerances: density is f16 (half an ulp: 2^-11 relative), colour u8 (half a step: 0.5/255).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopenvdb as vdb
import pytest

F16_REL = 2.0**-11
U8_HALF = 0.5 / 255


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def vdb_print(path: Path) -> str:
    out = subprocess.run(["vdb_print", "-l", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def dense(grid, lo, shape, components: int = 1) -> np.ndarray:
    a = np.zeros(tuple(shape) + ((components,) if components > 1 else ()), dtype=np.float32)
    grid.copyToArray(a, ijk=tuple(int(c) for c in lo))
    return a


def coloured_fog() -> tuple[vdb.FloatGrid, vdb.Vec3SGrid]:
    """A smooth blob of density and a colour that varies across it, on one lattice."""
    n = 28
    i = np.arange(n, dtype=np.float32)
    x, y, z = np.meshgrid(i, i, i, indexing="ij")  # pyopenvdb arrays are [x, y, z]
    r2 = ((x - 13.2) ** 2 + (y - 14.1) ** 2 + (z - 12.7) ** 2) / 11.0**2
    inside = r2 < 1.0
    xf = vdb.createLinearTransform([[0.05, 0, 0, 0], [0, 0.05, 0, 0], [0, 0, 0.05, 0], [0.3, -0.2, 0.1, 1]])
    density = vdb.FloatGrid()
    density.name, density.gridClass, density.transform = "smoke", vdb.GridClass.FOG_VOLUME, xf
    density.copyFromArray((np.clip(1.0 - r2, 0.0, None) ** 1.5).astype(np.float32), ijk=(4, -9, 2))
    rgb = np.stack([x / n, 1.0 - y / n, 0.5 + 0.4 * np.sin(z / 4)], axis=-1)
    colour = vdb.Vec3SGrid()
    colour.name, colour.transform = "Cd", xf
    colour.copyFromArray(np.where(inside[..., None], rgb, 0.0).astype(np.float32), ijk=(4, -9, 2))
    return density, colour


@pytest.fixture(scope="module")
def fog(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("cfog")
    density, colour = coloured_fog()
    vel = vdb.Vec3SGrid()
    vel.name = "vel"
    vel.fill((0, 0, 0), (2, 2, 2), (1.0, 0.0, 0.0), True)
    vdb.write(str(d / "in.vdb"), [vel, density, colour])
    res = gv_bake("vdb", str(d / "in.vdb"), "-o", str(d / "in.gvo"))
    assert res.returncode == 0, res.stderr
    return {"dir": d, "gvo": d / "in.gvo", "density": density, "colour": colour, "stdout": res.stdout}


def shift_between(a: vdb.GridBase, b) -> np.ndarray:
    """Index offset that maps a voxel of ``a`` onto the voxel of ``b`` at the same place."""
    s = np.asarray(b.transform.worldToIndex(a.transform.indexToWorld((0, 0, 0))))
    assert np.allclose(s, np.rint(s), atol=1e-6)
    return np.rint(s).astype(int)


def test_first_float_grid_is_taken_and_said(fog) -> None:
    assert "'smoke'" in fog["stdout"] and "first float grid" in fog["stdout"]
    assert "colour from 'Cd'" in fog["stdout"]


def test_cd_grid_is_baked_to_colour_and_exported_as_cd(fog) -> None:
    out = fog["dir"] / "back.vdb"
    res = gv_bake("export-vdb", str(fog["gvo"]), "-o", str(out))
    assert res.returncode == 0, res.stderr
    printed = vdb_print(out)
    assert "Cd" in printed and "vec3s" in printed and "density" in printed
    back = vdb.read(str(out), "Cd")
    assert back.vectorType == vdb.VectorType.INVARIANT
    src = fog["colour"]
    lo, hi = fog["density"].evalActiveVoxelBoundingBox()
    shape = np.asarray(hi) - lo + 1
    a = dense(src, lo, shape, 3)
    b = dense(back, np.asarray(lo) + shift_between(src, back), shape, 3)
    held = dense(fog["density"], lo, shape) > 0  # colour is kept where there is density
    assert held.sum() > 1000
    assert np.max(np.abs(a[held] - b[held])) <= U8_HALF + 1e-6


def test_gv_vdb_gv_keeps_density_within_f16(fog, tmp_path: Path) -> None:
    first = tmp_path / "first.vdb"
    assert gv_bake("export-vdb", str(fog["gvo"]), "-o", str(first)).returncode == 0
    res = gv_bake("vdb", str(first), "-o", str(tmp_path / "again.gvo"))
    assert res.returncode == 0, res.stderr
    assert "'density'" in res.stdout and "first float grid" not in res.stdout
    second = tmp_path / "second.vdb"
    assert gv_bake("export-vdb", str(tmp_path / "again.gvo"), "-o", str(second)).returncode == 0
    for name, comps, tol in (("density", 1, F16_REL), ("Cd", 3, 0.0)):
        a_grid, b_grid = vdb.read(str(first), name), vdb.read(str(second), name)
        lo, hi = a_grid.evalActiveVoxelBoundingBox()
        shape = np.asarray(hi) - lo + 1
        a = dense(a_grid, lo, shape, comps)
        b = dense(b_grid, np.asarray(lo) + shift_between(a_grid, b_grid), shape, comps)
        assert np.count_nonzero(a) > 1000
        assert np.all(np.abs(a - b) <= tol * np.abs(a) + U8_HALF * (comps == 3) + 1e-7), name
    # ... and against the grid first baked: density within one f16 rounding.
    src, back = fog["density"], vdb.read(str(second), "density")
    lo, hi = src.evalActiveVoxelBoundingBox()
    shape = np.asarray(hi) - lo + 1
    a, b = dense(src, lo, shape), dense(back, np.asarray(lo) + shift_between(src, back), shape)
    assert np.all(np.abs(a - b) <= F16_REL * np.abs(a) + 1e-7)


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("sphere")
    g = vdb.createLevelSetSphere(radius=1.0, center=(0.1, 0.0, -0.05), voxelSize=0.04)
    g.name = "surface"
    vdb.write(str(d / "ls.vdb"), [g])
    assert gv_bake("vdb", str(d / "ls.vdb"), "-o", str(d / "ls.gvo")).returncode == 0
    return {"dir": d, "gvo": d / "ls.gvo", "centre": np.array([0.1, 0.0, -0.05]), "h": 0.04}


def active_distances(grid) -> tuple[np.ndarray, np.ndarray]:
    """(φ, world positions) of every active voxel."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    shape = np.asarray(hi) - lo + 1
    values = np.full(tuple(shape), grid.background, dtype=np.float32)
    grid.copyToArray(values, ijk=tuple(int(c) for c in lo))
    mask = np.zeros(tuple(shape), dtype=bool)
    acc = grid.getConstAccessor()
    idx = np.argwhere(np.abs(values) < grid.background)  # inside the band: active in a level set
    for i in idx[:: max(1, len(idx) // 4000)]:
        mask[tuple(i)] = acc.isValueOn(tuple(int(c) for c in i + lo))
    picked = np.argwhere(mask)
    world = np.array([grid.transform.indexToWorld(tuple(int(c) for c in p + lo)) for p in picked])
    return values[mask], world


@pytest.mark.parametrize("band", [3, 5])
def test_surface_is_a_signed_distance_over_the_narrow_band(sphere, band: int) -> None:
    out = sphere["dir"] / f"s{band}.vdb"
    args = ["export-vdb", str(sphere["gvo"]), "--surface", "-o", str(out)]
    res = gv_bake(*args, *(["--band", str(band)] if band != 3 else []))
    assert res.returncode == 0, res.stderr
    printed = vdb_print(out)
    assert "surface" in printed and "level set" in printed
    ls = vdb.read(str(out), "surface")
    h = ls.transform.voxelSize()[0]
    assert ls.gridClass == vdb.GridClass.LEVEL_SET
    assert ls.background == pytest.approx(band * h, rel=1e-6)
    phi, world = active_distances(ls)
    exact = np.linalg.norm(world - sphere["centre"], axis=1) - 1.0
    # Band voxels reach (band − ½)·h out on both sides, and hold the distance to the sphere to
    # a small fraction of a voxel (the ½ isosurface of a trilinear f16 density, meshed).
    assert phi.min() < -(band - 1) * h and phi.max() > (band - 1) * h
    assert np.max(np.abs(phi - exact)) < 0.1 * h
    acc = ls.getConstAccessor()
    centre = tuple(int(c) for c in np.rint(ls.transform.worldToIndex(tuple(sphere["centre"]))))
    assert acc.getValue(centre) == pytest.approx(-band * h) and not acc.isValueOn(centre)


def test_normals_on_request(sphere, tmp_path: Path) -> None:
    plain = tmp_path / "plain.vdb"
    assert gv_bake("export-vdb", str(sphere["gvo"]), "-o", str(plain)).returncode == 0
    assert [g.name for g in vdb.readAllGridMetadata(str(plain))] == ["density"]
    out = tmp_path / "n.vdb"
    res = gv_bake("export-vdb", str(sphere["gvo"]), "--normals", "-o", str(out))
    assert res.returncode == 0, res.stderr
    normals = vdb.read(str(out), "N")
    assert normals.vectorType == vdb.VectorType.COVARIANT_NORMALIZE
    checked = 0
    for d in np.array([[1, 0, 0], [0, -1, 0], [0.6, 0.8, 0], [0.577, -0.577, 0.577]]):
        d = d / np.linalg.norm(d)
        ijk = np.rint(normals.transform.worldToIndex(tuple(sphere["centre"] + d))).astype(int)
        n = np.asarray(normals.getConstAccessor().getValue(tuple(int(c) for c in ijk)))
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-4)
        assert float(n @ d) > 0.99  # the outward radial direction
        checked += 1
    assert checked == 4


def test_surface_of_a_thin_fog_is_refused(fog, tmp_path: Path) -> None:
    thin = vdb.FloatGrid()
    thin.name = "density"
    thin.fill((0, 0, 0), (20, 20, 20), 0.2, True)
    vdb.write(str(tmp_path / "thin.vdb"), [thin])
    assert gv_bake("vdb", str(tmp_path / "thin.vdb"), "-o", str(tmp_path / "thin.gvo")).returncode == 0
    res = gv_bake("export-vdb", str(tmp_path / "thin.gvo"), "--surface", "-o", str(tmp_path / "x.vdb"))
    assert res.returncode == 2 and "no surface" in res.stderr
    assert not (tmp_path / "x.vdb").exists()


def test_terminal_colour_is_exported(tmp_path: Path) -> None:
    from gv.format.layout import TERMINAL
    from gv.format.reader import GvoFile
    from gv.tools.sample import COLOUR

    assert gv_bake("sample", "-o", str(tmp_path / "s.gvo")).returncode == 0
    with GvoFile(tmp_path / "s.gvo") as f:
        assert int(np.sum(f.nodes["kind"] == TERMINAL)) > 0  # the dense core
    assert gv_bake("export-vdb", str(tmp_path / "s.gvo"), "-o", str(tmp_path / "s.vdb")).returncode == 0
    cd = vdb.read(str(tmp_path / "s.vdb"), "Cd")
    centre = tuple(int(c) for c in np.floor(cd.transform.worldToIndex((0.0, 0.0, 0.0))))
    acc = cd.getConstAccessor()
    assert acc.isValueOn(centre)
    assert np.allclose(acc.getValue(centre), COLOUR[:3], atol=U8_HALF)


def test_stored_normals_are_exported(tmp_path: Path) -> None:
    from gv.format.layout import BRICK, NONE
    from gv.format.reader import GvoFile
    from gv.pipelines import bake_hypertexture

    gvo = tmp_path / "n.gvo"
    bake_hypertexture(gvo, {"normals": True}, depth=1)
    res = gv_bake("export-vdb", str(gvo), "--normals", "-o", str(tmp_path / "n.vdb"))
    assert res.returncode == 0, res.stderr
    normals = vdb.read(str(tmp_path / "n.vdb"), "N")
    checked = 0
    with GvoFile(gvo) as f:
        b, border = f.layout.brick_res, f.layout.border
        deepest, stack = [], [(0, np.zeros(3, dtype=int))]  # (node, block coordinates) of the deepest bricks
        while stack:
            i, c = stack.pop()
            n = f.nodes[i]
            if n["level"] == f.max_depth and n["kind"] == BRICK:
                deepest.append((i, c))
            elif n["level"] < f.max_depth and n["child"] != NONE:
                stack.extend((int(n["child"]) + k, 2 * c + [k & 1, (k >> 1) & 1, k >> 2]) for k in range(8))
        for node, coords in deepest[:6]:
            voxels = f.read_brick(int(f.nodes["brick"][node]))["normal"]
            stored = voxels[border:-border, border:-border, border:-border]
            lo = coords * b
            want = stored.transpose(2, 1, 0, 3)  # [x, y, z] like pyopenvdb's arrays
            got = dense(normals, lo, (b, b, b), 3)
            length = np.linalg.norm(want, axis=-1)
            held = length > 0.5  # where the bake found a gradient
            assert np.allclose(got[held], want[held] / length[held][:, None], atol=1e-5)
            checked += int(held.sum())
    assert checked >= 100


def test_colour_on_another_lattice_is_interpolated(tmp_path: Path) -> None:
    """A Cd grid with twice the voxel size and a shifted origin: trilinear interpolation of a
    colour linear in position is exact, so each density voxel gets the colour of its centre."""
    density, _ = coloured_fog()
    density.name = "density"
    xf = vdb.createLinearTransform([[0.1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 0.1, 0], [0.27, -0.66, -0.03, 1]])
    n = 24
    i = np.arange(n, dtype=np.float64)
    gx, gy, gz = np.meshgrid(i, i, i, indexing="ij")
    world = [0.27 + 0.1 * gx, -0.66 + 0.1 * gy, -0.03 + 0.1 * gz]  # index (0,0,0) is at the translation

    def linear(x, y, z):  # inside [0, 1] over the fog, which u8 would clamp
        return np.stack([0.2 + 0.3 * x, 0.8 - 0.25 * y, 0.5 + 0.2 * (z - x)], axis=-1)

    colour = vdb.Vec3SGrid()
    colour.name, colour.transform = "Cd", xf
    colour.copyFromArray(linear(*world).astype(np.float32), ijk=(0, 0, 0))
    vdb.write(str(tmp_path / "in.vdb"), [density, colour])
    assert gv_bake("vdb", str(tmp_path / "in.vdb"), "-o", str(tmp_path / "in.gvo")).returncode == 0
    assert gv_bake("export-vdb", str(tmp_path / "in.gvo"), "-o", str(tmp_path / "out.vdb")).returncode == 0
    back, dens = vdb.read(str(tmp_path / "out.vdb"), "Cd"), vdb.read(str(tmp_path / "out.vdb"), "density")
    lo, hi = dens.evalActiveVoxelBoundingBox()
    shape = np.asarray(hi) - lo + 1
    got = dense(back, lo, shape, 3)
    held = np.argwhere(dense(dens, lo, shape) > 0)
    centres = np.array([back.transform.indexToWorld(tuple(int(c) for c in p + lo)) for p in held[::7]])
    inside = np.all((centres > [0.27, -0.66, -0.03]) & (centres < [0.27 + 2.3, -0.66 + 2.3, -0.03 + 2.3]), axis=1)
    assert inside.sum() > 500
    want = linear(*centres[inside].T)
    assert np.max(np.abs(got[tuple(held[::7][inside].T)] - want)) <= U8_HALF + 1e-5
