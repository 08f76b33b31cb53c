"""What a hypertexture bake skipped, against a dense bake of the same depth.

A dense bake computes every node of every level down to the depth as a brick, (B + 2)^3
voxels with the border ((B + 4)^3 with normals, whose gradients take one voxel more), each
with all N octaves. The sparse bake (tools/hypertexture.py) avoids that work in three ways,
and the report counts each, in octave evaluations:

- nodes: voxels of nodes never computed, because an ancestor or the node itself was proven
  empty or terminal (so were their octaves);
- nyquist: octaves a level cannot represent (tools/hypertexture.octave_weights), in the
  bricks that were computed;
- early_termination: octaves the interval checks stopped (tools/noise.py) in those bricks.

evaluated + nodes + nyquist + early_termination = the dense bake's octaves, exactly. Only the
bake's own counts are read: the dense bake is counted, never run.
"""

from __future__ import annotations

from gv.tools.hypertexture import BakeSummary, HypertextureParams


def dense_voxels(brick: int, depth: int, pad: int = 0) -> list[int]:
    """Voxels per level of a dense bake: 8^level bricks of (brick + 2 + 2 pad)^3 voxels."""
    return [8**level * (brick + 2 + 2 * pad) ** 3 for level in range(depth + 1)]


def bake_report(summary: BakeSummary, params: HypertextureParams) -> dict:
    n = params.noise.octaves
    dense = dense_voxels(params.brick, summary.depth, pad=1 if params.normals else 0)  # as bake() pads
    levels = []
    for level, (s, d) in enumerate(zip(summary.levels, dense, strict=True)):
        levels.append(
            {
                "level": level,
                "dense_voxels": d,
                "voxels": s.voxels,
                "skipped_voxels": d - s.voxels,
                "dense_octaves": d * n,
                "evaluated": s.octaves,
                "skipped_nodes": (d - s.voxels) * n,
                "skipped_nyquist": s.voxels * n - s.plain_octaves,
                "skipped_early_termination": s.plain_octaves - s.octaves,
            }
        )
    total = {k: sum(lv[k] for lv in levels) for k in levels[0] if k != "level"}
    dense_octaves = total["dense_octaves"]
    total["fractions_of_dense_octaves"] = {
        k: (total[k] / dense_octaves if dense_octaves else 0.0)
        for k in ("evaluated", "skipped_nodes", "skipped_nyquist", "skipped_early_termination")
    }
    total["fraction_of_dense_voxels"] = total["voxels"] / total["dense_voxels"]
    return {"depth": summary.depth, "brick": params.brick, "octaves": n, "levels": levels, "total": total}


def report_lines(report: dict) -> list[str]:
    t, f = report["total"], report["total"]["fractions_of_dense_octaves"]
    dense = f"in a dense bake of depth {report['depth']}"
    return [
        f"voxels: {t['voxels']:,} computed of {t['dense_voxels']:,} {dense} "
        f"({100 * t['fraction_of_dense_voxels']:.2f}%), {t['skipped_voxels']:,} skipped in empty/terminal nodes",
        f"octaves: {t['evaluated']:,} evaluated of {t['dense_octaves']:,} {dense} ({100 * f['evaluated']:.3f}%); "
        f"skipped: empty/terminal nodes {100 * f['skipped_nodes']:.2f}%, Nyquist {100 * f['skipped_nyquist']:.2f}%, "
        f"early termination {100 * f['skipped_early_termination']:.2f}%",
    ]
