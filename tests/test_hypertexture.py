"""Hypertexture objects and their octree bake: parameters, shapes, proven node bounds,
device bricks vs the NumPy reference, level consistency, the file, the CLI."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import gv.tools.hypertexture as H
from gv.errors import GvError, GvInputError
from gv.format.builder import CHILD_OFFSETS
from gv.format.layout import BRICK, EMPTY, TERMINAL
from gv.format.reader import GvoFile
from gv.format.verify import verify
from gv.params import from_dict, load_toml, to_dict
from gv.tools import noise as N
from gv.tools.shapes import Shape

# Level d against level d + 1 box-filtered 2x2x2, default parameters (mean / RMS of the
# density difference over shell bricks). What remains is the octave that level d + 1 adds
# and the shell the coarser voxels cannot resolve; both shrink with depth.
LEVEL_MEAN_TOL = 0.01
LEVEL_RMS_TOL = 0.04

SMALL = H.HypertextureParams(max_depth=3)


def all_nodes(level: int) -> np.ndarray:
    n = 1 << level
    return np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)


def reference_shell_coord(baker: H.HypertextureBaker, level: int, points: np.ndarray, weights=None) -> np.ndarray:
    """s / shell at world points with float64 shape distances and the NumPy noise."""
    p = baker.params
    w = baker.weights(level) if weights is None else weights
    f = np.zeros(len(points))
    if len(w):
        struct = N.pack(p.noise, w)
        f = N.fractal_reference(struct, N.to_fixed(points * p.frequency), 0)[0]
    return (baker.shape.distance(points) - p.amplitude * f) / p.shell


# ---- parameters -----------------------------------------------------------------------


def test_params_round_trip_through_dict_and_toml(tmp_path):
    params = H.HypertextureParams(
        shape=H.ShapeParams("box", (0.5, 0.4, 0.3)),
        noise=N.FractalParams(seed=5, octaves=14, persistence=-0.6, check_inside=False),
        color=(1.0, 0.5, 0.25, 1.0),
        normals=True,
        brick=16,
    )
    assert from_dict(H.HypertextureParams, to_dict(params)) == params
    path = tmp_path / "obj.toml"
    path.write_text(
        "color = [1.0, 0.5, 0.25, 1.0]\nnormals = true\nbrick = 16\n"
        '[shape]\nkind = "box"\ndims = [0.5, 0.4, 0.3]\n'
        "[noise]\nseed = 5\noctaves = 14\npersistence = -0.6\ncheck_inside = false\n"
    )
    assert load_toml(H.HypertextureParams, path) == params


@pytest.mark.parametrize(
    "text, words, line",
    [
        ("amplitde = 0.1\n", ["unknown key 'amplitde'"], 1),
        ("[noise]\nsed = 1\n", ["unknown key 'noise.sed'"], 2),
        ("frequency = 2.0\namplitude = 'big'\n", ["'amplitude' must be a number"], 2),
        ("shell = 0.2\namplitude = inf\n", ["amplitude must be finite"], 2),
        ("shell = nan\n", ["'shell' is NaN"], 1),
        ("[noise]\nseed = 2\npersistence = 1.0\n", ["persistence"], 3),
        ("[noise]\noctaves = 40\n", ["octaves"], 2),
        ("brick = 8\nmax_depth = 17\n", ["max_depth"], 2),
        ('[shape]\nkind = "torus"\ndims = [0.2, 0.5]\n', ["minor radius"], 1),
        ("brick = 8.0\n", ["'brick' must be an integer"], 1),
    ],
)
def test_bad_parameter_files_name_the_file_line_and_key(tmp_path, text, words, line):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GvInputError) as err:
        load_toml(H.HypertextureParams, path)
    message = str(err.value)
    assert message.startswith(f"{path}:{line}: ") and "\n" not in message
    for w in words:
        assert w in message


# ---- shapes ---------------------------------------------------------------------------

SHAPES = [
    Shape("sphere", (0.7,)),
    Shape("torus", (0.6, 0.2)),
    Shape("box", (0.5, 0.3, 0.4)),
    Shape("cylinder", (0.4, 0.6)),
]


def test_shape_distances_known_values():
    assert SHAPES[0].distance(np.array([0.0, 0.0, 0.0])) == pytest.approx(-0.7)
    assert SHAPES[1].distance(np.array([0.6, 0.0, 0.0])) == pytest.approx(-0.2)
    assert SHAPES[1].distance(np.array([0.0, 0.0, 0.0])) == pytest.approx(0.4)
    assert SHAPES[2].distance(np.array([1.5, 1.3, 0.0])) == pytest.approx(math.hypot(1.0, 1.0))
    assert SHAPES[3].distance(np.array([0.0, 0.0, 1.0])) == pytest.approx(0.4)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_shapes_are_1_lipschitz_and_bounded(shape):
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-1.5, 1.5, (2, 50_000, 3))
    slope = np.abs(shape.distance(a) - shape.distance(b)) / np.linalg.norm(a - b, axis=-1)
    assert slope.max() <= 1.0 + 1e-9
    direction = rng.normal(size=(10_000, 3))
    far = direction / np.linalg.norm(direction, axis=-1, keepdims=True) * shape.bounding_radius
    assert np.all(shape.distance(far) >= -1e-9)  # the bounding ball holds the shape


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_device_shapes_match_numpy(ctx, shape):
    params = H.HypertextureParams(amplitude=0.0, shell=0.1)
    baker = H.HypertextureBaker(ctx, params, shape=shape, depth=2)
    coords = all_nodes(2)[::5]
    u, _, _ = baker.shell_coords(2, coords)
    points = brick_points(baker, 2, coords)
    np.testing.assert_allclose(u, shape.distance(points) / 0.1, atol=2e-5)


def brick_points(baker, level, coords, pad=0):
    side = baker.brick + 2 + 2 * pad
    t = (np.arange(side) - 1 - pad + 0.5) * baker.voxel(level)
    z, y, x = np.meshgrid(t, t, t, indexing="ij")
    first = baker.origin + coords * baker.edge(level)
    return first[:, None, None, None, :] + np.stack([x, y, z], -1)[None]


def test_callable_shape_matches_named(ctx):
    named = Shape("torus", (0.6, 0.2))
    callable_shape = Shape.from_callable(named.distance, radius=0.8)
    a = H.HypertextureBaker(ctx, SMALL, shape=named)
    b = H.HypertextureBaker(ctx, SMALL, shape=callable_shape)
    coords = all_nodes(3)[::7]
    np.testing.assert_allclose(a.shell_coords(3, coords)[0], b.shell_coords(3, coords)[0], atol=1e-4)


# ---- bricks: device vs reference, early termination -----------------------------------


@pytest.mark.parametrize("persistence", [0.5, -0.7])
def test_bricks_match_reference_and_checks_change_no_density(ctx, persistence):
    params = H.HypertextureParams(noise=N.FractalParams(seed=4, octaves=12, persistence=persistence), max_depth=4)
    baker = H.HypertextureBaker(ctx, params)
    coords = all_nodes(4)
    coords = coords[baker.classify(4, coords) == BRICK][::9]
    points = brick_points(baker, 4, coords)
    unchecked = H.HypertextureBaker(
        ctx,
        H.HypertextureParams(
            noise=N.FractalParams(seed=4, octaves=12, persistence=persistence, check_outside=False, check_inside=False),
            max_depth=4,
        ),
    )
    u_full, oct_full, plain = unchecked.shell_coords(4, coords)
    u, octaves, _ = baker.shell_coords(4, coords)
    assert oct_full == plain and octaves < 0.8 * plain
    ref = reference_shell_coord(baker, 4, points.reshape(-1, 3)).reshape(u.shape)
    # float32 distances and noise: 1e-5 world units over a 0.04 shell.
    np.testing.assert_allclose(u_full, ref, atol=1e-3)
    np.testing.assert_allclose(H.transfer(u), H.transfer(u_full), atol=1e-5)


# ---- node bounds ----------------------------------------------------------------------


@pytest.mark.parametrize("level, amplitude", [(2, 0.08), (3, 0.08), (3, 0.0), (4, 0.0)])
def test_node_classification_is_proven_on_samples(ctx, level, amplitude):
    """Every sample of an empty node is void and of a terminal node is core, for the
    deepest level's field (the one every level's field is bounded by). Without noise the
    distance bound is nearly tight, so a bound that forgot the node's extent fails here."""
    params = H.HypertextureParams(
        max_depth=6, amplitude=amplitude, noise=N.FractalParams(seed=8, octaves=12, persistence=0.6)
    )
    baker = H.HypertextureBaker(ctx, params)
    coords = all_nodes(level)
    kinds = baker.classify(level, coords)
    assert (kinds == EMPTY).any() and (kinds == BRICK).any()
    rng = np.random.default_rng(level)
    for kind, check in ((EMPTY, lambda s: s >= 1.0), (TERMINAL, lambda s: s <= 0.0)):
        chosen = coords[kinds == kind]
        chosen = chosen[rng.permutation(len(chosen))[:300]]
        if not len(chosen):
            continue
        pts = baker.origin + (chosen[:, None, :] + rng.uniform(0, 1, (len(chosen), 100, 3))) * baker.edge(level)
        s = reference_shell_coord(baker, 6, pts.reshape(-1, 3), weights=baker.fine_weights)
        assert np.all(check(s))


@pytest.mark.parametrize("level", [2, 4, 6])
def test_box_bounds_hold_at_every_sample(ctx, level):
    """The per-box range of s / shell that node decisions rest on contains the deepest
    level's field at random points of each box (a bound without the noise's variation
    over the box, or without the distance's, fails here)."""
    params = H.HypertextureParams(max_depth=6, noise=N.FractalParams(seed=6, octaves=12, persistence=0.6))
    baker = H.HypertextureBaker(ctx, params)
    n = 1 << level
    coords = np.random.default_rng(1).integers(0, n, (60, 3))
    boxes: list = []
    baker.classify(level, coords, boxes)
    centres, lo, hi, r = boxes[0]
    rng = np.random.default_rng(level)
    pts = centres[:, :, None, :] + rng.uniform(-r, r, centres.shape[:2] + (25, 3))
    s = reference_shell_coord(baker, 6, pts.reshape(-1, 3), weights=baker.fine_weights).reshape(pts.shape[:3])
    assert np.all(s >= lo[..., None] - 1e-9) and np.all(s <= hi[..., None] + 1e-9)
    # ...and never wider than the trivial bound (f within +-a * sum |w_i|), narrower deeper.
    trivial = 2 * (math.sqrt(3) * r + params.amplitude * float(baker.fine_weights_bound)) / params.shell
    assert np.all(hi - lo <= trivial + 1e-3)
    if level >= 6:
        assert np.median(hi - lo) < 0.7 * trivial


def test_core_nodes_become_terminal(ctx):
    params = H.HypertextureParams(shape=H.ShapeParams("sphere", (0.8,)), amplitude=0.05, max_depth=4)
    kinds = H.HypertextureBaker(ctx, params).classify(3, all_nodes(3))
    assert (kinds == TERMINAL).sum() > 8 and (kinds == EMPTY).sum() > 8


# ---- levels ---------------------------------------------------------------------------


def test_octave_weights_band_limit():
    params = H.HypertextureParams(frequency=2.0, noise=N.FractalParams(octaves=20))
    # voxel 1/90: octave i has 45 / 2^i voxels per cell: whole while >= 4 (i <= 3), faded
    # by log2(cells) - 1 between 4 and 2 (i = 4: 2.81 voxels), gone below 2 (i >= 5).
    w = H.octave_weights(params, 1.0 / 90)
    assert len(w) == 5
    np.testing.assert_allclose(w[:4], 0.5 ** np.arange(4))
    assert w[4] == pytest.approx(0.5**4 * (math.log2(45 / 16) - 1), rel=1e-6)
    # Exact powers of two: the fade ends exactly at zero, the octave count steps by one per level.
    assert len(H.octave_weights(params, 1.0 / 64)) == 4
    assert len(H.octave_weights(params, 1.0 / 128)) == 5
    assert len(H.octave_weights(params, 1.0)) == 0


@pytest.mark.parametrize("level", [3, 4])
def test_level_agrees_with_box_filtered_next_level(ctx, level):
    baker = H.HypertextureBaker(ctx, H.HypertextureParams(max_depth=6))
    coords = all_nodes(level)
    shell = coords[baker.classify(level, coords) == BRICK]
    shell = shell[np.random.default_rng(0).permutation(len(shell))[:48]]
    parent = H.transfer(baker.shell_coords(level, shell)[0][:, 1:-1, 1:-1, 1:-1])
    kids = (2 * shell[:, None, :] + CHILD_OFFSETS[None]).reshape(-1, 3)
    child = H.transfer(baker.shell_coords(level + 1, kids)[0][:, 1:-1, 1:-1, 1:-1]).reshape(len(shell), 8, 8, 8, 8)
    fine = np.zeros((len(shell), 16, 16, 16))
    for c, (ox, oy, oz) in enumerate(CHILD_OFFSETS):
        fine[:, oz * 8 : oz * 8 + 8, oy * 8 : oy * 8 + 8, ox * 8 : ox * 8 + 8] = child[:, c]
    filtered = fine.reshape(len(shell), 8, 2, 8, 2, 8, 2).mean(axis=(2, 4, 6))
    diff = filtered - parent
    assert np.abs(diff).mean() <= LEVEL_MEAN_TOL
    assert np.sqrt((diff**2).mean()) <= LEVEL_RMS_TOL


# ---- the bake and the file ------------------------------------------------------------


def test_bake_writes_a_valid_deterministic_file(ctx, tmp_path):
    a, b = tmp_path / "a.gvo", tmp_path / "b.gvo"
    summary = H.bake(ctx, SMALL, a)
    H.bake(ctx, SMALL, b)
    assert a.read_bytes() == b.read_bytes()
    assert verify(str(a)).ok
    with GvoFile(a) as f:
        counts = f.kind_counts_per_level()
        assert f.provenance["params"] == to_dict(SMALL)
        assert f.max_depth == 3
    for level, stats in enumerate(summary.levels):
        assert counts[level]["brick"] == stats.brick
        assert counts[level]["empty"] == stats.empty + stats.empty_sampled
        assert counts[level]["terminal"] == stats.terminal + stats.terminal_sampled
    assert summary.as_dict()["octaves"] < summary.as_dict()["plain_octaves"]
    other = H.bake(
        ctx, H.HypertextureParams(max_depth=3, noise=N.FractalParams(seed=1, octaves=10)), tmp_path / "c.gvo"
    )
    assert (tmp_path / "c.gvo").read_bytes() != a.read_bytes() and other.bricks > 0


def test_normals_point_outward_on_a_sphere(ctx, tmp_path):
    params = H.HypertextureParams(
        shape=H.ShapeParams("sphere", (0.7,)), amplitude=0.0, shell=0.1, normals=True, max_depth=2
    )
    H.bake(ctx, params, tmp_path / "s.gvo")
    with GvoFile(tmp_path / "s.gvo") as f:
        baker = H.HypertextureBaker(ctx, params)
        checked = 0
        for node in np.flatnonzero(f.nodes["kind"] == BRICK):
            if f.nodes["level"][node] != 2:
                continue
            voxels = f.read_brick(int(f.nodes["brick"][node]))
            normal = voxels["normal"][1:-1, 1:-1, 1:-1]
            density = voxels["density"][1:-1, 1:-1, 1:-1, 0]
            lo, _ = node_box(f, baker, int(node))
            t = (np.arange(8) + 0.5) * baker.voxel(2)
            z, y, x = np.meshgrid(t, t, t, indexing="ij")
            radial = np.stack([x, y, z], -1) + lo
            radial /= np.linalg.norm(radial, axis=-1, keepdims=True)
            soft = (density > 0.05) & (density < 0.95)
            cosine = (normal * radial).sum(-1)[soft]
            checked += cosine.size
            assert np.all(cosine > 0.9)
        assert checked > 100


def node_box(f, baker, node):
    level = int(f.nodes["level"][node])
    # Rebuild the node's coordinates from the breadth-first tree (parents first).
    coords = {0: np.zeros(3, dtype=np.int64)}
    for parent in range(node + 1):
        child = int(f.nodes["child"][parent])
        if child != 0xFFFFFFFF and parent in coords:
            for c in range(8):
                coords[child + c] = 2 * coords[parent] + CHILD_OFFSETS[c]
    return baker.origin + coords[node] * baker.edge(level), level


def test_failed_bake_leaves_no_file(ctx, tmp_path):
    calls = {"n": 0}

    def failing(points):
        calls["n"] += 1
        if calls["n"] > 3:
            raise GvError("distance service went away")
        return np.linalg.norm(points, axis=-1) - 0.7

    with pytest.raises(GvError):
        H.bake(ctx, SMALL, tmp_path / "x.gvo", shape=Shape.from_callable(failing, radius=0.7))
    assert list(tmp_path.iterdir()) == []


def test_depth_helpers():
    assert H.depth_for_resolution(512, 8) == 6
    assert H.depth_for_resolution(500, 16) == 5
    with pytest.raises(GvInputError):
        H.depth_for_resolution(1 << 22, 8)
    # 1000 px, 90 degrees at 4 units from a unit ball: footprint 2*3/1000 = 0.006.
    assert H.depth_for_view((4.0, 0, 0), 90.0, 1000, 1.0, 1.0, 8) == math.ceil(math.log2(2 / (8 * 0.006)))
    with pytest.raises(GvInputError):
        H.depth_for_view((0.1, 0, 0), 60.0, 1000, 1.0, 1.0, 8)


# ---- command line ---------------------------------------------------------------------

CLI = (
    "import sys\n"
    "from gv.cli_common import make_parser, run\n"
    "from gv.tools import cli_hypertexture\n"
    "parser, parent = make_parser('gv-bake', 'test')\n"
    "cli_hypertexture.add_parser(parser.add_subparsers(), parent)\n"
    "sys.exit(run('gv-bake', parser, sys.argv[1:]))\n"
)


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CLI, "hypertexture", *args], capture_output=True, text=True)


def test_cli_bakes_with_config_and_overrides(tmp_path):
    config = tmp_path / "torus.toml"
    config.write_text("amplitude = 0.06\n[noise]\nseed = 3\n")
    out = tmp_path / "t.gvo"
    r = gv_bake(
        "--config",
        str(config),
        "--octaves",
        "9",
        "--resolution",
        "32",
        "-o",
        str(out),
        "--json",
        str(tmp_path / "s.json"),
    )
    assert r.returncode == 0, r.stderr
    assert "bricks" in r.stdout and "level  2" in r.stderr
    with GvoFile(out) as f:
        assert f.provenance["params"]["noise"]["octaves"] == 9
        assert f.provenance["params"]["amplitude"] == 0.06
        assert f.max_depth == 2


@pytest.mark.parametrize(
    "args, words",
    [
        (["--persistence", "1.0"], "persistence"),
        (["--persistence", "-1.5"], "persistence"),
        (["--octaves", "33"], "octaves"),
        (["--max-depth", "17"], "max_depth"),
        (["--resolution", "10000000"], "depth"),
        (["--amplitude", "inf"], "finite"),
        (["--shell", "nan"], "NaN"),
        (["--for-view", "0,0,0,60,800"], "bounding ball"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(tmp_path, args, words):
    out = tmp_path / "bad.gvo"
    r = gv_bake(*args, "-o", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0]
    assert not out.exists()


def test_cli_missing_output_folder(tmp_path):
    r = gv_bake("--max-depth", "1", "-o", str(tmp_path / "nowhere" / "x.gvo"))
    assert r.returncode == 2 and "does not exist" in r.stderr
