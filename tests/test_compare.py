"""``gv-render compare``: exit codes and figures against OpenImageIO's own ``idiff`` on the same
pairs of files, then what compare adds (depth, alpha, one-line refusals, the difference image)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from gv.pipelines.cli_render import main
from gv.pipelines.compare import Thresholds, compare_files
from gv.runtime.image_io import read_image, write_image

IDIFF = Path(sys.executable).with_name("idiff")
W, H = 20, 10  # 200 pixels: one pixel is 0.5 %


def write_float(path: Path, pixels: np.ndarray, names=("R", "G", "B", "A")) -> Path:
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "float")
    spec.channelnames = tuple(names)
    if "A" in names:
        spec.alpha_channel = list(names).index("A")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(pixels, np.float32)) and out.close()
    return path


def base() -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    rgba = np.ones((H, W, 4), np.float32)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = x / W, y / H, 0.25
    return rgba


def bumped(pixels: int, by: float) -> np.ndarray:
    """The base with the first ``pixels`` pixels' green raised by ``by``."""
    img = base()
    img.reshape(-1, 4)[:pixels, 1] += by
    return img


# (name, image, idiff-style options): every verdict, reached by every rule
CASES = [
    ("identical", base(), []),
    ("under_warn", bumped(200, 0.001), ["-warn", "0.002", "-fail", "0.004"]),
    ("over_warn_none_failing", bumped(200, 0.003), ["-warn", "0.002", "-fail", "0.004"]),  # idiff 3.0: a pass
    ("over_warn", bumped(4, 0.01), ["-warn", "0.002", "-fail", "0.004", "-failpercent", "5"]),
    (
        "warnpercent_under",
        bumped(4, 0.01),
        ["-warn", "0.002", "-warnpercent", "5", "-fail", "0.004", "-failpercent", "5"],
    ),
    (
        "warnpercent_over",
        bumped(4, 0.01),
        ["-warn", "0.002", "-warnpercent", "1", "-fail", "0.004", "-failpercent", "5"],
    ),
    ("hardwarn", bumped(1, 0.01), ["-warnpercent", "5", "-hardwarn", "0.005", "-fail", "0.004", "-failpercent", "2"]),
    ("allowfailures", bumped(3, 0.05), ["-fail", "0.004", "-hardfail", "0.012", "-allowfailures", "3"]),
    ("over_fail", bumped(10, 0.01), ["-fail", "0.004"]),
    ("failpercent_under", bumped(10, 0.01), ["-fail", "0.004", "-failpercent", "6"]),
    ("failpercent_over", bumped(10, 0.01), ["-fail", "0.004", "-failpercent", "4"]),
    ("hardfail", bumped(1, 0.05), ["-fail", "0.004", "-failpercent", "2", "-hardfail", "0.012"]),
    ("under_hardfail", bumped(1, 0.01), ["-fail", "0.004", "-failpercent", "2", "-hardfail", "0.012"]),
    ("defaults", bumped(1, 1e-5), []),
]


def idiff(a: Path, b: Path, options: list[str]) -> tuple[int, dict]:
    """idiff's exit code and, from its verbose report, its figures."""
    proc = subprocess.run([str(IDIFF), "-v", *options, str(a), str(b)], capture_output=True, text=True, timeout=60)
    out = proc.stdout
    figures = {}
    for key, label in (("mean", "Mean error"), ("rms", "RMS error"), ("psnr", "Peak SNR"), ("max", "Max error")):
        m = re.search(rf"{label}\s*=\s*(\S+)", out)
        if m:
            figures[key] = float(m.group(1))
    counts = re.findall(r"(\d+) pixels \(", out)
    if counts:
        figures["warned"], figures["failed"] = int(counts[0]), int(counts[1])
    return proc.returncode, figures


def ours(a: Path, b: Path, options: list[str], capsys) -> tuple[int, dict]:
    """gv-render compare's exit code and JSON figures for idiff's options (``-fail`` → ``--fail``)."""
    code = main(
        ["compare", str(a), str(b), "--json", *[o.replace("-", "--", 1) if o[0] == "-" else o for o in options]]
    )
    report = json.loads(capsys.readouterr().out)
    assert report["status"] == code
    figures = report["groups"][0]["figures"]
    for key in ("mean_error", "rms_error", "psnr", "max_error"):
        figures[key] = float(figures[key])  # JSON writes infinities as "inf"
    return code, figures


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return write_float(tmp_path_factory.mktemp("ref") / "reference.exr", base())


@pytest.mark.parametrize("name,image,options", CASES, ids=[c[0] for c in CASES])
def test_exit_codes_and_figures_match_idiff(tmp_path, capsys, reference, name, image, options) -> None:
    a = write_float(tmp_path / f"{name}.exr", image)
    their_code, theirs = idiff(a, reference, options)
    our_code, figures = ours(a, reference, options, capsys)
    assert our_code == their_code
    assert figures["max_error"] == pytest.approx(theirs.get("max", 0.0), rel=1e-5, abs=1e-7)
    if "mean" in theirs:  # idiff prints its figures only for a pair that is not a pass
        assert figures["mean_error"] == pytest.approx(theirs["mean"], rel=1e-4)
        assert figures["rms_error"] == pytest.approx(theirs["rms"], rel=1e-4)
        assert figures["psnr"] == pytest.approx(theirs["psnr"], rel=1e-4)
        assert (figures["warned"], figures["failed"]) == (theirs["warned"], theirs["failed"])


def test_the_cases_reach_every_verdict(tmp_path, reference) -> None:
    codes = set()
    for name, image, options in CASES:
        codes.add(idiff(write_float(tmp_path / f"{name}.exr", image), reference, options)[0])
    assert codes == {0, 1, 2}


def test_opaque_pngs_match_idiff(tmp_path, capsys) -> None:
    write_image(tmp_path / "ref.png", base())
    write_image(tmp_path / "img.png", bumped(12, 0.02))
    for options in (["-fail", "0.004"], ["-fail", "0.004", "-failpercent", "10"], ["-fail", "0.2"]):
        their_code, theirs = idiff(tmp_path / "img.png", tmp_path / "ref.png", options)
        our_code, figures = ours(tmp_path / "img.png", tmp_path / "ref.png", options, capsys)
        assert our_code == their_code
        assert figures["max_error"] == pytest.approx(theirs.get("max", 0.0), rel=1e-5)


def run_cli(args: list[str], capsys) -> tuple[int, list[str]]:
    code = main(["compare", *args])
    return code, capsys.readouterr().err.strip().splitlines()


def test_different_sizes_and_channel_sets_exit_3_in_one_line(tmp_path, capsys, reference) -> None:
    small = write_float(tmp_path / "small.exr", base()[:, :19])
    code, err = run_cli([str(small), str(reference)], capsys)
    assert code == 3 and len(err) == 1 and "19x10" in err[0] and "20x10" in err[0]
    rgb = write_float(tmp_path / "rgb.exr", base()[..., :3], ("R", "G", "B"))
    code, err = run_cli([str(rgb), str(reference)], capsys)
    assert code == 3 and len(err) == 1 and "channel sets" in err[0] and "R,G,B,A" in err[0]
    code, err = run_cli([str(rgb), str(reference), "--channels", "R,G,A"], capsys)
    assert code == 3 and len(err) == 1 and "no channel A" in err[0]
    assert run_cli([str(rgb), str(reference), "--channels", "R,G,B"], capsys)[0] == 0


def test_a_missing_file_or_a_non_image_exits_4_in_one_line(tmp_path, capsys, reference) -> None:
    code, err = run_cli([str(tmp_path / "nothing.exr"), str(reference)], capsys)
    assert code == 4 and len(err) == 1 and "nothing.exr" in err[0] and "no such file" in err[0]
    junk = tmp_path / "junk.png"
    junk.write_text("not a picture")
    code, err = run_cli([str(reference), str(junk)], capsys)
    assert code == 4 and len(err) == 1 and "junk.png" in err[0]
    assert idiff(reference, junk, [])[0] == 4  # idiff's code for the same


def test_colour_is_compared_premultiplied(tmp_path) -> None:
    clear = base()
    clear[:3, :3] = 0.0
    write_image(tmp_path / "clear.png", clear)
    hidden = np.rint(read_image(tmp_path / "clear.png")[0] * 255).astype(np.uint8)
    hidden[:3, :3, :3] = (255, 0, 255)  # a colour under alpha 0, stored as PNG stores straight alpha
    spec = oiio.ImageSpec(W, H, 4, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(tmp_path / "hidden.png"))
    assert out.open(str(tmp_path / "hidden.png"), spec) and out.write_image(hidden) and out.close()
    assert read_image(tmp_path / "hidden.png")[0][0, 0, 0] == 1.0  # the colour is in the file
    assert compare_files(tmp_path / "hidden.png", tmp_path / "clear.png").status == 0
    assert idiff(tmp_path / "hidden.png", tmp_path / "clear.png", [])[0] == 0
    half = clear.copy()
    half[:3, :3] = (0.25, 0.25, 0.25, 0.5)
    write_image(tmp_path / "half.png", half)
    result = compare_files(tmp_path / "half.png", tmp_path / "clear.png", Thresholds(fail=0.004))
    assert result.status == 2 and result.group("colour").figures.failed == 9


def with_depth(depth: np.ndarray) -> np.ndarray:
    return np.concatenate([base(), depth[..., None].astype(np.float32)], axis=-1)


def test_depth_has_its_own_tolerance_and_hits_against_misses_fail(tmp_path, capsys) -> None:
    z = np.full((H, W), 2.0, np.float32)
    z[:, :5] = np.inf  # nothing hit
    names = ("R", "G", "B", "A", "Z")
    ref = write_float(tmp_path / "ref.exr", with_depth(z), names)
    near = write_float(tmp_path / "near.exr", with_depth(z + 0.05), names)
    assert compare_files(near, ref, Thresholds(fail=0.004)).status == 2  # colour's threshold
    result = compare_files(near, ref, Thresholds(fail=0.004, depth_fail=0.1))
    assert result.status == 0 and result.group("depth").figures.max_error == pytest.approx(0.05, rel=1e-5)
    assert result.group("colour").figures.failed == 0
    moved = z.copy()
    moved[0, 5] = np.inf  # one pixel now missed
    moved[1, 4] = 2.0  # one now hit
    moved_path = write_float(tmp_path / "moved.exr", with_depth(moved), names)
    result = compare_files(moved_path, ref, Thresholds(fail=0.004, depth_fail=0.1))
    depth = result.group("depth").figures
    assert (depth.hit_miss, depth.failed, result.status) == (2, 2, 2)
    lenient = Thresholds(fail=0.004, fail_percent=1.5, warn_percent=1.5, depth_fail=0.1)
    assert compare_files(moved_path, ref, lenient).status == 0
    code = main(["compare", str(moved_path), str(ref), "--depth-fail", "0.1"])
    assert code == 2 and "2 pixels hit in one image and missed" in capsys.readouterr().out


def test_the_difference_image_is_scaled_for_viewing(tmp_path, capsys, reference) -> None:
    img = write_float(tmp_path / "img.exr", bumped(3, 0.01))
    for name, scale in (("d.exr", None), ("d.png", None), ("x.exr", "10")):
        extra = ["--diff-scale", scale] if scale else []
        assert main(["compare", str(img), str(reference), "--diff", str(tmp_path / name), *extra]) == 2
        diff, names = read_image(tmp_path / name)
        assert names == ["R", "G", "B", "A"] and np.all(diff[..., 3] == 1)
        changed = np.zeros((H, W), bool)
        changed.reshape(-1)[:3] = True
        assert np.all(diff[~changed][:, :3] == 0) and np.all(diff[changed][:, 0] == 0)
        want = 0.1 if scale else 1.0
        assert diff[changed][:, 1] == pytest.approx(np.full(3, want), abs=1 / 255 if name.endswith("png") else 1e-4)
    assert "difference ×10 written" in capsys.readouterr().out
    code, err = run_cli([str(img), str(reference), "--diff", str(tmp_path / "no" / "d.exr")], capsys)
    assert code == 2 and len(err) == 1 and "does not exist" in err[0]


def test_per_channel_figures(tmp_path, reference) -> None:
    result = compare_files(write_float(tmp_path / "img.exr", bumped(10, 0.01)), reference, Thresholds(fail=0.004))
    colour = result.group("colour")
    assert [c.channels[0] for c in colour.per_channel] == ["R", "G", "B", "A"]
    assert [c.failed for c in colour.per_channel] == [0, 10, 0, 0]
    assert colour.per_channel[1].max_error == pytest.approx(0.01, rel=1e-4)
    assert colour.per_channel[0].psnr == float("inf") and np.isfinite(colour.figures.psnr)
    assert "FAILURE" in result.summary().splitlines()[-1]


def test_the_command_line_entry_point(tmp_path, reference) -> None:
    gv_render = Path(sys.executable).with_name("gv-render")
    proc = subprocess.run([str(gv_render), "compare", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "4 a file cannot be read" in proc.stdout and "--failpercent" in proc.stdout
    proc = subprocess.run(
        [str(gv_render), "compare", str(reference), str(reference)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and proc.stdout.strip().endswith("PASS")
