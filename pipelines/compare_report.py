"""An HTML report of image comparisons: one self-contained page (``DIR/index.html``) with, for
each case, the image, the reference and their difference (PNGs made by OpenImageIO, embedded
as data URLs), the figures of gv.pipelines.compare, and a slider that wipes between image and
reference (a button flickers between them).

Written by ``gv-render compare --html DIR`` and by the pytest plugin's ``--gv-report DIR``.
Float images (EXR) are shown as gv writes PNGs: un-premultiplied, sRGB-encoded, 8 bits.
"""

from __future__ import annotations

import base64
import html
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gv.atomic import write_text
from gv.pipelines.compare import VERDICTS, CompareError, Comparison, is_depth, write_difference

# (case name, image file, reference file, comparison or None: regenerated, or not comparable)
ReportCase = tuple[str, "str | os.PathLike[str]", "str | os.PathLike[str]", "Comparison | None"]

STYLE = """
body { font: 14px system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.1em; margin: 0 0 .5em; }
.case { border: 1px solid #ccc; border-radius: 6px; padding: 1em; margin: 0 0 1.5em; }
.PASS { color: #17702a; } .WARNING { color: #9a6700; } .FAILURE, .ERROR { color: #b3261e; }
.REGENERATED { color: #555; }
.row { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
figure { margin: 0; } figcaption { font-size: .85em; color: #555; }
.wipe { position: relative; width: fit-content;
  background: repeating-conic-gradient(#ddd 0 25%, #fff 0 50%) 0 0 / 16px 16px; }
.wipe img, figure img { display: block; image-rendering: pixelated; }
.wipe .top { position: absolute; left: 0; top: 0; }
.controls { display: flex; gap: .5em; align-items: center; margin-top: .4em; }
table { border-collapse: collapse; font-size: .85em; } td, th { padding: 2px 8px; text-align: right; }
th:first-child, td:first-child { text-align: left; } tr:nth-child(even) { background: #f4f4f4; }
"""

# The image lies over the reference; the slider clips it from the left: at 0 the whole image
# is seen, at 100 the whole reference. Flicker swaps them every 0.5 s.
SCRIPT = """
function wipeTo(box, percent) {
  box.querySelector('.top').style.clipPath = 'inset(0 0 0 ' + percent + '%)';
}
document.querySelectorAll('.case').forEach(function (c) {
  var box = c.querySelector('.wipe'); if (!box) return;
  var slider = c.querySelector('input[type=range]');
  slider.addEventListener('input', function () { wipeTo(box, slider.value); });
  wipeTo(box, slider.value);
  var timer = null, button = c.querySelector('button.flicker');
  button.addEventListener('click', function () {
    if (timer) {
      clearInterval(timer); timer = null; button.textContent = 'flicker'; wipeTo(box, slider.value); return;
    }
    var shown = 0; button.textContent = 'stop';
    timer = setInterval(function () { shown = 100 - shown; wipeTo(box, shown); }, 500);
  });
});
"""


def png_data_url(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def display_png(path: str | os.PathLike[str]) -> bytes:
    """The file as a PNG a browser shows: a PNG as it is; other formats through gv's PNG writer."""
    from gv.runtime.image_io import read_image, write_image

    path = Path(path)
    if path.suffix.lower() == ".png":
        return path.read_bytes()
    pixels, names = read_image(path)
    keep = [i for i, n in enumerate(names) if not is_depth(n)] or list(range(len(names)))
    pixels, names = pixels[..., keep], [names[i] for i in keep]
    alpha = names.index("A") if "A" in names else None
    colour = [i for i in range(len(names)) if i != alpha][:3]
    rgb = pixels[..., colour] if len(colour) == 3 else np.repeat(pixels[..., colour[:1]], 3, axis=-1)
    a = pixels[..., alpha : alpha + 1] if alpha is not None else np.ones_like(rgb[..., :1])
    with tempfile.TemporaryDirectory(prefix="gv-report-") as tmp:
        return write_image(Path(tmp) / "view.png", np.concatenate([rgb, a], axis=-1)).read_bytes()


def difference_png(image: str | os.PathLike[str], reference: str | os.PathLike[str]) -> tuple[bytes, float] | None:
    """The viewing difference (gv.pipelines.compare.write_difference) as PNG bytes; None where
    the images cannot be compared."""
    with tempfile.TemporaryDirectory(prefix="gv-report-") as tmp:
        target = Path(tmp) / "difference.png"
        try:
            scale = write_difference(image, reference, target)
        except CompareError:
            return None
        return target.read_bytes(), scale


def figures_table(result: Comparison) -> str:
    rows = [
        "<tr><th>channels</th><th>fail / warn</th><th>failed</th><th>warned</th><th>mean</th><th>RMS</th>"
        "<th>max</th><th>at</th><th>PSNR dB</th></tr>"
    ]
    for g in result.groups:
        for f in [g.figures, *g.per_channel]:
            at = f"{f.max_pixel[0]}, {f.max_pixel[1]}, {f.max_channel}" if f.max_error > 0 else ""
            rows.append(
                f"<tr><td>{html.escape(','.join(f.channels))} ({g.kind})</td><td>{g.fail:g} / {g.warn:g}</td>"
                f"<td>{f.failed} ({100 * f.failed / result.pixels:.3g}%)</td>"
                f"<td>{f.warned} ({100 * f.warned / result.pixels:.3g}%)</td>"
                f"<td>{f.mean_error:.4g}</td><td>{f.rms_error:.4g}</td><td>{f.max_error:.4g}</td>"
                f"<td>{html.escape(at)}</td><td>{f.psnr:.2f}</td></tr>"
            )
    return "<table>" + "".join(rows) + "</table>"


def case_html(index: int, name: str, image: Path, reference: Path, result: Comparison | None) -> str:
    if result is not None:
        verdict = VERDICTS[result.status]
    else:
        verdict = "REGENERATED" if image == reference else "ERROR"
    img, ref = png_data_url(display_png(image)), png_data_url(display_png(reference))
    parts = [
        f'<section class="case" id="case-{index}"><h2>{html.escape(name)} <span class="{verdict}">{verdict}</span></h2>'
    ]
    parts.append('<div class="row"><figure><div class="wipe">')
    parts.append(f'<img class="bottom" alt="reference" src="{ref}"><img class="top" alt="image" src="{img}">')
    parts.append(
        '</div><div class="controls"><span>image</span>'
        f'<input type="range" min="0" max="100" value="50" aria-label="wipe {html.escape(name)}">'
        '<span>reference</span><button class="flicker" type="button">flicker</button></div>'
        f"<figcaption>{html.escape(str(image))}<br>{html.escape(str(reference))}</figcaption></figure>"
    )
    diff = difference_png(image, reference) if verdict != "REGENERATED" else None
    if diff is not None:
        parts.append(
            f'<figure><img class="difference" alt="difference" src="{png_data_url(diff[0])}">'
            f"<figcaption>|image − reference| × {diff[1]:.4g}</figcaption></figure>"
        )
    parts.append("</div>")
    if result is not None:
        parts.append(figures_table(result))
    elif verdict == "ERROR":
        parts.append("<p>the images differ in size or channels: no figures</p>")
    parts.append("</section>")
    return "".join(parts)


def write_report(
    folder: str | os.PathLike[str], cases: Sequence[ReportCase], title: str = "gv image comparison"
) -> Path:
    """Write ``folder/index.html`` (folders made) and return its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    counts: dict[str, int] = {}
    sections = []
    for i, (name, image, reference, result) in enumerate(cases):
        section = case_html(i, name, Path(image), Path(reference), result)
        sections.append(section)
        verdict = VERDICTS[result.status] if result is not None else ("REGENERATED" if image == reference else "ERROR")
        counts[verdict] = counts.get(verdict, 0) + 1
    summary = ", ".join(f"{n} {v.lower()}" for v, n in sorted(counts.items())) or "no cases"
    page = (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1><p>{len(cases)} cases: {summary}</p>"
        + "".join(sections)
        + f"<script>{SCRIPT}</script></body></html>\n"
    )
    return write_text(folder / "index.html", page)
