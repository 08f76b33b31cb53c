"""The device bake pipeline: the device's encoding is the host reference's, byte for byte;
the field kernels agree; the file does not depend on threads or batch sizes; the memory
budget refuses what cannot work."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gv.format.channels import COLOR, DENSITY, NORMAL, BrickLayout
from gv.format.layout import BRICK, node_record_dtype
from gv.format.writer import GvoWriter
from gv.tools.bake_budget import MemoryPlan
from gv.tools.hypertexture import HypertextureBaker, HypertextureParams, bake, colour_map
from gv.tools.hypertexture_encode import DeviceEncoder
from gv.tools.noise import FractalParams

NOISE = FractalParams(seed=3, octaves=8, persistence=0.5)


def shell_nodes(baker: HypertextureBaker, level: int, limit: int) -> np.ndarray:
    n = 1 << level
    grid = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return grid[baker.classify(level, grid) == BRICK][:limit]


@pytest.mark.parametrize(
    ("brick", "normals", "color"),
    [(8, False, None), (8, True, None), (16, True, None), (8, True, (0.3, 0.6, 0.9, 1.0))],
)
def test_device_encoding_is_the_host_reference(ctx, brick, normals, color) -> None:
    params = HypertextureParams(noise=NOISE, brick=brick, normals=normals, color=color)
    baker = HypertextureBaker(ctx, params, depth=3)
    layout = BrickLayout(brick, 1, (DENSITY, COLOR, NORMAL) if normals else (DENSITY, COLOR))
    pad = int(normals)
    coords = shell_nodes(baker, 2 if brick == 16 else 3, 48)
    assert len(coords) >= 16
    u, octaves, _ = baker.shell_coords(3, coords, pad)
    host = layout.encode_many(baker.brick_channels(u, pad))
    encoder = DeviceEncoder(ctx, layout, colour_map(params), baker.timer)
    pending, _ = baker.launch_encoded(3, coords, pad, encoder)
    device = pending.result()
    np.testing.assert_array_equal(device.bricks.raw, host.raw)
    for name in ("mean", "min", "max"):
        np.testing.assert_array_equal(getattr(device.bricks, name), getattr(host, name), err_msg=name)
    inner = u[:, pad : u.shape[1] - pad, pad : u.shape[2] - pad, pad : u.shape[3] - pad]
    np.testing.assert_array_equal(device.void, np.all(inner >= 1.0, axis=(1, 2, 3)))
    np.testing.assert_array_equal(device.core, np.all(inner <= 0.0, axis=(1, 2, 3)))
    assert device.octaves == octaves


def test_constant_bricks_are_flagged(ctx) -> None:
    """Bricks wholly void or wholly core are told apart (the shell's bricks above are neither)."""
    params = HypertextureParams(noise=NOISE)
    baker = HypertextureBaker(ctx, params, depth=3)
    layout = BrickLayout(8, 1, (DENSITY, COLOR))
    encoder = DeviceEncoder(ctx, layout, colour_map(params), baker.timer)
    corners = np.array([[0, 0, 0], [7, 7, 7]])  # far outside the torus
    pending, _ = baker.launch_encoded(3, corners, 0, encoder)
    done = pending.result()
    assert done.void.all() and not done.core.any()
    ring = HypertextureParams(noise=NOISE, amplitude=0.0, shell=0.001)
    baker = HypertextureBaker(ctx, ring, depth=4)
    inside = np.array([[13, 8, 8]])  # within the tube around (0.6, 0, 0), radius 0.25
    pending, _ = baker.launch_encoded(4, inside, 0, DeviceEncoder(ctx, layout, colour_map(ring), baker.timer))
    done = pending.result()
    assert done.core.all() and not done.void.any()


def test_field_kernels_agree(ctx, monkeypatch) -> None:
    params = HypertextureParams(noise=NOISE, normals=True)
    results = {}
    for kernel in ("plain", "simd"):
        monkeypatch.setenv("GV_FIELD_KERNEL", kernel)
        baker = HypertextureBaker(ctx, params, depth=4)
        assert baker.field_kernel.endswith(kernel if kernel == "simd" else "bricks")
        coords = shell_nodes(baker, 3, 40)
        results[kernel] = baker.shell_coords(3, coords, pad=1)
    plain, simd = results["plain"], results["simd"]
    np.testing.assert_array_equal(plain[0].view(np.uint32), simd[0].view(np.uint32))
    assert plain[1] == simd[1]


def test_bytes_do_not_depend_on_threads_or_batches(ctx, tmp_path) -> None:
    params = HypertextureParams(noise=NOISE, normals=True, max_depth=3)
    digests = set()
    for workers, memory_mb in ((0, 1024), (1, 1024), (3, 2)):  # 2 MiB: batches of ~36 bricks
        out = bake(ctx, params, tmp_path / f"w{workers}.gvo", workers=workers, memory_mb=memory_mb)
        digests.add(hashlib.sha256(Path(out.path).read_bytes()).hexdigest())
        if memory_mb == 2:
            assert out.memory["batch_bricks"] < out.bricks  # several batches per level
    assert len(digests) == 1


def test_writer_queue_stays_within_its_bound(tmp_path) -> None:
    """Packed on threads or not, the bricks land in the order given; the queue keeps its bound."""
    layout = BrickLayout(8, 1, (DENSITY,))
    rng = np.random.default_rng(0)
    raws = [rng.integers(0, 4, size=(300, layout.raw_size), dtype=np.uint8) for _ in range(6)]
    root = np.zeros(1, dtype=node_record_dtype(layout.components))
    root["child"] = root["brick"] = 0xFFFFFFFF
    digests = []
    for workers in (0, 3):
        path = tmp_path / f"q{workers}.gvo"
        with GvoWriter(path, layout, origin=(0, 0, 0), size=1.0, workers=workers, max_pending_bytes=1) as w:
            for raw in raws:
                w.add_raw_bricks(raw)
                assert w._queued_bytes <= 1  # a bound of one byte: every batch waits to be written
            w.finish(root)
        digests.append(hashlib.sha256(path.read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_budget_plan_and_refusal() -> None:
    layout = BrickLayout(8, 1, (DENSITY, COLOR))
    plan = MemoryPlan.for_bake(1024, layout, 0, workers=2, host_sdf=False)
    assert plan.batch_bricks == 2048 and plan.pending_bytes == 128 << 20
    small = MemoryPlan.for_bake(4, layout, 0, workers=2, host_sdf=False)
    assert 1 <= small.batch_bricks * 2 * MemoryPlan.brick_bytes(layout, 0, False) <= 2 << 20
    with pytest.raises(Exception, match="smallest that works is --memory-mb 1"):
        MemoryPlan.for_bake(0, layout, 0, workers=2, host_sdf=False)


def test_cli_refuses_a_budget_too_small(tmp_path) -> None:
    out = tmp_path / "t.gvo"
    cmd = [sys.executable, "-m", "gv.pipelines.cli_bake", "hypertexture", "-o", str(out), "--max-depth", "2", "--quiet"]
    refused = subprocess.run([*cmd, "--memory-mb", "0"], capture_output=True, text=True)
    assert refused.returncode == 2
    assert "smallest that works is --memory-mb 1" in refused.stderr and len(refused.stderr.splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []
    done = subprocess.run([*cmd, "--memory-mb", "1", "--workers", "1"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.exists()


def _levels(path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "gv.pipelines.cli_bake", "info", "--json", str(path)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    import json

    return json.loads(out.stdout)["levels"]


def test_for_view_refines_only_where_the_view_resolves(ctx, tmp_path) -> None:
    from gv.tools.hypertexture import View

    params = HypertextureParams(noise=NOISE)
    uniform = bake(ctx, params, tmp_path / "u.gvo", depth=5)
    view = View((1.6, 0.0, 0.0), 40.0, 32)  # level 5 only within ~0.3 of the camera's side
    near = bake(ctx, params, tmp_path / "v.gvo", depth=5, views=(view,))
    assert near.levels[5].brick > 0  # the near side reaches the deepest level ...
    assert near.bricks < uniform.bricks / 2  # ... and the far side stays coarser
    assert near.levels[5].brick < uniform.levels[5].brick / 4
    lo, edge = np.zeros((1, 3)), np.ones(1)  # the rule itself: farther needs no deeper
    far = View((16.0, 0.0, 0.0), 40.0, 32).levels(lo, edge, 1.0, 8)
    close = View((0.5, 0.5, 0.5), 40.0, 32).levels(lo, edge, 1.0, 8)  # inside the node
    assert far[0] < View((4.0, 0.0, 0.0), 40.0, 32).levels(lo, edge, 1.0, 8)[0] and close[0] == 16


@pytest.mark.slow
def test_for_scene_uses_each_instance_in_object_space(ctx, tmp_path) -> None:
    from gv.tools.hypertexture import View

    out = tmp_path / "t.gvo"
    scene = tmp_path / "scene.toml"
    # world camera at x = 5.2 on an instance scaled 2 and moved by 2: object camera x = 1.6,
    # looking along -x at a point 0.6 off the axis (the torus's near side)
    scene.write_text(
        "[camera]\nposition = [5.2, 0.0, 0.0]\ntarget = [2.0, 1.2, 0.0]\nfov = 20.0\n"
        "[render]\nwidth = 64\nheight = 32\n"
        f'[[volume]]\nfile = "{out.name}"\n[[volume.instance]]\n'
        "transform = { translate = [2.0, 0.0, 0.0], scale = 2.0 }\n",
        encoding="utf-8",
    )
    base = [sys.executable, "-m", "gv.pipelines.cli_bake", "hypertexture", "--quiet", "--seed", "3", "--octaves", "8"]
    done = subprocess.run([*base, "-o", str(out), "--for-scene", str(scene)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    params = HypertextureParams(noise=FractalParams(seed=3, octaves=8, persistence=0.5))
    view = View((1.6, 0.0, 0.0), 20.0, 32, forward=(-1.6, 0.6, 0.0), up=(0.0, 1.0, 0.0), aspect=2.0)
    direct = bake(ctx, params, tmp_path / "direct.gvo", depth=int(done_depth(out)), views=(view,))
    assert _levels(out) == _levels(Path(direct.path))
    # the frustum keeps the far side coarse: the same camera looking every way needs more
    around = bake(ctx, params, tmp_path / "around.gvo", depth=direct.depth, views=(View((1.6, 0.0, 0.0), 20.0, 32),))
    assert direct.bricks < around.bricks
    other = tmp_path / "other.gvo"
    refused = subprocess.run([*base, "-o", str(other), "--for-scene", str(scene)], capture_output=True, text=True)
    assert refused.returncode == 2 and "no volume of the scene" in refused.stderr and not other.exists()


def done_depth(path: Path) -> int:
    return max(int(level) for level in _levels(path))
