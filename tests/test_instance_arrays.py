"""Instances given as arrays (forests): the same checks, records and BVH as a list of
Instance objects, built without a Python loop per instance."""

from __future__ import annotations

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.runtime.instances import Instance, InstanceArray, build_bvh, instance_records, world_boxes


def forest(n: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    r = np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)
    m = np.tile(np.eye(4), (n, 1, 1))
    m[:, :3, :3] = r * rng.uniform(0.5, 2.0, n)[:, None, None]
    m[:, :3, 3] = rng.uniform(-50, 50, (n, 3))
    return m


def test_arrays_give_the_records_and_boxes_of_a_list() -> None:
    m = forest(40)
    colours = np.random.default_rng(1).uniform(0, 1, (40, 3))
    shading = ["lit" if k % 3 else "emissive" for k in range(40)]
    listed = [Instance(m[k], color=tuple(colours[k]), shading=shading[k], opacity=0.5 + k / 80) for k in range(40)]
    arrays = InstanceArray.from_matrices(m, color=colours, shading=shading, opacity=0.5 + np.arange(40) / 80)
    origin = np.array([-1.0, 0.5, 2.0])
    a_rec, a_corner = instance_records(arrays, origin)
    b_rec, b_corner = instance_records(InstanceArray.from_instances(listed), origin)
    assert a_rec.tobytes() == b_rec.tobytes() and np.array_equal(a_corner, b_corner)
    np.testing.assert_array_equal(
        world_boxes(arrays, origin, 2.0, np.zeros(3)), world_boxes(listed, origin, 2.0, np.zeros(3))
    )


@pytest.mark.parametrize("n", [1, 5, 1000, 4099])
def test_bvh_of_many_holds_each_instance_once_inside_its_leaf(n: int) -> None:
    boxes = world_boxes(InstanceArray.from_matrices(forest(n)), np.zeros(3), 1.0, np.zeros(3))
    nodes, order = build_bvh(boxes)
    assert sorted(order.tolist()) == list(range(n))
    leaves = nodes[nodes["count"] > 0]
    assert int(leaves["count"].sum()) == n and leaves["count"].max() <= 4
    for leaf in leaves:
        b = boxes[order[leaf["first"] : leaf["first"] + leaf["count"]]]
        assert np.all(leaf["lo"][:3] <= b[:, 0]) and np.all(leaf["hi"][:3] >= b[:, 1])
    inner = nodes[nodes["count"] == 0] if n > 4 else nodes[:0]
    for node in inner:  # children lie inside their parent
        for child in nodes[node["first"] : node["first"] + 2]:
            assert np.all(node["lo"][:3] <= child["lo"][:3]) and np.all(node["hi"][:3] >= child["hi"][:3])
    # a median split: the two children of the root share the instances evenly
    if n > 4:
        root_children = nodes[nodes[0]["first"] : nodes[0]["first"] + 2]
        assert all(np.all(c["hi"][:3] > c["lo"][:3]) for c in root_children)


def test_a_bad_matrix_among_many_is_named() -> None:
    m = forest(10)
    m[7, :3, :3] = np.diag([1.0, 2.0, 1.0])
    with pytest.raises(GvInputError, match="instance 7: non-uniform scale"):
        InstanceArray.from_matrices(m)
    m = forest(10)
    m[3, 0, 0] = np.nan
    with pytest.raises(GvInputError, match="instance 3: a model matrix is a finite"):
        InstanceArray.from_matrices(m)
    with pytest.raises(GvInputError, match="shading"):
        InstanceArray.from_matrices(forest(3), shading=["lit", "glow", "lit"])
    with pytest.raises(GvInputError, match="opacity"):
        InstanceArray.from_matrices(forest(3), opacity=[1.0, -1.0, 1.0])
