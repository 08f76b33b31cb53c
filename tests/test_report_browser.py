"""The HTML report in a real browser: Debian's Chromium driven by Playwright. The page loads,
every image decodes, and the slider (moved with the keyboard, as a user would) changes what
is shown: from the image to the reference where they differ, nothing where they are equal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from gv.pipelines.cli_render import main
from gv.pipelines.compare import Thresholds, compare_files
from gv.pipelines.compare_report import write_report
from gv.runtime.image_io import read_image, write_image

CHROMIUM = "/usr/bin/chromium"  # Debian's package (scripts/setup-env.sh); Playwright downloads none


def frame(shift: float = 0.0) -> np.ndarray:
    y, x = np.mgrid[0:24, 0:32].astype(np.float32)
    rgba = np.ones((24, 32, 4), np.float32)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = x / 31, y / 23, 0.3 + shift
    return rgba


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    ref_exr = write_image(tmp / "ref.exr", frame(), np.full((24, 32), 2.0, np.float32))
    img_exr = write_image(tmp / "img.exr", frame(0.5), np.full((24, 32), 2.0, np.float32))
    same = write_image(tmp / "same.png", frame())
    ref_png = write_image(tmp / "ref.png", frame())
    small = write_image(tmp / "small.png", frame()[:20])
    t = Thresholds(fail=0.004, fail_percent=2.0, hard_fail=0.012)
    cases = [
        ("changed", img_exr, ref_exr, compare_files(img_exr, ref_exr, t)),
        ("equal", same, ref_png, compare_files(same, ref_png, t)),
        ("regenerated", ref_png, ref_png, None),
        ("other size", small, ref_png, None),
    ]
    return write_report(tmp / "out", cases)


def wipe_shots(page, section: str) -> tuple[bytes, bytes, str, str]:
    """Screenshots of a case's wipe with the slider at each end (Home, End keys), and the clips."""
    slider = page.locator(f"{section} input[type=range]")
    wipe = page.locator(f"{section} .wipe")
    top = page.locator(f"{section} .wipe .top")
    slider.focus()
    slider.press("Home")
    at_image, clip_image = wipe.screenshot(), top.evaluate("e => e.style.clipPath")
    slider.press("End")
    at_reference, clip_reference = wipe.screenshot(), top.evaluate("e => e.style.clipPath")
    return at_image, at_reference, clip_image, clip_reference


def decoded(shot: bytes, tmp: Path) -> np.ndarray:
    path = tmp / "shot.png"
    path.write_bytes(shot)
    return read_image(path)[0]


@pytest.mark.slow
def test_the_report_in_chromium(report, tmp_path) -> None:
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM)
        try:
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(report.as_uri())
            page.wait_for_load_state("load")
            assert page.locator("section.case").count() == 4
            sizes = page.eval_on_selector_all("img", "els => els.map(e => [e.complete, e.naturalWidth, e.alt])")
            # image and reference for each case, a difference where the two can be compared
            assert len(sizes) == 4 * 2 + 2
            assert all(complete and width > 0 for complete, width, _ in sizes), sizes
            assert [alt for *_, alt in sizes].count("difference") == 2

            at_image, at_reference, clip_image, clip_reference = wipe_shots(page, "#case-0")
            assert (clip_image, clip_reference) == ("inset(0px 0px 0px 0%)", "inset(0px 0px 0px 100%)")
            # the rows inside (the box may start between two device pixels: one more row is caught)
            image, reference = decoded(at_image, tmp_path)[1:-1], decoded(at_reference, tmp_path)[1:-1]
            assert image.shape[1] == reference.shape[1] == 32
            # the image's blue is 0.8 (linear), the reference's 0.3: sRGB 231 against 149
            assert np.all(np.abs(image[..., 2] * 255 - 231) <= 2)
            assert np.all(np.abs(reference[..., 2] * 255 - 149) <= 2)
            equal_image, equal_reference, *_ = wipe_shots(page, "#case-1")
            assert equal_image == equal_reference  # the same pictures: the wipe shows no change

            flicker = page.locator("#case-0 button.flicker")
            flicker.click()
            page.wait_for_function(
                "() => document.querySelector('#case-0 .top').style.clipPath.endsWith(' 0%)')", timeout=3000
            )
            flicker.click()
            assert flicker.inner_text() == "flicker"
            assert errors == []
        finally:
            browser.close()


def test_compare_writes_the_report(tmp_path, capsys) -> None:
    write_image(tmp_path / "a.png", frame())
    write_image(tmp_path / "b.png", frame(0.2))
    assert main(["compare", str(tmp_path / "a.png"), str(tmp_path / "b.png"), "--html", str(tmp_path / "r")]) == 2
    page = (tmp_path / "r" / "index.html").read_text()
    assert "report written to" in capsys.readouterr().out
    assert page.count('<section class="case"') == 1 and "FAILURE" in page and 'src="http' not in page
