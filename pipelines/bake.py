"""Baking from the pipeline layer: one call from parameters to a ``.gvo`` file."""

from __future__ import annotations

import os
from pathlib import Path

from gv.cl.device import GvContext, get_context


def bake_hypertexture(
    path: str | os.PathLike[str],
    params=None,
    *,
    depth: int | None = None,
    device: str | GvContext | None = None,
):
    """Bake a hypertexture to ``path``; returns the bake summary.

    ``params``: a ``HypertextureParams``, a dict with the same schema as the TOML files of
    ``gv-bake hypertexture --config`` (e.g. ``{"shape": {"kind": "torus"}}``), the path of
    such a TOML file, or None for the defaults (a fiery torus). ``depth`` overrides
    ``max_depth``. The output folder is created if needed; the file is written atomically.
    """
    from gv.params import from_dict, load_toml
    from gv.tools.hypertexture import HypertextureParams, bake

    if params is None:
        params = HypertextureParams()
    elif isinstance(params, dict):
        params = from_dict(HypertextureParams, params)
    elif isinstance(params, (str, os.PathLike)):
        params = load_toml(HypertextureParams, params)
    ctx = device if isinstance(device, GvContext) else get_context(device)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return bake(ctx, params, path, depth=depth)
