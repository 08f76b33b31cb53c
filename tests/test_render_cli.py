"""gv-render as a user runs it: outputs, --pixel, exit codes and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers.damage import damage_bricks

from gv.runtime.image_io import read_image
from gv.tools.sample import bake_sphere


def gv_render(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_render", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("cli") / "s.gvo", depth=2)


def test_render_exr_has_rgba_and_float_z(sphere, tmp_path) -> None:
    out = tmp_path / "o.exr"
    res = gv_render(str(sphere), "-o", str(out), "--width", "40", "--height", "30", "--density-scale", "20")
    assert res.returncode == 0, res.stderr
    assert "frame   1:" in res.stderr and "requests" in res.stderr  # per-frame progress
    assert "converged" in res.stdout and "render" in res.stdout and "hit rate" in res.stdout  # the table
    pixels, names = read_image(out)
    assert names == ["R", "G", "B", "A", "Z"] and pixels.shape == (30, 40, 5)
    alpha, z = pixels[..., 3], pixels[..., 4]
    assert alpha[15, 20] > 0.9 and alpha[0, 0] == 0.0
    assert np.isinf(z[0, 0]) and 1.0 < z[15, 20] < 4.4  # the camera orbits at 4.4 from the centre


def test_render_png_and_explicit_subcommand(sphere, tmp_path) -> None:
    out = tmp_path / "o.png"
    res = gv_render("render", str(sphere), "-o", str(out), "--width", "16", "--height", "16", "--frames", "2", "-q")
    assert res.returncode == 0, res.stderr
    pixels, names = read_image(out)
    assert names == ["R", "G", "B", "A"] and pixels.shape == (16, 16, 4)


def test_subsampled_render_traces_fewer_rays(sphere, tmp_path) -> None:
    images = {}
    for n in (1, 4):
        out = tmp_path / f"s{n}.exr"
        args = ("--width", "48", "--height", "40", "--density-scale", "20", "--subsample", str(n))
        res = gv_render(str(sphere), "-o", str(out), *args, "--subsample-tolerance", "0.05")
        assert res.returncode == 0, res.stderr
        rays = next(line for line in res.stdout.splitlines() if line.startswith("rays (last frame)"))
        assert rays.endswith(f"(subsampled {n})") == (n > 1), rays
        images[n] = (int(rays.split()[3].replace(",", "")), read_image(out)[0])
    assert images[1][0] == 48 * 40 and 12 * 10 <= images[4][0] < 48 * 40 // 2
    full, sub = images[1][1], images[4][1]
    assert np.abs(sub[..., :4] - full[..., :4]).max() < 0.2
    assert np.array_equal(np.isinf(sub[..., 4]), np.isinf(full[..., 4]))  # the silhouette is traced


def test_pixel_trace_lists_the_steps(sphere) -> None:
    res = gv_render(str(sphere), "--width", "16", "--height", "16", "--pixel", "8,8", "-q", "--filter", "sw")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("pixel 8,8:") and "opacity" in lines[1]
    steps = [line.split() for line in lines[2:] if line.split() and line.split()[0].isdigit()]
    assert len(steps) > 3 and any(s[1] == "sample" for s in steps)
    opacity = [float(s[-1]) for s in steps]
    assert opacity == sorted(opacity)  # accumulated opacity never decreases


def test_camera_inside_the_volume(sphere, tmp_path) -> None:
    out = tmp_path / "in.exr"
    res = gv_render(
        str(sphere),
        "-o",
        str(out),
        "--camera",
        "0,0,0.3:0,0,-1",
        "--fov",
        "90",
        "--width",
        "16",
        "--height",
        "16",
        "-q",
    )
    assert res.returncode == 0, res.stderr
    pixels, _ = read_image(out)
    assert np.all(np.isfinite(pixels[..., :4])) and pixels[..., 3].min() > 0.9  # inside the dense core


def test_devices_still_works() -> None:
    res = gv_render("devices")
    assert res.returncode == 0 and res.stdout.startswith("*")


@pytest.mark.parametrize(
    "args,message",
    [
        (["--width", "0"], "image size 0x512"),
        (["--width", "20000"], "each side must be in 1..16384"),
        (["--width", "16384", "--height", "16384"], "exceeds"),
        (["--step-factor", "0"], "step-factor"),
        (["--subsample", "3"], "subsample 3: must be one of 1, 2, 4, 8"),
        (["--subsample", "2", "--subsample-tolerance", "2"], "subsample-tolerance 2.0: must be in [0, 1]"),
        (["--camera", "orbit:zero"], "--camera"),
        (["--pixel", "99,0", "--width", "8", "--height", "8"], "outside"),
        (["-o", "x.tiff"], "must end in"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(sphere, args, message) -> None:
    res = gv_render(str(sphere), *args)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and res.stderr.count("\n") == 1


def test_missing_and_corrupt_files_exit_2(sphere, tmp_path) -> None:
    res = gv_render(str(tmp_path / "nope.gvo"))
    assert res.returncode == 2 and "no such file" in res.stderr
    bad = tmp_path / "bad.gvo"
    data = bytearray(sphere.read_bytes())
    data[40] ^= 0xFF  # inside the header: its CRC no longer matches
    bad.write_bytes(bytes(data))
    res = gv_render(str(bad))
    assert res.returncode == 2 and "header_crc" in res.stderr and res.stderr.count("\n") == 1


def test_unreadable_brick_exits_2_and_writes_nothing(sphere, tmp_path) -> None:
    """A brick found damaged while streaming fails the job (the image would lack it) and
    leaves the output as it was; --allow-bad-bricks writes the image with it drawn as missing."""
    bad = tmp_path / "bad_brick.gvo"
    damage_bricks(sphere, bad)
    out = tmp_path / "o.png"
    out.write_bytes(b"an earlier image")
    res = gv_render(str(bad), "-o", str(out), "--width", "16", "--height", "16", "-q")
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "checksum mismatch" in res.stderr and "nothing written" in res.stderr
    assert out.read_bytes() == b"an earlier image"
    res = gv_render(str(bad), "-o", str(out), "--width", "16", "--height", "16", "-q", "--allow-bad-bricks")
    assert res.returncode == 0, res.stderr
    pixels, _ = read_image(out)
    assert pixels.shape == (16, 16, 4)
