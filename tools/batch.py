"""Batch baking from a manifest, for asset pipelines.

A manifest (TOML) lists assets; each asset is one ``gv-bake`` command (``kind``: sample,
hypertexture, mesh, csg, vdb, ...) with its input and its options, exactly as on the
command line, so every source kind gv can bake can be batched and parameters mean the same
thing in both places:

    [batch]
    output = "baked"          # folder for the outputs, relative to the manifest
    jobs = 2                  # parallel bakes (local processes); --jobs overrides

    [[asset]]
    name = "bunny"
    kind = "mesh"
    input = "meshes/bunny.obj"
    options = { depth = 5, brick-res = 8 }

Each output is named ``NAME-HASH.gvo`` where HASH covers the kind, the options, the bytes of
every input file (the input, any option naming an existing file, such as ``config``, and the
files those name: a CSG recipe's meshes, a mesh's material and texture files) and gv's
version: an unchanged asset is found on disk and skipped, a changed one is baked anew.
Outputs are written atomically, so a batch interrupted and restarted with the same
manifest redoes only what is missing. Each bake runs in its own process: one failing (or
crashing) asset does not stop the others.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from gv.atomic import check_output_path, refuse_inputs_as_outputs, write_text
from gv.errors import GvInputError, GvoFormatError
from gv.format.reader import GvoFile
from gv.params import error_at, read_toml
from gv.tools.csg_recipe import MeshSolid, load_recipe
from gv.version import __version__

BATCH_KEYS = {"output", "jobs"}
ASSET_KEYS = {"name", "kind", "input", "options"}
TOP_KEYS = {"batch", "asset"}
SUMMARY_NAME = "batch-summary.json"


@dataclass(frozen=True)
class Asset:
    name: str
    kind: str
    input: str | None
    options: tuple[tuple[str, object], ...]

    def argv(self, base: Path, output: Path) -> list[str]:
        args = [self.kind]
        if self.input is not None:
            args.append(str(base / self.input))
        for key, value in self.options:
            flag = "--" + key.replace("_", "-")
            if value is True:
                args.append(flag)
            elif value is False:
                continue
            elif isinstance(value, list):
                args += [flag, ",".join(str(v) for v in value)]
            else:
                text = str(value)
                args += [flag, str(base / text) if (base / text).is_file() else text]
        return args + ["-o", str(output)]


@dataclass(frozen=True)
class Manifest:
    path: Path
    output: Path
    jobs: int
    assets: tuple[Asset, ...]


@dataclass
class AssetResult:
    name: str
    kind: str
    status: str  # "baked", "cached" or "failed"
    output: str
    seconds: float
    bytes: int
    error: str | None = None


def load_manifest(path: str | os.PathLike[str], output_root: str | os.PathLike[str] | None = None) -> Manifest:
    """Parse and check a manifest; errors name the file, the key and its line. A manifest may
    come from someone else: its outputs go only under ``output_root`` (default: its own folder)."""
    path = Path(path)
    data, text = read_toml(path, "manifest")

    def fail(key: str, message: str) -> None:
        raise error_at(path, text, key, f"{key}: {message}")

    for key in data:
        if key not in TOP_KEYS:
            fail(key, f"unknown key (expected one of {sorted(TOP_KEYS)})")
    batch = data.get("batch", {})
    for key in batch:
        if key not in BATCH_KEYS:
            fail(f"batch.{key}", f"unknown key (expected one of {sorted(BATCH_KEYS)})")
    output = batch.get("output", "baked")
    jobs = batch.get("jobs", 1)
    if not isinstance(output, str) or not output or "\0" in output:
        fail("batch.output", "must be a folder name")
    root = Path(output_root) if output_root is not None else path.parent
    if isinstance(output, str) and output and not (path.parent / output).resolve().is_relative_to(root.resolve()):
        fail("batch.output", f"{output!r} is outside {root.resolve()} (gv-bake batch --output-root allows another)")
    if not isinstance(jobs, int) or isinstance(jobs, bool) or not 1 <= jobs <= 256:
        fail("batch.jobs", "must be an integer in 1..256")
    raw_assets = data.get("asset", [])
    if not isinstance(raw_assets, list) or not raw_assets:
        fail("asset", "the manifest lists no [[asset]]")
    assets, names = [], set()
    for i, a in enumerate(raw_assets):
        for key in a:
            if key not in ASSET_KEYS:
                fail(f"asset[{i}].{key}", f"unknown key (expected one of {sorted(ASSET_KEYS)})")
        name, kind = a.get("name"), a.get("kind")
        if not isinstance(name, str) or not name or "/" in name or "\0" in name or name.startswith("."):
            fail(f"asset[{i}].name", "must be a plain file name")
        if name in names:
            fail(f"asset[{i}].name", f"{name!r} is used twice")
        names.add(name)
        if not isinstance(kind, str) or not kind:
            fail(f"asset[{i}].kind", "must name a gv-bake command (sample, hypertexture, mesh, csg, vdb, ...)")
        inp = a.get("input")
        if inp is not None and (not isinstance(inp, str) or not inp or "\0" in inp):
            fail(f"asset[{i}].input", "must be a path")
        options = a.get("options", {})
        if not isinstance(options, dict):
            fail(f"asset[{i}].options", "must be a table")
        for key, value in options.items():
            if key in ("output", "o"):
                fail(f"asset[{i}].options.{key}", "outputs are named by the batch")
            if not isinstance(value, (str, int, float, bool, list)):
                fail(f"asset[{i}].options.{key}", "must be a string, number, boolean or list")
            if "\0" in str(value) or "\0" in key:
                fail(f"asset[{i}].options.{key}", "holds a NUL byte")
        assets.append(Asset(name, kind, inp, tuple(sorted(options.items()))))
    return Manifest(path, (path.parent / output), jobs, tuple(assets))


def asset_hash(asset: Asset, base: Path) -> str:
    """Content hash of everything that determines the output's bytes."""
    h = hashlib.sha256()
    spec = {"gv": __version__, "kind": asset.kind, "options": [list(o) for o in asset.options]}
    h.update(json.dumps(spec, sort_keys=True, default=str).encode())
    files = [asset.input] if asset.input else []
    files += [str(v) for _, v in asset.options if isinstance(v, str)]
    for name in files:
        p = base / name
        if p.is_file():
            h.update(name.encode() + b"\0")
            for chunk in _chunks(p):
                h.update(chunk)
        elif asset.input is not None and name == asset.input:
            h.update(b"missing:" + name.encode())
    for p in indirect_inputs(asset, base):
        # named relative to the manifest, so that moving the whole folder keeps the hashes
        h.update(b"\0indirect:" + os.path.relpath(p, base.resolve()).encode() + b"\0")
        for chunk in _chunks(p) if p.is_file() else [b"missing"]:
            h.update(chunk)
    return h.hexdigest()[:16]


def _chunks(path: Path) -> Iterator[bytes]:
    with open(path, "rb") as f:
        yield from iter(lambda: f.read(1 << 20), b"")


def indirect_inputs(asset: Asset, base: Path) -> list[Path]:
    """The files an asset's bake reads besides its input and option files: the meshes of the
    solids a CSG recipe's result is built from (their geometry only: csg colours come from the
    recipe) and, for ``mesh``, the material and texture files behind the mesh's colour (not
    with ``--hypertexture``, which uses the geometry only)."""
    if asset.input is None or not (base / asset.input).is_file():
        return []
    source = base / asset.input
    if asset.kind == "csg":
        try:
            recipe = load_recipe(source)
        except GvInputError:
            return []  # the bake reports it
        used, todo = set(), [recipe.result]  # the loader has checked the references
        while todo:
            name = todo.pop()
            if name not in used:
                used.add(name)
                todo += recipe.solids[name].refs
        solids = [recipe.solids[n] for n in sorted(used)]
        meshes = [Path(s.path) for s in solids if isinstance(s, MeshSolid)]
        return [f for m in meshes for f in (m, *_mesh_files(m, colour=False))]
    if asset.kind == "mesh":
        return _mesh_files(source, colour="hypertexture" not in dict(asset.options))
    return []


def _mesh_files(mesh: Path, colour: bool) -> list[Path]:
    """What trimesh reads besides ``mesh``: the first ``mtllib`` of an OBJ and its ``map_Kd``
    images (colour only), a .gltf's external buffers (geometry) and images (colour)."""
    suffix = mesh.suffix.lower()
    if suffix not in ((".obj", ".gltf") if colour else (".gltf",)) or not mesh.is_file():
        return []
    text = mesh.read_text(encoding="utf-8", errors="replace")
    if suffix == ".gltf":
        try:
            tree = json.loads(text)
        except ValueError:
            return []
        items = (
            [*tree.get("buffers", []), *(tree.get("images", []) if colour else [])] if isinstance(tree, dict) else []
        )
        uris = [i["uri"] for i in items if isinstance(i, dict) and isinstance(i.get("uri"), str)]
        return [_trimesh_file(mesh.parent, u) for u in uris if "base64," not in u]
    # as trimesh's OBJ loader: the first "mtllib" anywhere, its line's rest is the file name
    text = "\n" + text.replace("\r\n", "\n").replace("\\\n", "") + "\n"
    at = text.find("mtllib")
    if at < 0:
        return []
    mtl = _trimesh_file(mesh.parent, text[at + 6 : text.find("\n", at)])
    files = [mtl]
    if mtl.is_file():
        for line in mtl.read_text(encoding="utf-8", errors="replace").splitlines():
            words = line.split()
            if len(words) > 1 and words[0].lower() == "map_kd":
                files.append(_trimesh_file(mesh.parent, line[line.lower().index("map_kd") + 6 :]))
    return files


def _trimesh_file(folder: Path, name: str) -> Path:
    """The file trimesh's resolver opens for ``name`` (as written, without a leading "/", then
    by its bare name, never outside ``folder``); the first candidate if none exists."""
    root, name = folder.resolve(), name.strip()
    candidates = [(root / c.strip()).resolve() for c in (name, name.lstrip("/"), os.path.split(name)[-1])]
    inside = [c for c in candidates if c.is_relative_to(root)] or [root / "?"]  # "?": a file that is not there
    return next((c for c in inside if c.exists()), inside[0])


def _is_complete(path: Path) -> bool:
    try:
        GvoFile(path).close()
        return True
    except GvoFormatError:
        return False


def _bake(asset: Asset, base: Path, output: Path, device: str | None) -> AssetResult:
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "gv.tools.cli", *asset.argv(base, output), "-q"]
    if device:
        cmd += ["--device", device]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if proc.returncode == 0 and _is_complete(output):
        return AssetResult(asset.name, asset.kind, "baked", str(output), seconds, output.stat().st_size)
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    error = lines[-1] if lines else f"gv-bake exited with {proc.returncode}"
    return AssetResult(asset.name, asset.kind, "failed", str(output), seconds, 0, error)


def run_batch(
    manifest: Manifest,
    *,
    jobs: int | None = None,
    device: str | None = None,
    progress: Callable[[AssetResult, int, int], None] | None = None,
    executor: Executor | None = None,
) -> list[AssetResult]:
    """Bake every asset not already on disk; results in manifest order. The bakes run on
    ``executor`` (tools/batch_dask.py: a cluster's), by default on ``jobs`` local threads."""
    base = manifest.path.parent
    manifest.output.mkdir(parents=True, exist_ok=True)
    total = len(manifest.assets)
    results: dict[str, AssetResult] = {}
    todo = []
    for asset in manifest.assets:
        out = manifest.output / f"{asset.name}-{asset_hash(asset, base)}.gvo"
        if out.exists() and _is_complete(out):
            results[asset.name] = AssetResult(asset.name, asset.kind, "cached", str(out), 0.0, out.stat().st_size)
            if progress:
                progress(results[asset.name], len(results), total)
        else:
            todo.append((asset, out))
    with executor or ThreadPoolExecutor(max_workers=jobs or manifest.jobs) as pool:
        futures = [pool.submit(_bake, asset, base, out, device) for asset, out in todo]
        for future in as_completed(futures):
            result = future.result()
            results[result.name] = result
            if progress:
                progress(result, len(results), total)
    return [results[a.name] for a in manifest.assets]


def check_summary(path: Path, manifest: Manifest | None = None) -> Path:
    """``path``, or a GvInputError if the summary could not be written there (its folder is
    missing, or it is a folder) or is an input of the batch (the manifest, an asset's files):
    to call before baking, so that a typo costs no bake."""
    if manifest is not None:
        base = manifest.path.parent
        inputs = [manifest.path, *(base / a.input for a in manifest.assets if a.input)]
        options = [base / str(v) for a in manifest.assets for _, v in a.options if isinstance(v, str)]
        inputs += [p for p in options if p.is_file()]
        refuse_inputs_as_outputs([(f"--summary {path}", path)], inputs)
    return check_output_path(path, "--summary", make_folders=False)


def write_summary(results: list[AssetResult], path: Path) -> None:
    """The machine-readable summary, written atomically."""
    doc = {
        "gv": __version__,
        "assets": [asdict(r) for r in results],
        "counts": {s: sum(r.status == s for r in results) for s in ("baked", "cached", "failed")},
    }
    write_text(check_summary(path), json.dumps(doc, indent=2, sort_keys=True) + "\n")
