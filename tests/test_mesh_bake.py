"""gv-bake mesh and gv-bake csg on real sample meshes (pymeshlab's) and manifold3d solids.

Tolerances: baked volumes converge as O(h²) to the polygon's volume (the density ramp is
one voxel wide and centred on the surface); at depth 3 a unit sphere (64³ voxels over
the root cube) measured 0.07% off its polygon and 0.03% off 4/3·π, so 0.3% is asserted.
"""

from __future__ import annotations

import importlib.resources
import math
import subprocess
import sys
from pathlib import Path

import manifold3d as mf
import numpy as np
import pytest
import trimesh

from gv.format.layout import BRICK, NONE
from gv.format.reader import GvoFile
from gv.tools.mesh_bake import bake_mesh
from gv.tools.mesh_io import load_mesh, srgb_to_linear
from gv.tools.mesh_repair import repair, signed_volume
from gv.tools.mesh_volume import integrated_density

SAMPLES = Path(str(importlib.resources.files("pymeshlab") / "tests" / "sample_meshes"))


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def manifold_arrays(m: mf.Manifold) -> tuple[np.ndarray, np.ndarray]:
    mesh = m.to_mesh()
    return np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)


def deepest_surface_voxels(path: Path, lo: float = 0.05, hi: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """World positions and RGBA of the deepest level's voxels inside the anti-aliased surface."""
    pts, cols = [], []
    with GvoFile(path) as f:
        b = f.layout.brick_res
        stack = [(0, np.zeros(3, dtype=np.int64))]
        while stack:
            i, c = stack.pop()
            n = f.nodes[i]
            if n["kind"] != BRICK:
                continue
            if n["child"] != NONE:
                stack.extend((int(n["child"]) + k, 2 * c + [k & 1, (k >> 1) & 1, k >> 2]) for k in range(8))
                continue
            brick = f.read_brick(int(n["brick"]))
            dens, rgba = brick["density"][1:-1, 1:-1, 1:-1, 0], brick["color"][1:-1, 1:-1, 1:-1]
            edge = f.size / (1 << int(n["level"]))
            z, y, x = np.nonzero((dens > lo) & (dens < hi))
            local = (np.stack([x, y, z], axis=1) + 0.5) / b
            pts.append(np.asarray(f.origin) + edge * (c + local))
            cols.append(rgba[z, y, x])
    return np.concatenate(pts), np.concatenate(cols)


def nearest(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    out = np.zeros(len(queries), dtype=np.int64)
    for s in range(0, len(queries), 512):
        q = queries[s : s + 512]
        out[s : s + 512] = np.argmin(((q[:, None, :] - points[None, :, :]) ** 2).sum(axis=2), axis=1)
    return out


def test_unit_sphere_volume(tmp_path: Path) -> None:
    v, f = manifold_arrays(mf.Manifold.sphere(1.0, 128))
    bake_mesh(tmp_path / "sphere.gvo", v, f, depth=3)
    vol = integrated_density(tmp_path / "sphere.gvo")
    assert vol == pytest.approx(4 / 3 * math.pi, rel=3e-3)
    assert vol == pytest.approx(signed_volume(v, f), rel=3e-3)


def test_bunny_bakes_closed_and_repaired(tmp_path: Path) -> None:
    out = tmp_path / "bunny.gvo"
    res = gv_bake("mesh", str(SAMPLES / "bunny.obj"), "-o", str(out), "--depth", "3")
    assert res.returncode == 0, res.stderr
    assert "nothing to repair" in res.stdout and "peak memory" in res.stdout
    assert gv_bake("verify", str(out)).returncode == 0
    mesh = load_mesh(SAMPLES / "bunny.obj")
    expected = signed_volume(mesh.vertices, mesh.faces)
    assert integrated_density(out) == pytest.approx(expected, rel=0.02)
    with GvoFile(out) as f:
        assert f.max_depth == 3 and f.provenance["tool"] == "gv-bake mesh"
        colour = f.layout.component_slices()["color"]
        # No colour in the file: the constant, in every node.
        bricks = f.nodes[f.nodes["kind"] == BRICK]
        assert np.allclose(bricks["min"][:, colour], bricks["max"][:, colour])


@pytest.mark.parametrize("name", ["colored_airplane.ply", "bunny10k_textured.obj"])
def test_colour_follows_the_surface(tmp_path: Path, name: str) -> None:
    out = tmp_path / "c.gvo"
    res = gv_bake("mesh", str(SAMPLES / name), "-o", str(out), "--depth", "3")
    assert res.returncode == 0, res.stderr
    if name.startswith("bunny10k"):
        # Its UV seams split vertices and it has holes: both repaired and reported.
        assert "merged close vertices" in res.stdout and "closed 5 holes" in res.stdout
    pts, cols = deepest_surface_voxels(out)
    # The reference: trimesh's own colour per vertex (for a texture: sampled at the vertex UV).
    tm = trimesh.load_mesh(str(SAMPLES / name), process=False)
    visual = tm.visual.to_color() if hasattr(tm.visual, "to_color") else tm.visual
    ref = np.asarray(visual.vertex_colors, dtype=np.float32)[:, :3] / 255.0
    expected = srgb_to_linear(ref[nearest(np.asarray(tm.vertices), pts)])
    err = np.abs(cols[:, :3] - expected).mean(axis=1)
    # Measured: mean 0.038 for both (voxels straddle colour edges); with the colour lookup's
    # x and z swapped it rose to 0.14 and 0.11.
    assert err.mean() < 0.06
    assert cols[:, :3].std(axis=0).max() > 0.05  # not a constant


@pytest.mark.slow
def test_all_formats_load_alike(tmp_path: Path) -> None:
    cube = trimesh.load_mesh(str(SAMPLES / "cube.obj"), process=False)
    volumes = []
    for suffix in (".stl", ".off", ".ply", ".glb", ".obj"):
        p = tmp_path / f"cube{suffix}"
        cube.export(str(p))
        out = tmp_path / f"cube{suffix}.gvo"
        res = gv_bake("mesh", str(p), "-o", str(out), "--depth", "2")
        assert res.returncode == 0, (suffix, res.stderr)
        volumes.append(integrated_density(out))
    assert np.allclose(volumes, volumes[0], rtol=1e-6)
    assert volumes[0] == pytest.approx(1.0, rel=0.02)


def test_same_input_same_bytes(tmp_path: Path) -> None:
    for name in ("a.gvo", "b.gvo"):
        res = gv_bake("mesh", str(SAMPLES / "colored_airplane.ply"), "-o", str(tmp_path / name), "--depth", "2")
        assert res.returncode == 0, res.stderr
    assert (tmp_path / "a.gvo").read_bytes() == (tmp_path / "b.gvo").read_bytes()


CSG = """
result = "part"

[solids.part]
op = "union"
of = ["hollow", "rod"]

[solids.hollow]
op = "difference"
of = ["block", "ball"]

[solids.block]
op = "cube"
size = [1.6, 1.6, 1.6]

[solids.ball]
op = "sphere"
radius = 1.0
segments = 96
translate = [0.3, 0.0, 0.0]

[solids.rod]
op = "cylinder"
radius = 0.25
height = 2.4
segments = 64
rotate = [90.0, 0.0, 0.0]
"""


def test_csg_carries_each_solids_colour(tmp_path: Path) -> None:
    """A red block minus a blue ball: the carved surface is blue, the block's faces red."""
    recipe = tmp_path / "carved.toml"
    recipe.write_text(
        'result = "carved"\n[solids.carved]\nop = "difference"\nof = ["block", "ball"]\n'
        '[solids.block]\nop = "cube"\nsize = [1.55, 1.55, 1.55]\ncolor = [1.0, 0.0, 0.0]\n'
        '[solids.ball]\nop = "sphere"\nradius = 1.0\nsegments = 96\ntranslate = [0.9, 0.0, 0.0]\n'
        "color = [0.0, 0.0, 1.0]\n"
    )
    out = tmp_path / "carved.gvo"
    res = gv_bake("csg", str(recipe), "-o", str(out), "--depth", "3")
    assert res.returncode == 0, res.stderr
    # the block's faces fall on voxel boundaries, where the density steps from 0 to 1: take
    # the solid voxels next to them
    pts, cols = deepest_surface_voxels(out, lo=0.5, hi=1.01)
    from_ball = np.abs(np.linalg.norm(pts - [0.9, 0.0, 0.0], axis=1) - 1.0) < 0.03
    on_faces = (np.abs(np.abs(pts).max(axis=1) - 0.775) < 0.04) & (np.linalg.norm(pts - [0.9, 0.0, 0.0], axis=1) > 1.2)
    assert from_ball.sum() > 50 and on_faces.sum() > 50
    assert cols[from_ball, 2].mean() > 0.8 and cols[from_ball, 0].mean() < 0.2
    assert cols[on_faces, 0].mean() > 0.8 and cols[on_faces, 2].mean() < 0.2


def test_csg_volume_matches_manifold3d(tmp_path: Path) -> None:
    recipe = tmp_path / "part.toml"
    recipe.write_text(CSG)
    out = tmp_path / "part.gvo"
    res = gv_bake("csg", str(recipe), "-o", str(out), "--depth", "3")
    assert res.returncode == 0, res.stderr
    block = mf.Manifold.cube((1.6, 1.6, 1.6), True)
    ball = mf.Manifold.sphere(1.0, 96).translate((0.3, 0.0, 0.0))
    rod = mf.Manifold.cylinder(2.4, 0.25, 0.25, 64, True).rotate((90.0, 0.0, 0.0))
    expected = ((block - ball) + rod).volume()
    assert integrated_density(out) == pytest.approx(expected, rel=0.01)


def test_csg_with_a_mesh_solid(tmp_path: Path) -> None:
    recipe = tmp_path / "cut.toml"
    recipe.write_text(
        f'result = "cut"\n[solids.cut]\nop = "intersection"\nof = ["cow", "slab"]\n'
        f'[solids.cow]\nop = "mesh"\npath = "{SAMPLES / "cow.obj"}"\n'
        f'[solids.slab]\nop = "cube"\nsize = [2.0, 2.0, 0.8]\n'
    )
    res = gv_bake("csg", str(recipe), "-o", str(tmp_path / "cut.gvo"), "--depth", "3")
    assert res.returncode == 0, res.stderr
    cow = load_mesh(SAMPLES / "cow.obj")
    fixed = repair(cow.vertices, cow.faces)
    cow_m = mf.Manifold(mf.Mesh(fixed.vertices.astype(np.float32), fixed.faces.astype(np.uint32)))
    expected = (cow_m ^ mf.Manifold.cube((2.0, 2.0, 0.8), True)).volume()
    assert 0 < expected < cow_m.volume()
    assert integrated_density(tmp_path / "cut.gvo") == pytest.approx(expected, rel=0.03)


def test_csg_mesh_solid_keeps_its_colour(tmp_path: Path) -> None:
    """A mesh solid's colour survives its path being resolved against the recipe's folder."""
    from gv.tools.csg_recipe import load_recipe

    recipe = tmp_path / "green.toml"
    recipe.write_text(
        f'result = "cow"\n[solids.cow]\nop = "mesh"\npath = "{SAMPLES / "cow.obj"}"\ncolor = [0.0, 1.0, 0.0]\n'
    )
    assert load_recipe(recipe).solids["cow"].color == (0.0, 1.0, 0.0)


def open_tube(path: Path, segments: int = 200) -> None:
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    v = np.vstack([np.column_stack([ring, np.zeros(segments)]), np.column_stack([ring, np.ones(segments)])])
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.vstack([np.column_stack([i, j, j + segments]), np.column_stack([i, j + segments, i + segments])])
    trimesh.Trimesh(v, faces, process=False).export(str(path))


@pytest.mark.slow
def test_refusals_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "x.gvo"
    tube = tmp_path / "tube.obj"
    open_tube(tube)
    res = gv_bake("mesh", str(tube), "-o", str(out))
    assert res.returncode == 2
    assert "400 open boundary edges" in res.stderr and "length 12.5" in res.stderr
    assert "0 non-manifold edges" in res.stderr
    res = gv_bake("mesh", str(tmp_path / "missing.obj"), "-o", str(out))
    assert res.returncode == 2 and "no such file" in res.stderr
    (tmp_path / "shape.xyz").write_text("1 2 3\n")
    res = gv_bake("mesh", str(tmp_path / "shape.xyz"), "-o", str(out))
    assert res.returncode == 2 and "unknown mesh format" in res.stderr
    res = gv_bake("mesh", str(SAMPLES / "cube.obj"), "-o", str(tmp_path / "nowhere" / "x.gvo"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('result = "a"\n\n[solids.a]\nop = "sphere"\nradius = 1.0\nraduis = 2.0\n')
    res = gv_bake("csg", str(bad), "-o", str(out))
    assert res.returncode == 2
    assert f"{bad}:6:" in res.stderr and "'solids.a.raduis'" in res.stderr
    bad.write_text('result = "a"\nunknown_top = 1\n[solids.a]\nop = "sphere"\n')
    res = gv_bake("csg", str(bad), "-o", str(out))
    assert res.returncode == 2 and f"{bad}:2:" in res.stderr and "'unknown_top'" in res.stderr
    bad.write_text('result = "a"\n[solids.a]\nop = "union"\nof = ["a", "b"]\n[solids.b]\nop = "cube"\n')
    res = gv_bake("csg", str(bad), "-o", str(out))
    assert res.returncode == 2 and "a -> a" in res.stderr
    bad.write_text('result = "a"\n[solids.a]\nop = "sphere"\nsegments = 2.5\n')
    res = gv_bake("csg", str(bad), "-o", str(out))
    assert res.returncode == 2 and f"{bad}:4:" in res.stderr and "'solids.a.segments'" in res.stderr
    bad.write_text('result = "a"\n[solids.a]\nop = "mesh"\npath = "missing.obj"\n')
    res = gv_bake("csg", str(bad), "-o", str(out))
    assert res.returncode == 2 and "no such file" in res.stderr
    res = gv_bake("csg", str(tmp_path / "missing.toml"), "-o", str(out))
    assert res.returncode == 2 and "no such file" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "shape.xyz", "tube.obj"]


def boxes_sharing_edges(path: Path) -> None:
    """Three closed unit boxes, written apart; the second and the third each touch the first
    along one whole edge, so once repair merges the coincident corners two edges have four faces."""
    boxes = [trimesh.creation.box(bounds=[lo, np.add(lo, 1.0)]) for lo in ((0, 0, 0), (1, 1, 0), (-1, -1, 0))]
    trimesh.util.concatenate(boxes).export(str(path))


def test_non_manifold_edges_refused_exit_2(tmp_path: Path) -> None:
    mesh = tmp_path / "boxes.obj"
    boxes_sharing_edges(mesh)
    assert len(load_mesh(mesh).faces) == 36  # each box closed on its own: 12 triangles
    out = tmp_path / "x.gvo"
    res = gv_bake("mesh", str(mesh), "-o", str(out))
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("gv-bake: error: ")
    assert "2 non-manifold edges" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["boxes.obj"]  # no output, no temporary left


HYPERTEXTURE = """
amplitude = 0.1
frequency = 3.0
shell = 0.08
max_depth = 3

[shape]
kind = "sphere"
dims = [0.7]

[noise]
seed = 3
octaves = 6
persistence = 0.5
"""


def test_hypertextured_mesh_matches_the_analytic_shape(ctx, tmp_path: Path) -> None:
    """The same noise on a sphere mesh's distance and on the exact sphere: same cube, same
    lattice (the mesh's vertices lie on the sphere), so the bakes agree up to the polygon's
    distance error (under 0.01 here, against a 0.08 shell)."""
    from gv.params import load_toml
    from gv.tools.hypertexture import HypertextureParams, bake

    params_path = tmp_path / "ht.toml"
    params_path.write_text(HYPERTEXTURE)
    params = load_toml(HypertextureParams, params_path)
    bake(ctx, params, tmp_path / "exact.gvo")
    v, f = manifold_arrays(mf.Manifold.sphere(0.7, 128).translate((5.0, -2.0, 1.0)))
    mesh_file = tmp_path / "ball.stl"
    trimesh.Trimesh(v, f, process=False).export(str(mesh_file))
    res = gv_bake("mesh", str(mesh_file), "--hypertexture", str(params_path), "-o", str(tmp_path / "mesh.gvo"))
    assert res.returncode == 0, res.stderr
    assert "moved by (-5.0, 2.0, -1.0)" in res.stdout
    exact, baked = integrated_density(tmp_path / "exact.gvo"), integrated_density(tmp_path / "mesh.gvo")
    assert baked == pytest.approx(exact, rel=0.01)
    with GvoFile(tmp_path / "exact.gvo") as a, GvoFile(tmp_path / "mesh.gvo") as b:
        assert a.origin == pytest.approx(b.origin, rel=1e-6) and a.size == pytest.approx(b.size, rel=1e-6)
        assert b.provenance["mesh"] == "ball.stl"
        assert b.provenance["mesh_offset"] == pytest.approx([5.0, -2.0, 1.0], abs=1e-6)
        counts_a, counts_b = a.kind_counts_per_level(), b.kind_counts_per_level()
        for level in counts_a:  # the noise decides the flags; the base shape barely moves them
            assert abs(counts_a[level]["brick"] - counts_b[level]["brick"]) <= 0.1 * counts_a[level]["brick"] + 2


def test_mesh_distance_accurate_in_band_and_lipschitz() -> None:
    from gv.tools.mesh_hypertexture import MeshDistance

    v, f = manifold_arrays(mf.Manifold.sphere(0.7, 128))
    h, band = 0.02, 0.2
    dist = MeshDistance(v, f, h, band)
    rng = np.random.default_rng(1)
    p = rng.uniform(-1.2, 1.2, (20000, 3))
    d, exact = dist(p), np.linalg.norm(p, axis=1) - 0.7
    inside_band = np.abs(exact) < band
    # Polygon (128 segments: 0.0002 sag) plus trilinear interpolation of a curved field.
    assert np.abs(d - exact)[inside_band].max() < 0.01
    assert np.all(np.sign(d[np.abs(exact) > 0.05]) == np.sign(exact[np.abs(exact) > 0.05]))
    assert np.all(np.abs(d) <= np.abs(exact) + 0.01)  # beyond the band: clamped, never larger
    q = p + rng.normal(size=p.shape) * 0.01
    slope = np.abs(dist(q) - d) / np.linalg.norm(q - p, axis=1)
    assert slope.max() <= MeshDistance.lipschitz + 1e-3
