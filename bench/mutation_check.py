"""Mutation check: do the tests catch the bugs they are named for?

    python bench/mutation_check.py [--only NAME,...] [--list] [--keep DIR]

Each mutation below is a small, plausible bug (a reversed order, a swapped pair, an index off
by one, a check dropped) planted in a fresh copy of the tracked files, one at a time; the
tests that guard that code then run on the copy, and a mutation counts as caught when they
fail. The unmutated copy is run first on the union of those tests: a mutation is only
meaningful against a suite that passes. A table of caught / not caught is printed last;
the exit code is 1 when any mutation is not caught. Not part of `make test` (it runs the
listed tests once per mutation: minutes on 2 cores).

A mutation whose text no longer occurs exactly once in its file is reported as "stale": the
code moved, and the list must follow it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_FOLDERS = ("tools", "runtime", "kernels", "pipelines")  # gv's sub-packages (pyproject's package-dir)


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    why: str


MUTATIONS = [
    Mutation(
        "lru_reversed",
        "runtime/replacement.py",
        "key = np.where(free, -1, last)[candidates]",
        "key = np.where(free, -1, -last)[candidates]",
        ("tests/test_render_cache.py", "tests/test_out_of_core.py"),
        "evicts the most recently used slot instead of the least (free slots still first)",
    ),
    Mutation(
        "evicts_in_use",
        "runtime/replacement.py",
        "np.flatnonzero(free | ((last < frame) & leaf))",
        "np.flatnonzero(free | ((last <= frame) & leaf))",
        ("tests/test_render_cache.py", "tests/test_out_of_core.py"),
        "may evict a brick the current frame sampled",
    ),
    Mutation(
        "fallbacks_evicted",
        "runtime/replacement.py",
        "leaf = self.resident_children[owner] == 0",
        "leaf = self.resident_children[owner] >= 0",
        ("tests/test_out_of_core.py",),
        "a coarse brick that finer ones fall back to may be evicted before them",
    ),
    Mutation(
        "served_fine_first",
        "runtime/replacement.py",
        "nodes[np.lexsort((nodes, -counts, self.level[nodes]))]",
        "nodes[np.lexsort((nodes, -counts, -self.level[nodes]))]",
        ("tests/test_out_of_core.py",),
        "requests served fine to coarse",
    ),
    Mutation(
        "blend_swapped",
        "kernels/render_march.h",
        "sm.d = GV_LERP(sa.d, sb.d, frac);",
        "sm.d = GV_LERP(sb.d, sa.d, frac);",
        ("tests/test_level_blend.py", "tests/test_render_reference.py"),
        "the quadrilinear blend weights the coarser level where it should weight the finer",
    ),
    Mutation(
        "sw_border_clamp",
        "kernels/render_sample.h",
        "gv_clamp3i(convert_int3(q), 0, GV_SIDE - 2)",
        "gv_clamp3i(convert_int3(q), 0, GV_SIDE - 3)",
        ("tests/test_brick_seams.py",),
        "the software filter's voxel index clamped one short of the border",
    ),
    Mutation(
        "hw_half_voxel",
        "kernels/render_sample.h",
        "* (float)GV_RES + 1.0f;",
        "* (float)GV_RES + 0.5f;",
        ("tests/test_brick_seams.py", "tests/test_render_reference.py"),
        "hardware image coordinates off by half a voxel",
    ),
    Mutation(
        "no_step_correction",
        "kernels/render_march.h",
        "float trans = sigma > 0.0f ? exp(-sigma * ds) : 1.0f;",
        "float trans = sigma > 0.0f ? 1.0f - fmin(sigma * ds, 1.0f) : 1.0f;",
        ("tests/test_render_known.py",),
        "opacity not corrected for the step (alpha = sigma ds, the first-order term)",
    ),
    Mutation(
        "gl_depth_planes",
        "runtime/depth.py",
        "z = 1.0 - near * (far - d) / (d * (far - near))",
        "z = 1.0 - near * (far - d) / (d * (far + near))",
        ("tests/test_depth.py", "tests/test_depth_known.py"),
        "a sign in the OpenGL window-depth formula",
    ),
    Mutation(
        "gl_depth_near_far",
        "runtime/depth.py",
        "d = far * near / (near + (1.0 - z) * (far - near))",
        "d = far * near / (far + (1.0 - z) * (near - far))",
        ("tests/test_depth.py", "tests/test_depth_known.py"),
        "near and far swapped when an OpenGL depth buffer is read",
    ),
    Mutation(
        "noise_tail_bound",
        "tools/noise.py",
        "out[:n] = suffix + n * 2.0**-18 * (1.0 + total)",
        "out[:n] = 0.5 * suffix + n * 2.0**-18 * (1.0 + total)",
        ("tests/test_noise.py",),
        "the remainder bound D of the fractal sum halved (early termination no longer proven)",
    ),
    Mutation(
        "check_above_dropped",
        "kernels/noise.h",
        "all(isless(bmax, lo) | isgreater(bmin, hi))",
        "all(isless(bmax, lo))",
        ("tests/test_noise.py",),
        "early termination's check 1 loses its 'above every interval' half",
    ),
    Mutation(
        "timer_units",
        "gv/cl/timing.py",
        "(event.profile.end - event.profile.start) * 1e-9",
        "(event.profile.end - event.profile.start) * 1e-3",
        ("tests/test_io_timing.py", "tests/test_tradeoff.py"),
        "kernel timings reported in the wrong unit",
    ),
    Mutation(
        "brick_crc_unchecked",
        "gv/format/reader.py",
        'if _crc(stored) != int(rec["crc"]):',
        'if False and _crc(stored) != int(rec["crc"]):',
        ("tests/test_brick_checksum.py", "tests/test_format_corruption.py"),
        "a brick's checksum is read but not compared",
    ),
]


def copy_tree(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in files.decode().split("\0"):
        if name and (ROOT / name).is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, target)
    # the installed layout, by links into the copy (so that a mutation anywhere is seen):
    # gv's sub-packages are the top-level folders
    package = dest / ".pkg" / "gv"
    package.mkdir(parents=True)
    for entry in (dest / "gv").iterdir():
        (package / entry.name).symlink_to(entry)
    for folder in PACKAGE_FOLDERS:
        (package / folder).symlink_to(dest / folder)


def run_tests(tree: Path, tests: tuple[str, ...], log: Path) -> tuple[bool, float]:
    """(passed, seconds) of ``tests`` on the copy at ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree / ".pkg"), PYTHONSAFEPATH="1")
    present = [t for t in tests if (tree / t).is_file()]
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *present]
    with log.open("w") as out:
        rc = subprocess.run(cmd, cwd=tree, env=env, stdout=out, stderr=subprocess.STDOUT).returncode
    return rc == 0, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated mutation names")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--keep", default=None, help="keep the copies and logs in this folder")
    args = ap.parse_args(argv)
    chosen = MUTATIONS
    if args.only:
        names = set(args.only.split(","))
        unknown = names - {m.name for m in MUTATIONS}
        if unknown:
            ap.error(f"unknown mutations: {', '.join(sorted(unknown))}")
        chosen = [m for m in MUTATIONS if m.name in names]
    if args.list:
        for m in chosen:
            print(f"{m.name:22} {m.file:26} {m.why}")
        return 0
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="gv-mutation-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        base = work / "unmutated"
        copy_tree(base)
        union = tuple(sorted({t for m in chosen for t in m.tests}))
        ok, seconds = run_tests(base, union, work / "unmutated.log")
        print(f"unmutated: {'pass' if ok else 'FAIL'} in {seconds:.0f} s ({len(union)} test files)", flush=True)
        if not ok:
            print(f"the suite fails without a mutation: see {work / 'unmutated.log'}")
            return 2
        for m in chosen:
            tree = work / m.name
            copy_tree(tree)
            path = tree / m.file
            text = path.read_text(encoding="utf-8")
            if text.count(m.old) != 1:
                rows.append((m, "stale", 0.0))
                print(f"{m.name}: stale ({text.count(m.old)} matches in {m.file})", flush=True)
                continue
            path.write_text(text.replace(m.old, m.new), encoding="utf-8")
            ok, seconds = run_tests(tree, m.tests, work / f"{m.name}.log")
            rows.append((m, "not caught" if ok else "caught", seconds))
            print(f"{m.name}: {rows[-1][1]} in {seconds:.0f} s", flush=True)
            if not args.keep:
                shutil.rmtree(tree)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    print()
    print("| mutation | file | planted bug | result | tests run | s |")
    print("|---|---|---|---|---|---|")
    for m, result, seconds in rows:
        tests = ", ".join(Path(t).name for t in m.tests)
        print(f"| {m.name} | {m.file} | {m.why} | {result} | {tests} | {seconds:.0f} |")
    return 0 if all(result == "caught" for _, result, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
