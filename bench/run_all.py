"""Run every benchmark of the project on one device and print one table last.

    python bench/run_all.py [--device pocl|nvidia|P:D] [--quick] [--json OUT.json] [--only NAME ...]
                            [--skip NAME ...] [--limit SECONDS] [--budget SECONDS] [--extra NAME=ARGS ...]

Each benchmark is a script ``bench/bench_NAME.py`` taking ``--device`` and ``--json PATH``
(and ``--quick`` for a reduced size); it prints its own detailed table and writes its rows
as JSON. This runner collects them into one machine-readable file and a summary table:
name, size, time, throughput, device. ``--limit`` stops a benchmark that runs longer (it is
listed as failed) so that the table of the others is still printed; ``--budget`` bounds the
whole run the same way (each benchmark gets what is left of it, and those left without a
minute are skipped), and the JSON is rewritten after each benchmark, for a device call whose
time ends before the suite's. ``--extra`` passes more
arguments to one benchmark, e.g. ``--extra "presets=--sizes 64x64,1920x1080" "tradeoff=--quick"``
(a device call too short for the whole sweep).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
MIN_SHARE_S = 60.0  # under --budget, a benchmark left less than this is skipped, not started

# (script, extra arguments for --quick); the order is the order of the table
SUITE = [
    ("noise", ["--size", "64", "--repeat", "1"]),
    ("bake", ["--resolution", "128"]),
    ("render", ["--quick"]),
    ("instancing", ["--quick"]),
    ("upload", ["--quick"]),
    ("io_slots", ["--quick"]),
    ("tradeoff", ["--quick"]),
    ("presets", ["--quick", "--frames", "2"]),
    ("subsample", ["--quick"]),
]


def summarize(name: str, doc: dict) -> list[tuple[str, str, str, str]]:
    """(name, size, time, throughput) lines for the final table from a bench's JSON."""
    lines = []
    for row in doc.get("rows", []):
        label = name + ": " + " ".join(str(row[k]) for k in ("case", "mode", "scene", "setting") if k in row)
        size = str(row.get("size", doc.get("size", "")))
        seconds = row.get("seconds", row.get("time_s", row.get("frame_s")))
        time_text = f"{seconds * 1e3:.3f} ms" if isinstance(seconds, (int, float)) else ""
        if "evals_per_s" in row:
            thr = f"{row['evals_per_s'] / 1e6:.1f} Meval/s"
        elif "throughput" in row:
            thr = f"{row['throughput']:.3g} {row.get('unit', '')}"
        elif "fps" in row:
            thr = f"{row['fps']:.1f} fps"
        else:
            thr = ""
        lines.append((label.strip(), size, time_text, thr))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--quick", action="store_true", help="reduced sizes (a smoke run)")
    ap.add_argument("--json", default=None, help="write every benchmark's rows here")
    ap.add_argument("--only", nargs="*", default=None, help="run only these benchmarks, in this order")
    ap.add_argument("--skip", nargs="*", default=[], help="leave these benchmarks out")
    ap.add_argument("--limit", type=float, default=None, help="seconds a benchmark may run (default: no limit)")
    ap.add_argument("--budget", type=float, default=None, help="seconds the whole run may take (default: no limit)")
    ap.add_argument("--extra", nargs="*", default=[], metavar="NAME=ARGS", help="more arguments for one benchmark")
    args = ap.parse_args(argv)
    extra: dict[str, list[str]] = {}
    for item in args.extra:
        name, sep, more = item.partition("=")
        if not sep:
            ap.error(f"--extra {item!r}: expected NAME=ARGS")
        extra.setdefault(name, []).extend(more.split())
    unknown = sorted(set(args.only or []).union(args.skip, extra) - {name for name, _ in SUITE})
    if unknown:
        ap.error(f"no benchmark named {', '.join(unknown)} (the suite: {', '.join(name for name, _ in SUITE)})")
    results, table, failed = {}, [], []
    device_label = args.device or "default (PoCL)"
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        # --only's order, most wanted first, for a device call that may end before the last
        quick_args_of = dict(SUITE)
        for name in args.only if args.only is not None else quick_args_of:
            quick_args = quick_args_of[name]
            script = HERE / f"bench_{name}.py"
            if name in args.skip:
                continue
            if not script.exists():
                print(f"== {name}: no bench/bench_{name}.py", file=sys.stderr)
                failed.append(name)
                continue
            out = Path(tmp) / f"{name}.json"
            cmd = [sys.executable, str(script), "--json", str(out)]
            if args.device:
                cmd += ["--device", args.device]
            if args.quick:
                cmd += quick_args
            cmd += extra.get(name, [])
            limit = args.limit
            if args.budget is not None:
                left = args.budget - (time.perf_counter() - start)
                if left < MIN_SHARE_S:
                    print(f"== {name}: skipped, {max(left, 0):.0f} s of the budget left", file=sys.stderr)
                    failed.append(name)
                    continue
                limit = left if limit is None else min(limit, left)
            print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
            t0 = time.perf_counter()
            try:
                returncode = subprocess.run(cmd, timeout=limit).returncode
            except subprocess.TimeoutExpired:
                print(f"== {name}: stopped after {limit:g} s", file=sys.stderr)
                failed.append(name)
                continue
            if returncode != 0 or not out.exists():
                print(f"== {name}: failed (exit {returncode})", file=sys.stderr)
                failed.append(name)
                continue
            doc = json.loads(out.read_text())
            doc["wall_s"] = time.perf_counter() - t0
            device_label = doc.get("device", device_label)
            results[name] = doc
            table += summarize(name, doc)
            if args.json:
                Path(args.json).write_text(json.dumps(results, indent=1, sort_keys=True))
    print(f"\nbenchmarks on {device_label}")
    print(f"{'name':<52}{'size':>12}{'time':>14}{'throughput':>20}")
    for name, size, t, thr in table:
        print(f"{name[:52]:<52}{size:>12}{t:>14}{thr:>20}")
    if failed:
        print(f"failed or missing: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
