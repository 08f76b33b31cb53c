"""``gv-render tradeoff CONFIG.toml``: measure the speed/accuracy trade (pipelines/tradeoff.py).

Writes into ``--out`` (default: next to the config): ``tradeoff.csv`` (one row per measured
configuration and view), ``tradeoff.json`` (the rows, the references' own convergence, the
bakes, the grid's configurations with the Pareto front, the presets and the goals) and
``tradeoff.png`` (error against frame time, Pareto front and presets marked). The three are
replaced together, once all are written: a failed run leaves earlier ones as they were.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
from pathlib import Path

from gv.atomic import atomic_output, check_output_path
from gv.errors import EXIT_OK, GvError
from gv.runtime.settings import RenderSettings

OUTPUTS = ("tradeoff.json", "tradeoff.csv", "tradeoff.png")


def add_tradeoff_parser(sub, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser("tradeoff", parents=[parent], help="sweep the speed/accuracy knobs against a reference")
    p.add_argument("config", help="sweep configuration (TOML: [sweep] and [scenes.NAME] tables)")
    p.add_argument("--out", default=None, help="output folder (default: the config's folder)")
    p.set_defaults(func=run_tradeoff)


def run_tradeoff(args: argparse.Namespace) -> int:
    from gv.cl.device import get_context
    from gv.pipelines.sweep_config import load_config
    from gv.pipelines.tradeoff import Sweep

    cfg, scenes = load_config(args.config)
    out = Path(args.out) if args.out else Path(args.config).resolve().parent
    check_output_folder(out)
    log = None if args.quiet else (lambda text: print(text, file=sys.stderr))
    with tempfile.TemporaryDirectory(prefix="gv-tradeoff-") as tmp:
        result = Sweep(cfg, scenes, Path(tmp), ctx=get_context(args.device), log=log).run()
    result["device"] = get_context(args.device).info.label
    write_outputs(result, out)
    if not args.quiet:
        print(preset_table(result))
    return EXIT_OK


def check_output_folder(out: Path) -> None:
    """Refuse, before the sweep, an output folder that cannot be made or an output in the way."""
    for name in OUTPUTS:
        check_output_path(out / name, f"--out {out}", make_folders=True)


def write_outputs(result: dict, out: Path) -> None:
    """The three files, replaced together once all are written: if one fails, none is replaced."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GvError(f"cannot write into {out}: {exc.strerror or exc}") from None
    json_path, csv_path, png_path = (out / name for name in OUTPUTS)
    with atomic_output(json_path) as json_tmp, atomic_output(csv_path) as csv_tmp, atomic_output(png_path) as png_tmp:
        json_tmp.write_text(json.dumps(result, indent=1, default=_json_value) + "\n", encoding="utf-8")
        rows = result["rows"]
        names = list(dict.fromkeys(k for r in rows for k in r))
        with open(csv_tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=names)
            w.writeheader()
            w.writerows(rows)
        plot(result, png_tmp)


def _json_value(v):
    return float(v) if hasattr(v, "__float__") else str(v)


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from gv.pipelines.sweep_config import knob_values
    from gv.pipelines.tradeoff import pareto_front

    scenes = list(dict.fromkeys(r["scene"] for r in result["rows"]))
    fig, axes = plt.subplots(1, len(scenes), figsize=(6 * len(scenes), 4.5), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        groups: dict[tuple, list[dict]] = {}
        for r in result["rows"]:
            if r["group"] == "grid" and r["scene"] == scene:
                groups.setdefault(knob_values(r), []).append(r)
        pts = [(1e3 * sum(r["seconds"] for r in g), max(r["rmse"] for r in g)) for g in groups.values()]
        ax.scatter(*zip(*pts, strict=True), s=14, c="0.6", label="grid (worst view)")
        if all("pixel_rmse" in r for g in groups.values() for r in g):
            mean_pts = [(1e3 * sum(r["seconds"] for r in g), max(r["pixel_rmse"] for r in g)) for g in groups.values()]
            ax.scatter(*zip(*mean_pts, strict=True), s=14, marker="x", c="tab:blue", label="against the pixels' means")
        front = sorted(pareto_front(pts), key=lambda i: pts[i][0])
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "r.-", label="Pareto front")
        for name, p in result["presets"].items():
            g = groups.get(knob_values(p["settings"]))
            if g:
                x, y = 1e3 * sum(r["seconds"] for r in g), max(r["rmse"] for r in g)
                ax.scatter([x], [y], s=60, marker="*", zorder=3)
                ax.annotate(name, (x, y), textcoords="offset points", xytext=(5, 5))
        ax.set(xscale="log", yscale="log", xlabel="frame time, sum over views (ms)", ylabel="RMSE vs reference")
        ax.xaxis.set_minor_formatter(NullFormatter())
        for db in (30.0, 45.0):
            ax.axhline(10 ** (-db / 20), ls=":", c="k", lw=0.8)
            ax.text(0.01, 10 ** (-db / 20), f"{db:.0f} dB", transform=ax.get_yaxis_transform(), va="bottom", fontsize=8)
        ax.set_title(
            f"{scene} on {result.get('device', '')}\npresets: chosen on the worst view of all scenes", fontsize=9
        )
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _subsample(settings: dict) -> str:
    """'1' (every pixel traced), or stride/tolerance/depth tolerance."""
    n = settings.get("subsample", 1)
    if n == 1:
        return "1"
    depth = settings.get("subsample_depth_tolerance", RenderSettings.subsample_depth_tolerance)  # older JSON
    passes = settings.get("subsample_passes", RenderSettings.subsample_passes)
    return f"{n}/{settings['subsample_tolerance']:g}/{depth:g}" + ("" if passes == "auto" else f"/{passes}")


def preset_table(result: dict) -> str:
    """The presets (time, worst PSNR against the centre ray, the lower end of its 95 % interval
    with sampled references and, where measured, against the pixels' means) and the goals per
    scene."""
    presets = result["presets"].values()
    pixel = all("worst_pixel_psnr" in p for p in presets)
    sampled = all("worst_psnr_low" in p for p in presets)
    head = f"{'preset':<9} {'step':>6} {'lod':>6} {'cutoff':>7} {'levels':>7} {'sub':>13} {'split':>5} {'filter':>6}"
    head += f" {'ms':>9}"
    head += f" {'worst dB':>9}" + (f" {'low dB':>7}" if sampled else "")
    lines = [head + (f" {'pixel-mean dB':>13}" if pixel else "")]
    for name, p in result["presets"].items():
        s = p["settings"]
        lines.append(
            f"{name:<9} {s['step_factor']:6.3g} {s['lod_bias']:6.3g} {s['opacity_cutoff']:7.4g} "
            f"{s['level_filter']:>7} {_subsample(s):>13} {s.get('ray_segments', 1) or 'auto':>5} {s['filter']:>6} "
            f"{1e3 * p['seconds']:9.2f} {p['worst_psnr']:9.2f}"
            + (f" {p['worst_psnr_low']:7.2f}" if sampled else "")
            + (f" {p['worst_pixel_psnr']:13.2f}" if pixel else "")
        )
    lines.append("")
    for scene, g in result["goals"].items():
        sp = g["speedup_fast_vs_accurate"]
        acc, fast = g["accurate"]["worst_psnr"], g["fast"]["worst_psnr"]
        lines.append(
            f"{scene}: accurate {acc:.2f} dB ({'met' if g['accurate_45db'] else 'NOT met'} 45 dB), fast "
            f"{fast:.2f} dB ({'met' if g['fast_30db'] else 'NOT met'} 30 dB), {sp:.2f}x quicker "
            f"({'met' if g['fast_5x'] else 'NOT met'} 5x; {g['steps_fast_vs_accurate']:.2f}x fewer march steps)"
            + ("" if math.isfinite(sp) else " (no timing)")
        )
    refs = [r for r in result.get("references", []) if "centre_vs_pixel_psnr" in r]
    if refs:
        w = min(refs, key=lambda r: r["centre_vs_pixel_psnr"])
        k = w["pixel_samples"]
        lines.append(
            f"the centre ray's reference is {w['centre_vs_pixel_psnr']:.2f} dB from the mean of {k}x{k} rays "
            f"a pixel at worst ({w['scene']} view {w['view']})"
        )
    return "\n".join(lines)
