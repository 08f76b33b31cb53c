"""``gv.testing``: a pytest plugin for regression image tests of gv renders (loaded by pytest
through the ``pytest11`` entry point once gv is installed).

    from gv.pipelines import RenderSettings, orbit

    def test_torus(gv_image):
        gv_image.check_gvo("assets/torus.gvo", orbit(3.2, 20, 35), 128, 96, RenderSettings(density_scale=20))

    def test_shot(gv_image):
        gv_image.check_scene("scenes/shot.toml", ["render.width=160", "render.height=120"])

Paths are relative to the test file's folder. The reference is
``<test folder>/references/<test name>.png`` (``name=`` and ``references=`` change it; a
``.exr`` reference, ``ext=".exr"``, keeps float colour and depth). ``pytest --gv-regen``
writes the references instead of comparing. A failure writes ``image``, ``reference`` and
``difference`` (scaled so that the largest difference is white) under
``test-output/gv/<test name>/`` of the rootdir (``--gv-output DIR`` moves it), and names that
folder in its message. ``--gv-report DIR`` writes one HTML page of every case checked.
``--gv-device`` picks the OpenCL device (default ``$GV_DEVICE``, else PoCL).

**Default tolerance** (:data:`DEFAULT_THRESHOLDS`), as gv's own golden tests apply it
(tests/test_render_golden.py) and OpenImageIO's test suite states it: colour compared
premultiplied, in the 8-bit sRGB units of the PNG; a pixel fails if a channel differs by more
than 0.004, the test fails if more than 2 % of the pixels fail or one channel differs by more
than 0.012 (the warning thresholds are the same, so a check passes or fails). This is the tolerance for a
reference made on another device (PoCL against an NVIDIA GPU, whose hardware trilinear
weights are 8-bit). On one device the render is deterministic: the same file, settings and
device give the same bytes on every run, in the pixels and in the PNG and EXR files (whose
headers carry no time of writing: SOURCE_DATE_EPOCH's date, or 1970)
(tests/test_testing_plugin.py), so ``thresholds=EXACT`` may be asked for there.

Every comparison is ``gv-render compare``'s (gv.pipelines.compare), on the files written.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gv.pipelines.compare import FAILURE, PASS, CompareError, Comparison, Thresholds, compare_files, write_difference

# The golden tests' tolerance (OpenImageIO's suite): fail 0.004, 2 % of the pixels, hard fail 0.012.
DEFAULT_THRESHOLDS = Thresholds(fail=0.004, fail_percent=2.0, hard_fail=0.012, warn=0.004, warn_percent=2.0)
EXACT = Thresholds(fail=0.0, warn=0.0)
OUTPUT = Path("test-output") / "gv"
REGEN_HINT = "pytest --gv-regen"


class GvImageWarning(UserWarning):
    """A render passed with some pixels over the fail threshold (within the allowed percent)."""


@dataclass
class Case:
    """One checked image, for the report."""

    name: str
    image: Path
    reference: Path
    comparison: Comparison | None
    regenerated: bool = False


def check_image(
    rgba: np.ndarray,
    reference: Path,
    output: Path,
    *,
    name: str,
    depth: np.ndarray | None = None,
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    regen: bool = False,
    regen_hint: str = REGEN_HINT,
    cases: list[Case] | None = None,
) -> Comparison | None:
    """Compare a render (premultiplied linear RGBA, optional ray depth) with ``reference``.

    The render is written in the reference's format (gv.runtime.image_io) and compared with
    gv.pipelines.compare. ``regen`` writes the reference instead (folders made). On a failure
    ``image``, ``reference`` and ``difference`` are written under ``output`` and the test fails
    naming it; ``output`` is left alone otherwise. ``cases`` collects what the report shows.
    """
    from gv.runtime.image_io import write_image

    ext = reference.suffix.lower()
    with_depth = depth if ext == ".exr" else None
    if regen:
        reference.parent.mkdir(parents=True, exist_ok=True)
        write_image(reference, rgba, with_depth)
        if cases is not None:
            cases.append(Case(name, reference, reference, None, regenerated=True))
        return None
    if not reference.is_file():
        pytest.fail(f"{name}: missing reference {reference}: run {regen_hint}", pytrace=False)
    with tempfile.TemporaryDirectory(prefix="gv-image-") as tmp:
        image = write_image(Path(tmp) / f"image{ext}", rgba, with_depth)
        try:
            result = compare_files(image, reference, thresholds)
        except CompareError as exc:
            result = None
            message = f"{name}: {exc}".replace(str(image), "the render")
        kept = keep_files(image, reference, output) if result is None or result.status >= FAILURE else None
        if cases is not None:
            cases.append(Case(name, kept[0] if kept else image, reference, result))
            if not kept:  # the report copies the render before the folder goes
                cases[-1].image = _stash(image, name)
    if result is None:
        pytest.fail(f"{message} (image and reference in {output})", pytrace=False)
    if result.status >= FAILURE:
        pytest.fail(f"{name}: {figures_line(result)} (image, reference and difference in {output})", pytrace=False)
    if result.status > PASS:
        warnings.warn(GvImageWarning(f"{name}: passed with {figures_line(result)}"), stacklevel=2)
    return result


def figures_line(result: Comparison) -> str:
    group = result.groups[0]
    f = group.figures
    return (
        f"{100 * f.failed / result.pixels:.2f}% pixels over {group.fail:g}, max error {f.max_error:.4f}, "
        f"PSNR {f.psnr:.2f} dB"
    )


def keep_files(image: Path, reference: Path, output: Path) -> tuple[Path, Path]:
    """image / reference / difference of a failed check under ``output`` (made afresh)."""
    if output.exists():
        shutil.rmtree(output)
    output.mkdir(parents=True)
    ext = reference.suffix.lower()
    kept = output / f"image{ext}"
    shutil.copyfile(image, kept)
    shutil.copyfile(reference, output / f"reference{ext}")
    try:
        write_difference(image, reference, output / "difference.png")
    except CompareError:
        pass  # sizes or channels differ: there is no difference image to draw
    return kept, output / f"reference{ext}"


_STASH: list[tempfile.TemporaryDirectory] = []


def _stash(image: Path, name: str) -> Path:
    """A copy of a passing render that lives until the session ends (for the report)."""
    if not _STASH:
        _STASH.append(tempfile.TemporaryDirectory(prefix="gv-report-"))
    target = Path(_STASH[0].name) / f"{safe_name(name)}{image.suffix}"
    shutil.copyfile(image, target)
    return target


def safe_name(text: str) -> str:
    """A test name as a file name: ``test_x[hw-64]`` → ``test_x-hw-64``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "image"


class ImageCheck:
    """The ``gv_image`` fixture: render with stated settings and compare with a reference."""

    def __init__(self, request: pytest.FixtureRequest) -> None:
        self._request = request
        config = request.config
        self.folder = Path(request.node.path).parent
        self.references = self.folder / "references"
        self.thresholds = DEFAULT_THRESHOLDS
        self.regen = bool(config.getoption("gv_regen"))
        self.device = config.getoption("gv_device")
        out = config.getoption("gv_output")
        self.output = Path(out) if out else Path(config.rootpath) / OUTPUT
        self.name = safe_name(request.node.name)

    def path(self, path: str | os.PathLike[str]) -> Path:
        p = Path(path)
        return p if p.is_absolute() else self.folder / p

    def check(
        self,
        rgba: np.ndarray,
        depth: np.ndarray | None = None,
        *,
        name: str | None = None,
        ext: str = ".png",
        thresholds: Thresholds | None = None,
        references: str | os.PathLike[str] | None = None,
    ) -> Comparison | None:
        """Compare an image you rendered (premultiplied linear RGBA) with ``<references>/<name><ext>``."""
        name = safe_name(name) if name else self.name
        folder = self.path(references) if references is not None else self.references
        return check_image(
            rgba,
            folder / f"{name}{ext}",
            self.output / name,
            name=name,
            depth=depth,
            thresholds=thresholds or self.thresholds,
            regen=self.regen,
            cases=self._request.config.stash.get(CASES_KEY, None),
        )

    def render_gvo(self, path, camera, width: int, height: int, settings=None, *, filter: str = "auto", **kwargs):
        """A converged render of a ``.gvo`` file (gv.pipelines.Pipeline) on the session's device;
        a render that does not converge (the cache too small for the view) fails the test."""
        from gv.cl.device import get_context
        from gv.pipelines import Pipeline

        with Pipeline(self.path(path), device=get_context(self.device), filter=filter) as gv:
            image = gv.render(camera, width, height, settings=settings, **kwargs)
        if not image.converged:
            pytest.fail(f"{self.name}: the render of {path} did not converge", pytrace=False)
        return image

    def check_gvo(self, path, camera, width: int, height: int, settings=None, *, filter: str = "auto", **check: Any):
        """Render a ``.gvo`` file and compare (keywords of :meth:`check`: name, ext, thresholds, references)."""
        image = self.render_gvo(path, camera, width, height, settings, filter=filter)
        return self.check(image.rgba, image.depth, **check)

    def render_scene(self, path, overrides: Sequence[str] = ()) -> tuple[np.ndarray, np.ndarray]:
        """(rgba, depth) of a scene file with ``-D``-style overrides; its outputs go to a temporary folder."""
        from gv.cl.device import get_context
        from gv.pipelines.scene import load_scene
        from gv.pipelines.scene_render import render_scene

        scene, base = load_scene(self.path(path), list(overrides))
        with tempfile.TemporaryDirectory(prefix="gv-scene-") as tmp:
            scene = replace(scene, output=replace(scene.output, image=str(Path(tmp) / "scene.exr"), png=None))
            summary = render_scene(scene, base, device=get_context(self.device), output_root=Path(tmp))
        return summary["rgba"], summary["depth"]

    def check_scene(self, path, overrides: Sequence[str] = (), **check: Any):
        """Render a scene file and compare (keywords of :meth:`check`)."""
        rgba, depth = self.render_scene(path, overrides)
        return self.check(rgba, depth, **check)


CASES_KEY = pytest.StashKey[list[Case]]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("gv", "gv regression images (gv.testing)")
    group.addoption("--gv-regen", action="store_true", dest="gv_regen", help="write references instead of comparing")
    group.addoption("--gv-output", dest="gv_output", default=None, help="folder for failures (test-output/gv)")
    group.addoption("--gv-report", dest="gv_report", default=None, metavar="DIR", help="write an HTML report in DIR")
    group.addoption("--gv-device", dest="gv_device", default=None, help="OpenCL device (default $GV_DEVICE, else PoCL)")


def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("gv_report", None):
        config.stash[CASES_KEY] = []


def pytest_sessionfinish(session: pytest.Session) -> None:
    config = session.config
    folder = config.getoption("gv_report", None)
    cases = config.stash.get(CASES_KEY, None)
    if folder and cases is not None:
        from gv.pipelines.compare_report import write_report

        write_report(Path(folder), [(c.name, c.image, c.reference, c.comparison) for c in cases])
    for stash in _STASH:
        stash.cleanup()
    _STASH.clear()


@pytest.fixture
def gv_image(request: pytest.FixtureRequest) -> ImageCheck:
    """Render with stated settings and compare with a reference under the test's folder (gv.testing)."""
    return ImageCheck(request)
