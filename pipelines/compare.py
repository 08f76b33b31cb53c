"""``gv-render compare A B``: image regression with OpenImageIO's ``idiff`` thresholds and exit codes.

    gv-render compare render.exr reference.exr --fail 0.004 --failpercent 2 --hardfail 0.012

A pixel *fails* when one of its channels differs by more than ``--fail`` and *warns* when one
differs by more than ``--warn``. As idiff (3.0) decides: the comparison passes when no more than
``--allowfailures`` pixels fail (0: none), warnings or not; else it fails when more than
``--failpercent`` % of the pixels fail or one channel of one pixel differs by more than
``--hardfail``; else it warns when more than ``--warnpercent`` % warn or a difference exceeds
``--hardwarn``; else it passes. So a warning needs a failing pixel that the percentages allow.
Defaults are idiff's: 1e-6 for both thresholds, 0 % for both percentages, no hard limits.

Exit codes (compare's own, those of idiff):
    0  pass
    1  warning
    2  failure
    3  the images differ in size or in their channel sets (idiff itself pads the smaller
       image with zeros and reports a failure; compare refuses, in one line)
    4  a file cannot be read (missing, not an image)
A usage error (an unknown option) exits 2, as argparse does for every gv command.

What is compared, beyond idiff:
- **Alpha**: colour is compared premultiplied. Files stored with straight alpha (PNG) are
  premultiplied in float after reading; idiff lets the reader premultiply 8-bit data in 8
  bits, so on semi-transparent 8-bit pixels its figures can differ from these by half a
  level (0.002). A colour under alpha 0 is not seen.
- **Depth** channels (``Z``, ``Zback``, ``depth``, ``*.Z``) are judged with their own
  thresholds, ``--depth-fail`` / ``--depth-warn`` (default: the colour ones; ``--depth-warn``
  follows ``--depth-fail`` where only that is given) and the same
  percentages, no hard limit; a pixel hit in one image and missed (+inf) in the other fails.
  (``ImageBufAlgo.compare`` does not count an infinite difference as a failing pixel: idiff
  then fails on its max error alone, whatever the percentages.)
- **Figures**: mean, RMS and max error and PSNR, over the compared channels and per channel,
  all from ``ImageBufAlgo.compare``; ``--diff D.exr|png`` writes |A − B| of the colour
  channels, opaque, scaled for viewing (``--diff-scale``; default: the largest difference
  maps to 1). ``--html DIR`` writes a page with the image, the reference, their difference,
  the figures and a slider between image and reference (gv.pipelines.compare_report).

From Python::

    from gv.pipelines.compare import Thresholds, compare_files
    result = compare_files("render.exr", "reference.exr", Thresholds(fail=0.004, fail_percent=2))
    assert result.status == 0, result.summary()
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gv.atomic import atomic_output, check_output_path
from gv.cli_common import HelpFormatter
from gv.errors import GvError

PASS, WARNING, FAILURE, DIFFERENT_SIZE, FILE_ERROR = 0, 1, 2, 3, 4
VERDICTS = {PASS: "PASS", WARNING: "WARNING", FAILURE: "FAILURE"}
DEPTH_NAMES = ("z", "zback", "depth")


class CompareError(GvError):
    """The images cannot be compared: different sizes or channel sets (3), a file that cannot
    be read (4). The message is one line naming the file."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass(frozen=True)
class Thresholds:
    """idiff's thresholds (its defaults), plus the depth channels' own (None: the colour ones)."""

    fail: float = 1e-6
    fail_percent: float = 0.0
    hard_fail: float = math.inf
    warn: float = 1e-6
    warn_percent: float = 0.0
    hard_warn: float = math.inf
    allow_failures: int = 0
    depth_fail: float | None = None
    depth_warn: float | None = None


@dataclass
class Figures:
    """What ``ImageBufAlgo.compare`` says of a set of channels."""

    channels: list[str]
    mean_error: float
    rms_error: float
    psnr: float
    max_error: float
    max_pixel: tuple[int, int]
    max_channel: str
    warned: int
    failed: int
    hit_miss: int = 0  # depth: pixels hit (finite) in one image, missed (+inf) in the other


@dataclass
class Group:
    """One set of channels judged together (colour, or depth) with its thresholds and verdict."""

    kind: str  # "colour" or "depth"
    fail: float
    warn: float
    figures: Figures
    per_channel: list[Figures]
    status: int = PASS


@dataclass
class Comparison:
    """The result of comparing image ``a`` with reference ``b``: ``status`` is the exit code."""

    a: str
    b: str
    width: int
    height: int
    groups: list[Group]
    thresholds: Thresholds
    status: int = PASS
    notes: list[str] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        return VERDICTS[self.status]

    @property
    def pixels(self) -> int:
        return max(self.width * self.height, 1)

    def group(self, kind: str) -> Group | None:
        return next((g for g in self.groups if g.kind == kind), None)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["verdict"] = self.verdict
        return _finite_json(d)

    def summary(self) -> str:
        """The report ``gv-render compare`` prints: figures per group and channel, then the verdict."""
        lines = [f'Comparing "{self.a}" and "{self.b}" ({self.width}x{self.height})']
        for g in self.groups:
            f = g.figures
            where = f" @ ({f.max_pixel[0]}, {f.max_pixel[1]}, {f.max_channel})" if f.max_error > 0 else ""
            lines.append(
                f"  {','.join(f.channels)} ({g.kind}): mean error {_num(f.mean_error)}, RMS {_num(f.rms_error)}, "
                f"PSNR {_num(f.psnr)} dB, max {_num(f.max_error)}{where}"
            )
            lines.append(
                f"    {f.warned} pixels ({100 * f.warned / self.pixels:.3g}%) over {g.warn:g}, "
                f"{f.failed} pixels ({100 * f.failed / self.pixels:.3g}%) over {g.fail:g}: {VERDICTS[g.status]}"
            )
            if f.hit_miss:
                lines.append(f"    {f.hit_miss} pixels hit in one image and missed (+inf) in the other")
            for c in g.per_channel:
                lines.append(
                    f"    {c.channels[0]:<6} mean {_num(c.mean_error)}  RMS {_num(c.rms_error)}  "
                    f"max {_num(c.max_error)}  PSNR {_num(c.psnr)} dB  fail {c.failed}"
                )
        lines += [f"  {n}" for n in self.notes]
        lines.append(self.verdict)
        return "\n".join(lines)


def _num(x: float) -> str:
    return f"{x:.6g}"


def _finite_json(value):
    """JSON has no infinities: they become the strings "inf" / "-inf" (and nan "nan")."""
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_json(v) for v in value]
    return value


def is_depth(name: str) -> bool:
    return name.lower().rsplit(".", 1)[-1] in DEPTH_NAMES


def read(path: str | os.PathLike[str]):
    """An ``ImageBuf`` of the file's first subimage in float, colour premultiplied; a
    CompareError (4) naming the file if it cannot be read."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise CompareError(f"cannot read {path}: {'it is a folder' if path.is_dir() else 'no such file'}", FILE_ERROR)
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # premultiplied below, in float
    buf = oiio.ImageBuf(str(path), 0, 0, config)
    if not buf.read(0, 0, True, oiio.FLOAT) or buf.has_error:
        reason = " ".join((buf.geterror() or oiio.geterror() or "not an image").split())
        raise CompareError(f"cannot read {path}: {reason}", FILE_ERROR)
    if buf.deep:
        raise CompareError(f"cannot read {path}: deep images are not compared", FILE_ERROR)
    spec = buf.spec()
    if spec.alpha_channel >= 0 and spec.get_int_attribute("oiio:UnassociatedAlpha", 0):
        buf = oiio.ImageBufAlgo.premult(buf)
    return buf


def _names(buf) -> list[str]:
    return list(buf.spec().channelnames)


def _select(buf, names: list[str]):
    import OpenImageIO as oiio

    if _names(buf) == names:
        return buf
    out = oiio.ImageBufAlgo.channels(buf, tuple(names))
    if out.has_error:
        raise GvError(f"cannot select channels {names}: {out.geterror()}")
    return out


def check_comparable(a, b, a_path: str, b_path: str, channels: list[str] | None) -> list[str]:
    """The channel names to compare; a CompareError (3) in one line where sizes or channel sets differ."""
    sa, sb = a.spec(), b.spec()
    if (sa.width, sa.height, sa.depth) != (sb.width, sb.height, sb.depth):
        raise CompareError(
            f"different sizes: {a_path} is {sa.width}x{sa.height}, {b_path} is {sb.width}x{sb.height}", DIFFERENT_SIZE
        )
    if (sa.x, sa.y) != (sb.x, sb.y):
        raise CompareError(
            f"different data windows: {a_path} starts at {sa.x},{sa.y}, {b_path} at {sb.x},{sb.y}", DIFFERENT_SIZE
        )
    na, nb = _names(a), _names(b)
    if channels:
        for path, names in ((a_path, na), (b_path, nb)):
            missing = [c for c in channels if c not in names]
            if missing:
                raise CompareError(
                    f"{path} has no channel {','.join(missing)} (it has {','.join(names)})", DIFFERENT_SIZE
                )
        return list(channels)
    if sorted(na) != sorted(nb):
        raise CompareError(
            f"different channel sets: {a_path} has {','.join(na)}, {b_path} has {','.join(nb)}", DIFFERENT_SIZE
        )
    return na


def figures(a, b, fail: float, warn: float) -> Figures:
    """``ImageBufAlgo.compare`` of two buffers of the same channels."""
    import OpenImageIO as oiio

    cr = oiio.ImageBufAlgo.compare(a, b, fail, warn)  # its `error` flag means "some pixel failed"
    names = _names(a)
    return Figures(
        channels=names,
        mean_error=float(cr.meanerror),
        rms_error=float(cr.rms_error),
        psnr=float(cr.PSNR),
        max_error=float(cr.maxerror),
        max_pixel=(int(cr.maxx), int(cr.maxy)),
        max_channel=names[cr.maxc] if 0 <= cr.maxc < len(names) else "",
        warned=int(cr.nwarn),
        failed=int(cr.nfail),
    )


def depth_figures(a, b, fail: float, warn: float) -> Figures:
    """Figures of depth channels over the pixels hit in both images; a pixel hit in one and
    missed in the other fails (and warns) besides. ImageBufAlgo.compare does not count
    infinite differences, so the misses are set to 0 in both and counted here."""
    import OpenImageIO as oiio

    za, zb = (np.asarray(x.get_pixels(oiio.FLOAT), dtype=np.float32) for x in (a, b))
    missed = np.isinf(za) | np.isinf(zb)
    hit_miss = np.any(np.isinf(za) != np.isinf(zb), axis=-1)
    za, zb = np.where(missed, 0.0, za).astype(np.float32), np.where(missed, 0.0, zb).astype(np.float32)
    f = figures(_from_array(za, a), _from_array(zb, b), fail, warn)
    err = np.abs(za - zb).max(axis=-1)
    f.failed += int(np.count_nonzero(hit_miss & ~(err > fail)))
    f.warned += int(np.count_nonzero(hit_miss & ~(err > warn)))
    f.hit_miss = int(np.count_nonzero(hit_miss))
    return f


def _from_array(pixels: np.ndarray, like):
    import OpenImageIO as oiio

    out = oiio.ImageBuf(np.ascontiguousarray(pixels))
    out.specmod().channelnames = like.spec().channelnames
    return out


def judge(group: Group, pixels: int, t: Thresholds, *, hard: bool) -> int:
    """idiff's rule: pass within allow_failures; fail over fail_percent or hard_fail; else warn
    over warn_percent or hard_warn."""
    f = group.figures
    hard_fail, hard_warn = (t.hard_fail, t.hard_warn) if hard else (math.inf, math.inf)
    if f.failed <= t.allow_failures:
        return PASS
    if f.failed > t.fail_percent / 100.0 * pixels or f.max_error > hard_fail:
        return FAILURE
    if f.warned > t.warn_percent / 100.0 * pixels or f.max_error > hard_warn:
        return WARNING
    return PASS


def _group(kind: str, a, b, names: list[str], fail: float, warn: float):
    measure = depth_figures if kind == "depth" else figures
    sa, sb = _select(a, names), _select(b, names)
    per = [measure(_select(sa, [n]), _select(sb, [n]), fail, warn) for n in names] if len(names) > 1 else []
    return Group(kind, fail, warn, measure(sa, sb, fail, warn), per)


def compare_buffers(a, b, a_path: str, b_path: str, t: Thresholds, channels: list[str] | None = None) -> Comparison:
    """Compare two ``ImageBuf`` (as :func:`read` gives them)."""
    names = check_comparable(a, b, a_path, b_path, channels)
    colour = [n for n in names if not is_depth(n)]
    depth = [n for n in names if is_depth(n)]
    spec = a.spec()
    result = Comparison(a_path, b_path, spec.width, spec.height, [], t)
    if colour:
        result.groups.append(_group("colour", a, b, colour, t.fail, t.warn))
    if depth:
        dfail = t.fail if t.depth_fail is None else t.depth_fail
        dwarn = (t.warn if t.depth_fail is None else dfail) if t.depth_warn is None else t.depth_warn
        result.groups.append(_group("depth", a, b, depth, dfail, dwarn))
    for g in result.groups:
        g.status = judge(g, result.pixels, t, hard=g.kind == "colour")
    result.status = max((g.status for g in result.groups), default=PASS)
    return result


def compare_files(
    a: str | os.PathLike[str], b: str | os.PathLike[str], thresholds: Thresholds | None = None, channels=None
) -> Comparison:
    """Compare image ``a`` with reference ``b`` (any format OpenImageIO reads)."""
    return compare_buffers(read(a), read(b), str(a), str(b), thresholds or Thresholds(), channels)


def difference(a, b, names: list[str], scale: float | None = None) -> tuple[object, float]:
    """(|A − B| of ``names`` scaled for viewing, opaque, as an ImageBuf; the scale used). The
    default scale maps the largest difference to 1; an equal pair gives black."""
    import OpenImageIO as oiio

    colour = [n for n in names if not is_depth(n) and n.lower() not in ("a", "alpha")] or names
    diff = oiio.ImageBufAlgo.absdiff(_select(a, colour), _select(b, colour))
    if scale is None:
        peak = max(oiio.ImageBufAlgo.computePixelStats(diff).max, default=0.0)
        scale = 1.0 / peak if peak > 0 else 1.0
    diff = oiio.ImageBufAlgo.mul(diff, float(scale))
    if diff.nchannels == 1:
        diff = oiio.ImageBufAlgo.channels(diff, (0, 0, 0), ("R", "G", "B"))
    elif diff.nchannels == 2:
        diff = oiio.ImageBufAlgo.channels(diff, (0, 1, 0.0), ("R", "G", "B"))
    else:
        diff = oiio.ImageBufAlgo.channels(diff, (0, 1, 2), ("R", "G", "B"))
    alpha = oiio.ImageBufAlgo.fill(
        (1.0,), roi=oiio.ROI(diff.roi.xbegin, diff.roi.xend, diff.roi.ybegin, diff.roi.yend, 0, 1, 0, 1)
    )
    out = oiio.ImageBufAlgo.channel_append(diff, alpha)
    out.specmod().channelnames = ("R", "G", "B", "A")
    out.specmod().alpha_channel = 3
    return out, float(scale)


def write_buffer(buf, path: str | os.PathLike[str], what: str):
    """Write an ImageBuf atomically (gv/atomic.py); EXR in float, other formats in 8 bits."""
    import OpenImageIO as oiio

    path = check_output_path(path, what)
    with atomic_output(path) as tmp:
        fmt = oiio.FLOAT if path.suffix.lower() == ".exr" else oiio.UINT8
        if not buf.write(str(tmp), fmt):
            raise GvError(f"cannot write {path}: {' '.join(buf.geterror().split())}".replace(str(tmp), str(path)))
    return path


def write_difference(
    a: str | os.PathLike[str], b: str | os.PathLike[str], out: str | os.PathLike[str], scale: float | None = None
) -> float:
    """Write the viewing difference of two files to ``out``; returns the scale used."""
    ba, bb = read(a), read(b)
    names = check_comparable(ba, bb, str(a), str(b), None)
    diff, used = difference(ba, bb, names, scale)
    write_buffer(diff, out, f"--diff {out}")
    return used


# -- the command line ------------------------------------------------------------------------

EPILOG = (
    "exit codes (idiff's): 0 pass, 1 warning, 2 failure, 3 different sizes or channel sets, "
    "4 a file cannot be read (a usage error also exits 2)"
)


def _threshold(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be 0 or more")
    return value


def add_compare_parser(sub, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "compare",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="compare an image with a reference: idiff's thresholds and exit codes, PSNR, depth, alpha",
        description=__doc__.split("From Python::")[0],
        epilog=EPILOG,
    )
    p.add_argument("a", help="the image (EXR, PNG, any format OpenImageIO reads)")
    p.add_argument("b", help="the reference")
    d = Thresholds()
    p.add_argument("--fail", type=_threshold, default=d.fail, help="a pixel fails over this difference")
    p.add_argument("--failpercent", type=_threshold, default=d.fail_percent, help="percent of pixels allowed to fail")
    p.add_argument("--hardfail", type=_threshold, default=d.hard_fail, help="fail if any difference exceeds this")
    p.add_argument("--warn", type=_threshold, default=d.warn, help="a pixel warns over this difference")
    p.add_argument("--warnpercent", type=_threshold, default=d.warn_percent, help="percent allowed to warn")
    p.add_argument("--hardwarn", type=_threshold, default=d.hard_warn, help="warn if any difference exceeds this")
    p.add_argument("--allowfailures", type=int, default=d.allow_failures, help="pass if at most N pixels fail")
    p.add_argument(
        "--depth-fail", type=_threshold, default=None, help="depth channels' fail threshold (default --fail)"
    )
    p.add_argument("--depth-warn", type=_threshold, default=None, help="depth channels' warn (default --depth-fail)")
    p.add_argument("--channels", default=None, help="compare only these channels, e.g. R,G,B (default: all)")
    p.add_argument("--diff", default=None, metavar="D.exr", help="write |A-B| of the colour, scaled for viewing")
    p.add_argument("--diff-scale", type=_threshold, default=None, help="scale of --diff (default: max difference → 1)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of the report")
    p.add_argument("--html", default=None, metavar="DIR", help="write DIR/index.html: the images, a wipe, the figures")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    t = Thresholds(
        fail=args.fail,
        fail_percent=args.failpercent,
        hard_fail=args.hardfail,
        warn=args.warn,
        warn_percent=args.warnpercent,
        hard_warn=args.hardwarn,
        allow_failures=args.allowfailures,
        depth_fail=args.depth_fail,
        depth_warn=args.depth_warn,
    )
    channels = [c.strip() for c in args.channels.split(",") if c.strip()] if args.channels else None
    if args.diff is not None:  # before the comparison: a bad path must not cost one
        check_output_path(args.diff, f"--diff {args.diff}")
    a, b = read(args.a), read(args.b)
    result = compare_buffers(a, b, args.a, args.b, t, channels)
    if args.diff is not None:
        diff, used = difference(a, b, [n for g in result.groups for n in g.figures.channels], args.diff_scale)
        write_buffer(diff, args.diff, f"--diff {args.diff}")
        result.notes.append(f"difference ×{used:.6g} written to {args.diff}")
    if args.html is not None:
        from gv.pipelines.compare_report import write_report

        page = write_report(args.html, [(Path(args.a).name, args.a, args.b, result)])
        result.notes.append(f"report written to {page}")
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    elif not args.quiet:
        print(result.summary())
    return result.status
