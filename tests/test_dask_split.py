"""A hypertexture bake split by subtrees across a real LocalCluster (2 worker processes) and
merged: the bytes of a single-process bake; parts that do not belong together are refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from gv.errors import GvInputError
from gv.format.merge import merge_parts
from gv.format.reader import GvoFile
from gv.tools.batch_dask import dask_client
from gv.tools.hypertexture import HypertextureParams, bake
from gv.tools.noise import FractalParams
from gv.tools.split_bake import SubtreeRange, split_bake


@pytest.mark.slow  # a LocalCluster's start and its bakes
@pytest.mark.parametrize(("level", "parts"), [(2, 5), (4, 3)])
def test_split_bake_is_byte_for_byte_the_single_bake(tmp_path: Path, ctx, level: int, parts: int) -> None:
    params = HypertextureParams(max_depth=4, normals=level == 4)
    single = bake(ctx, params, tmp_path / "single.gvo").path
    with dask_client(workers=2) as client:
        summary = split_bake(client, params, tmp_path / "split.gvo", level=level, parts=parts)
    assert Path(single).read_bytes() == Path(summary.path).read_bytes()
    with GvoFile(single) as f:
        assert summary.bricks == len(f.bricks) > 100
    assert [p.name for p in tmp_path.iterdir()] != [] and not list(tmp_path.glob(".*parts*"))  # parts removed


def test_merge_refuses_parts_of_another_bake(tmp_path: Path, ctx) -> None:
    params = HypertextureParams(max_depth=2)
    other = HypertextureParams(max_depth=2, noise=FractalParams(seed=1, octaves=10, persistence=0.5))
    a = bake(ctx, params, tmp_path / "a.gvo", only=SubtreeRange(1, 0, 2)).path
    b = bake(ctx, other, tmp_path / "b.gvo", only=SubtreeRange(1, 1, 2)).path
    with pytest.raises(GvInputError, match="not a part of"):
        merge_parts([a, b], 1, tmp_path / "merged.gvo")
    assert not (tmp_path / "merged.gvo").exists()
