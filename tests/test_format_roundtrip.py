"""Random octrees written with the builder read back identically (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout, Channel
from gv.format.layout import BRICK, EMPTY, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.format.verify import verify

CHANNEL_CHOICES = [
    Channel("density", "f16", 1),
    Channel("color", "u8", 4),
    Channel("normal", "s8", 3),
    Channel("temperature", "f32", 1),
]


@st.composite
def trees(draw):
    """(layout, nested tree) where a tree node is ("empty",) | ("terminal", values) | ("brick", seed, children|None)."""
    channels = tuple(c for c in CHANNEL_CHOICES if draw(st.booleans())) or (CHANNEL_CHOICES[0],)
    layout = BrickLayout(draw(st.sampled_from([4, 8])), 1, channels)
    max_depth = draw(st.integers(0, 3))

    def node(depth):
        kind = draw(st.sampled_from(["empty", "terminal", "brick", "brick"]))
        if kind == "empty":
            return ("empty",)
        if kind == "terminal":
            return ("terminal", draw(st.floats(0, 1, allow_nan=False, width=32)))
        children = None
        if depth < max_depth and draw(st.booleans()):
            children = [node(depth + 1) for _ in range(8)]
        return ("brick", draw(st.integers(0, 2**31 - 1)), children)

    root = (
        "brick",
        draw(st.integers(0, 2**31 - 1)),
        [node(1) for _ in range(8)] if max_depth else None,
    )
    return layout, root, draw(st.booleans())


def brick_voxels(layout: BrickLayout, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    s = layout.side
    out = {}
    for c in layout.channels:
        lo = -1.0 if c.type == "s8" else 0.0
        hi = 100.0 if c.type == "f32" else 1.0
        out[c.name] = rng.uniform(lo, hi, size=(s, s, s, c.components)).astype(np.float32)
    return out


def build(path, layout, root, depth_first: bool) -> None:
    with OctreeBuilder(path, layout, origin=(1.0, -2.0, 3.5), size=0.25, codec="zstd") as b:
        todo = [(b.root, root)]
        while todo:
            nid, spec = todo.pop() if depth_first else todo.pop(0)
            if spec[0] == "empty":
                b.set_empty(nid)
            elif spec[0] == "terminal":
                b.set_terminal(nid, {c.name: spec[1] for c in layout.channels})
            else:
                b.set_brick(nid, brick_voxels(layout, spec[1]))
                if spec[2] is not None:
                    todo.extend(zip(b.subdivide(nid), spec[2], strict=True))
        b.finish({"test": "roundtrip"})


def compare(f: GvoFile, index: int, spec, level: int) -> None:
    rec = f.nodes[index]
    assert int(rec["level"]) == level
    if spec[0] == "empty":
        assert rec["kind"] == EMPTY and rec["child"] == NONE and rec["brick"] == NONE
        return
    if spec[0] == "terminal":
        assert rec["kind"] == TERMINAL and rec["child"] == NONE
        for c, sl in zip(f.layout.channels, f.layout.component_slices().values(), strict=True):
            expect = c.dequantize(c.quantize(np.full(c.components, spec[1], dtype=np.float32)))
            np.testing.assert_array_equal(rec["value"][sl], expect)
        return
    assert rec["kind"] == BRICK
    got = f.read_brick(int(rec["brick"]))
    for c in f.layout.channels:
        want = c.dequantize(c.quantize(brick_voxels(f.layout, spec[1])[c.name]))
        np.testing.assert_array_equal(got[c.name], want)
    if spec[2] is None:
        assert rec["child"] == NONE
    else:
        first = int(rec["child"])
        for k, child_spec in enumerate(spec[2]):
            compare(f, first + k, child_spec, level + 1)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(trees())
def test_random_octrees_round_trip(tmp_path, tree) -> None:
    layout, root, depth_first = tree
    path = tmp_path / "r.gvo"
    build(path, layout, root, depth_first)
    with GvoFile(path) as f:
        assert f.layout == layout
        assert f.origin == (1.0, -2.0, 3.5) and f.size == 0.25
        assert f.provenance == {"test": "roundtrip"}
        compare(f, 0, root, 0)
    report = verify(str(path))
    assert report.ok, report.problems


def test_one_brick_is_read_without_the_others(tmp_path) -> None:
    layout = BrickLayout(8, 1, (CHANNEL_CHOICES[0],))
    root = ("brick", 1, [("brick", 10 + k, None) for k in range(8)])
    path = tmp_path / "one.gvo"
    build(path, layout, root, depth_first=False)
    with GvoFile(path) as f:
        # corrupt every brick but one: that one still reads
        keep = int(f.nodes[3]["brick"])
        spans = [(int(r["offset"]), int(r["stored_size"])) for i, r in enumerate(f.bricks) if i != keep]
    data = bytearray(path.read_bytes())
    for off, size in spans:
        data[off : off + size] = b"\xff" * size
    path.write_bytes(bytes(data))
    with GvoFile(path) as f:
        got = f.read_brick(keep)["density"]
        want = CHANNEL_CHOICES[0].dequantize(CHANNEL_CHOICES[0].quantize(brick_voxels(layout, 12)["density"]))
        np.testing.assert_array_equal(got, want)
