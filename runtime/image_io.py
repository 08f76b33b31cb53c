"""Writing and reading frames with OpenImageIO.

EXR: channels R, G, B, A (premultiplied linear, half or float) and Z (float, the ray
distance; +inf where nothing was hit, which compositors read as "infinitely far").
PNG: 8-bit RGBA with straight alpha, as PNG defines it: colour is un-premultiplied, then
sRGB-encoded; alpha is written as is. Depth is not stored.

Images are written atomically (gv/atomic.py): a failed write leaves an earlier image whole.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gv.atomic import atomic_output, check_output_path
from gv.errors import GvError, GvInputError

FORMATS = (".exr", ".png")


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def to_png_pixels(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied linear float RGBA → straight-alpha sRGB uint8 RGBA."""
    a = rgba[..., 3:4]
    straight = np.where(a > 0, rgba[..., :3] / np.maximum(a, 1e-12), 0.0)
    out = np.concatenate([srgb_encode(straight), np.clip(a, 0, 1)], axis=-1)
    return np.rint(out * 255.0).astype(np.uint8)


def file_date() -> str:
    """The date written into image headers: SOURCE_DATE_EPOCH's (reproducible builds), else 1970."""
    import time

    try:
        seconds = int(os.environ.get("SOURCE_DATE_EPOCH", "0"))
    except ValueError:
        seconds = 0
    return time.strftime("%Y:%m:%d %H:%M:%S", time.gmtime(max(seconds, 0)))


def write_image(path: str | os.PathLike[str], rgba: np.ndarray, depth: np.ndarray | None = None) -> Path:
    import OpenImageIO as oiio

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise GvInputError(f"{path}: output format must be one of {FORMATS}")
    h, w = rgba.shape[:2]
    if ext == ".exr":
        names = ["R", "G", "B", "A"] + (["Z"] if depth is not None else [])
        pixels = rgba.astype(np.float32)
        if depth is not None:
            pixels = np.concatenate([pixels, depth.astype(np.float32)[..., None]], axis=-1)
        spec = oiio.ImageSpec(w, h, len(names), "float")
        spec.channelnames = tuple(names)
        spec.alpha_channel = 3
        if depth is not None:
            spec.z_channel = 4
        spec.attribute("compression", "zip")
        # OpenEXR stamps the time of writing (capDate) unless told a date: the same render must
        # give the same bytes, so the date is that of SOURCE_DATE_EPOCH, or the epoch
        spec.attribute("DateTime", file_date())
    else:
        pixels = to_png_pixels(rgba)
        spec = oiio.ImageSpec(w, h, 4, "uint8")
        spec.alpha_channel = 3
        spec.attribute("oiio:UnassociatedAlpha", 1)  # already straight: no division on the way out
    with atomic_output(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise GvError(f"cannot write {path}: {_oiio_error(out, tmp, path)}")
        try:
            written = out.write_image(np.ascontiguousarray(pixels))
            error = "" if written else _oiio_error(out, tmp, path)
        finally:
            closed = out.close()  # flushes the file: a full disk shows here
        if not (written and closed):
            raise GvError(f"cannot write {path}: {error or _oiio_error(out, tmp, path)}")
    return path


def check_image_output(path: str | os.PathLike[str], what: str, *, make_folders: bool = False) -> Path:
    """Refuse, before any rendering, an image output of an unknown format or that cannot be
    written (gv/atomic.py check_output_path)."""
    if Path(path).suffix.lower() not in FORMATS:
        raise GvInputError(f"{what}: the output must end in one of {FORMATS}")
    return check_output_path(path, what, make_folders=make_folders)


def _oiio_error(out, tmp: Path, path: Path) -> str:
    """OpenImageIO's reason, naming the target rather than the temporary file."""
    import OpenImageIO as oiio

    text = (out.geterror() if out is not None else "") or oiio.geterror() or "OpenImageIO gave no reason"
    return " ".join(text.split()).replace(str(tmp), str(path))


def read_image(path: str | os.PathLike[str]) -> tuple[np.ndarray, list[str]]:
    """(float32 pixels (H, W, C), channel names) of any image OpenImageIO reads, values as
    stored (a PNG's straight alpha is not premultiplied on the way in)."""
    import OpenImageIO as oiio

    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise GvInputError(f"cannot read {path}: {oiio.geterror()}")
    try:
        pixels = inp.read_image("float")
        names = list(inp.spec().channelnames)
    finally:
        inp.close()
    if pixels is None:
        raise GvInputError(f"cannot read {path}")
    return np.asarray(pixels, dtype=np.float32), names
