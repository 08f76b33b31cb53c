"""Empty runs: an empty node's runs are checked against their definition on random trees, and a
render that crosses whole empty cubes in one step against the same render node by node."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers.trees import bricks_above

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout, Channel
from gv.format.layout import BRICK, EMPTY, NONE, TERMINAL
from gv.runtime.camera import Camera, orbit
from gv.runtime.empty_runs import MAX_RUN, OCTANTS, forward_runs, octant_runs, pack_runs
from gv.runtime.instances import Instance
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.structs import EV_EMPTY
from gv.tools.hypertexture import HypertextureParams, bake


def random_tree(rng: np.random.Generator, depth: int, shape: str):
    """(kind, child, level, cell) of an octree, children at child + 0..7 (x fastest): about a
    random sphere shell (nodes away from it empty or terminal, a few random ones by it empty too)
    or, for "field", bricks down to the last level whose nodes are empty where an anisotropic
    random field is positive (radii of several sizes that tell the axes apart)."""
    phase, freq = rng.uniform(0, 6, 3), rng.uniform(4, 9, 3)
    centre, radius = rng.uniform(0.3, 0.7, 3), rng.uniform(0.15, 0.35)
    kind, child, level, cell = [BRICK], [NONE], [0], [(0, 0, 0)]
    frontier = [0]
    while frontier:
        node = frontier.pop()
        if level[node] == depth:
            continue
        child[node] = len(kind)
        for k in range(8):
            lv, c = level[node] + 1, 2 * np.array(cell[node]) + [k & 1, k >> 1 & 1, k >> 2 & 1]
            half = 0.5 / (1 << lv)
            p = (c + 0.5) * 2 * half
            d = np.linalg.norm(p - centre) - radius
            if shape == "field":
                last = lv == depth and np.sin(freq * p + phase).sum() + 0.4 * p[0] > 0.3
                kind.append(EMPTY if last else BRICK)
            elif abs(d) > half * np.sqrt(3):
                kind.append(EMPTY if d > 0 else TERMINAL)
            else:
                kind.append(int(rng.choice([EMPTY, BRICK], p=[0.2, 0.8])))
            child.append(NONE)
            level.append(lv)
            cell.append(tuple(int(v) for v in c))
            if kind[-1] == BRICK:
                frontier.append(len(kind) - 1)
    return np.array(kind, np.uint32), np.array(child, np.uint32), level, cell


def empty_at(kind, child, cell_xyz, level) -> bool:
    """Whether the level-`level` cell is covered by an empty node of that level or above (descent)."""
    node = 0
    for lv in range(level + 1):
        if kind[node] != BRICK or child[node] == NONE:
            return kind[node] not in (BRICK, TERMINAL)
        if lv == level:
            return False
        shift = level - lv - 1
        x, y, z = (c >> shift & 1 for c in cell_xyz)
        node = int(child[node]) + (x | y << 1 | z << 2)
    return False


def cube_empty(grid: np.ndarray, cell, signs, k: int) -> bool:
    """Whether the cube of (k + 1)^3 cells from `cell` towards `signs` is empty (outside: empty)."""
    box = tuple(slice(max(min(c, c + k * d), 0), max(c, c + k * d) + 1) for c, d in zip(cell, signs, strict=True))
    return bool(grid[box].all())


@pytest.mark.parametrize("seed, shape", [(1, "sphere"), (2, "sphere"), (3, "field"), (4, "field")])
def test_runs_follow_their_definition(seed, shape) -> None:
    rng = np.random.default_rng(seed)
    kind, child, level, cell = random_tree(rng, 4, shape)
    runs = octant_runs(kind, child)
    assert runs[(kind == BRICK) | (kind == TERMINAL)].max() == 0
    grids = {}  # per level, [x, y, z] cells covered by an empty node, by descent from the root
    for lv in range(5):
        n = 1 << lv
        cells = itertools.product(range(n), repeat=3)
        grids[lv] = np.array([empty_at(kind, child, c, lv) for c in cells]).reshape(n, n, n)
    seen = set()
    for node in np.flatnonzero(kind == EMPTY):
        grid = grids[level[node]]
        for o, signs in enumerate(OCTANTS):
            r = int(runs[node, o])
            assert cube_empty(grid, cell[node], signs, r), (node, o, r)
            assert r == MAX_RUN or not cube_empty(grid, cell[node], signs, r + 1), (node, o, r)
            seen.add(r)
    assert 0 in seen and len(seen) > (2 if shape == "field" else 1), seen  # runs of several lengths


def class_at(kind, child, value_class, cell_xyz, level) -> int:
    """The class of the level-`level` cell by descent: 0 empty, 1 + value class terminal, -1 brick."""
    node = 0
    for lv in range(level + 1):
        if kind[node] != BRICK or child[node] == NONE:
            return {BRICK: -1, TERMINAL: 1 + int(value_class[node])}.get(int(kind[node]), 0)
        if lv == level:
            return -1
        shift = level - lv - 1
        x, y, z = (c >> shift & 1 for c in cell_xyz)
        node = int(child[node]) + (x | y << 1 | z << 2)
    return -1


@pytest.mark.parametrize("seed", [5, 6])
def test_terminal_runs_stay_within_one_value(seed) -> None:
    """With value classes, a terminal node's runs cover cells of its class only (and an empty
    node's empty cells only); terminals of two values, one each side of x = 0.5, cut each other's
    runs."""
    rng = np.random.default_rng(seed)
    kind, child, level, cell = random_tree(rng, 4, "sphere")
    right = np.array([(c[0] + 0.5) / (1 << lv) > 0.5 for c, lv in zip(cell, level, strict=True)])
    value_class = np.where(kind == TERMINAL, right, 7)
    runs = octant_runs(kind, child, value_class=value_class)
    assert runs[kind == BRICK].max() == 0
    grids = {}
    for lv in range(5):
        n = 1 << lv
        cells = itertools.product(range(n), repeat=3)
        grids[lv] = np.array([class_at(kind, child, value_class, c, lv) for c in cells]).reshape(n, n, n)
    seen = set()
    for node in np.flatnonzero(kind != BRICK):
        own = 0 if kind[node] == EMPTY else 1 + int(value_class[node])
        grid = grids[level[node]] == own
        for o, signs in enumerate(OCTANTS):
            r = int(runs[node, o])
            assert cube_empty(grid, cell[node], signs, r), (node, o, r)
            assert r == MAX_RUN or not cube_empty(grid, cell[node], signs, r + 1), (node, o, r)
            if kind[node] == TERMINAL:
                seen.add(r)
    assert 0 in seen and max(seen) >= 1, seen
    # the runs of empty nodes are those without classes, where terminals get none
    plain = octant_runs(kind, child)
    assert plain[kind == TERMINAL].max() == 0
    np.testing.assert_array_equal(runs[kind == EMPTY], plain[kind == EMPTY])


def test_runs_are_capped_and_packed_four_bits_each() -> None:
    assert (forward_runs(np.ones((4, 4, 4), bool), (1, 1, 1), cap=3) == 3).all()
    grid = np.ones((9, 9, 9), bool)  # [z, y, x]
    grid[0, 0, 8] = False  # x = 8, y = z = 0
    towards_x = forward_runs(grid, (1, 1, 1))
    assert towards_x[0, 0, 8] == 0 and towards_x[0, 0, 7] == 0 and towards_x[0, 0, 0] == 7
    assert towards_x[0, 0, 8 - 3] == 2 and towards_x[1, 0, 0] == towards_x[0, 1, 7] == MAX_RUN  # cubes past the hole
    away = forward_runs(grid, (-1, 1, 1))
    assert away[0, 0, 7] == MAX_RUN and away[0, 0, 8] == 0  # the hole is behind
    runs = np.array([[1, 2, 3, 4, 5, 6, 7, 15]], np.uint8)
    assert pack_runs(runs)[0] == 0xF7654321


def test_a_root_that_is_empty_or_a_leaf() -> None:
    assert (octant_runs(np.array([EMPTY], np.uint32), np.array([NONE], np.uint32)) == MAX_RUN).all()
    assert (octant_runs(np.array([TERMINAL], np.uint32), np.array([NONE], np.uint32)) == 0).all()


def build_level3_cells(path, occupied: set, *, res: int = 4):
    """A depth-3 tree whose level-3 nodes are terminal (density 6) in `occupied` (i, j, k) cells
    and empty elsewhere; levels 0 to 2 are bricks of that field sampled at their voxel centres."""

    def field(pts: np.ndarray) -> np.ndarray:
        ijk = np.clip(np.floor(pts * 8), 0, 7).astype(int).reshape(-1, 3)
        return np.array([6.0 if tuple(c) in occupied else 0.0 for c in ijk], np.float32).reshape(pts.shape[:-1])

    with OctreeBuilder(
        path, BrickLayout(res, 1, (Channel("density", "f32", 1),)), origin=(0.0, 0.0, 0.0), size=1.0
    ) as b:
        for leaf in bricks_above(b, field, 3):
            if tuple(b.coords(leaf)) in occupied:
                b.set_terminal(leaf, {"density": 6.0})
            else:
                b.set_empty(leaf)
        return b.finish({"tool": "test"})


def test_runs_lead_every_octant_past_scattered_cells(ctx, tmp_path) -> None:
    """Scattered dense cells in empty space: a run taken towards the wrong octant, or too long,
    would step over a cell and change the image."""
    rng = np.random.default_rng(7)
    occupied = {tuple(int(v) for v in c) for c in rng.integers(0, 8, (28, 3))}
    path = build_level3_cells(tmp_path / "cells.gvo", occupied)
    s = RenderSettings(step_factor=0.5, lod_bias=0.25)
    images, empties = {}, {}
    for runs in (True, False):
        with Renderer(ctx, path, filter="sw", empty_runs=runs) as r:
            for k, (az, el) in enumerate([(30.0, 35.0), (210.0, -40.0), (120.0, 20.0), (300.0, -15.0)]):
                cam = Camera(tuple(0.5 + 1.7 * np.array(orbit(1.0, az, el).position)), (0.5, 0.5, 0.5), fov=45)
                images[runs, k] = r.render_until_converged(cam, 48, 48, s).rgba
                traces = [
                    r.render(cam, 48, 48, s, pixel=(x, y)).trace for x in range(4, 48, 8) for y in range(4, 48, 8)
                ]
                empties[runs, k] = sum(int((t["event"] == EV_EMPTY).sum()) for t in traces)
    for k in range(4):
        assert np.abs(images[True, k] - images[False, k]).max() < 2e-3, k
        assert (images[True, k][..., 3] > 0.5).any(), k  # the cells are in view
        assert 0 < empties[True, k] < empties[False, k], (k, empties)


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory):
    path = tmp_path_factory.mktemp("runs") / "torus.gvo"
    bake(ctx, HypertextureParams(max_depth=4), path)
    return path


def rotated(axis, degrees: float) -> np.ndarray:
    """A model matrix rotating about the origin (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(degrees)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx
    return m


@pytest.mark.parametrize("step_factor", [1.0, 8.0])
@pytest.mark.slow
def test_runs_keep_the_image_and_cross_fewer_nodes(ctx, torus, step_factor) -> None:
    """Views from above and below and a rotated instance: rays head into every octant."""
    s = RenderSettings(step_factor=step_factor, lod_bias=0.25, light=(0.3, 0.8, 0.5))
    w = h = 64
    views = [(orbit(2.6, 30.0, 35.0), None), (orbit(2.6, 210.0, -40.0), None), (orbit(2.6, 120.0, 10.0), 130.0)]
    for cam, turn in views:
        images, empties = {}, {}
        for runs in (True, False):
            with Renderer(ctx, torus, filter="sw", empty_runs=runs) as r:
                nodes = r.cache.host_nodes
                assert (nodes["child"][(nodes["kind_level"] & 0xFF) == EMPTY] != 0).any() == runs
                if turn is not None:
                    r.set_instances([Instance(rotated((1.0, 2.0, 0.5), turn))])
                images[runs] = r.render_until_converged(cam, w, h, s)
                assert images[runs].stats.converged
                # rays through the hole and past the rim cross many empty nodes
                traced = [(x, y) for x in range(4, w, 12) for y in range(4, h, 12)]
                empties[runs] = sum(
                    int((r.render(cam, w, h, s, pixel=p).trace["event"] == EV_EMPTY).sum()) for p in traced
                )
        # the same samples at the same places, up to the rounding of where a step starts
        assert np.abs(images[True].rgba - images[False].rgba).max() < 2e-3, turn
        assert np.isfinite(images[True].rgba).all()
        assert 0 < empties[True] < empties[False], (turn, empties)


def test_node_records_are_kept_per_table_and_handed_out_as_copies(torus, tmp_path) -> None:
    """Renderers of one file share the records computed once; each gets its own copy (its
    slots change), and another table or the runs turned off get records of their own."""
    from gv.format.reader import GvoFile
    from gv.runtime.cache import node_records

    other = build_level3_cells(tmp_path / "cells.gvo", {(1, 2, 3), (4, 4, 4)})
    with GvoFile(torus) as f, GvoFile(torus) as g, GvoFile(other) as h:
        first = node_records(f)
        first["slot"][:] = 7  # what an upload does to a renderer's copy
        second = node_records(g)
        assert (second["slot"] == NONE).all()
        empty = (second["kind_level"] & 0xFF) == EMPTY
        assert (second["child"][empty] != 0).any()
        assert (node_records(g, runs=False)["child"][empty] == 0).all()
        cells = node_records(h)
        assert len(cells) != len(second) or (cells != second).any()
        with GvoFile(other) as again:
            assert (node_records(again) == cells).all()


def test_node_records_kept_stay_within_their_byte_budget(torus, tmp_path, monkeypatch) -> None:
    """The least recently used tables are dropped to stay within the budget, and a table
    larger than the whole budget is not kept; the records handed out are the same."""
    import gv.runtime.cache as cache
    from gv.format.reader import GvoFile

    other = build_level3_cells(tmp_path / "cells.gvo", {(1, 2, 3)})
    with GvoFile(torus) as f, GvoFile(other) as g:
        big, small = cache.node_records(f), cache.node_records(g)
        monkeypatch.setattr(cache, "_records_by_table", type(cache._records_by_table)())
        monkeypatch.setattr(cache, "RECORDS_KEPT_BYTES", big.nbytes)
        assert (cache.node_records(f) == big).all() and (cache.node_records(g) == small).all()
        assert [r.nbytes for r in cache._records_by_table.values()] == [small.nbytes]  # the torus's dropped
        monkeypatch.setattr(cache, "RECORDS_KEPT_BYTES", small.nbytes - 1)
        cache._records_by_table.clear()
        assert (cache.node_records(g) == small).all() and not cache._records_by_table
