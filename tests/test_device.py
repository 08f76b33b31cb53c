"""Device selection rules and device struct layouts (on the real device, PoCL in CI)."""

from __future__ import annotations

import importlib
import os
import pkgutil
import subprocess
import sys

import pytest

import gv
from gv.cl import device as device_mod
from gv.cl.device import POCL_PLATFORM, _pocl_version, choose_device, get_context, list_devices
from gv.cl.programs import build_source
from gv.cl.structs import REGISTRY
from gv.errors import GvDeviceError


def test_default_is_pocl_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GV_DEVICE", raising=False)
    info, _ = choose_device()
    assert info.platform == POCL_PLATFORM
    assert info.kind == "cpu"


def test_default_is_pocl_the_newest_one_and_it_compiles(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the wheel's PoCL and the system's both present, the newer one is chosen (the
    wheel's LLVM 14 cannot compile for CPUs newer than it, e.g. AMD Zen 5)."""
    monkeypatch.delenv("GV_DEVICE", raising=False)
    info, device = choose_device()
    pocls = [d for i, d in list_devices() if i.platform == POCL_PLATFORM and i.kind == "cpu"]
    assert _pocl_version(device) == max(_pocl_version(d) for d in pocls) > (0, 0)
    build_source(get_context(), "__kernel void probe(__global float *a) { a[0] = 1.0f; }", "probe")


@pytest.mark.parametrize("spec", ["pocl", "cpu", "portable computing"])
def test_explicit_specs_select_pocl(spec: str) -> None:
    info, device = choose_device(spec)
    assert info.platform == POCL_PLATFORM
    pocls = [d for i, d in list_devices() if i.platform == POCL_PLATFORM]
    assert _pocl_version(device) == max(_pocl_version(d) for d in pocls)


def test_index_spec_selects_that_platform_and_device() -> None:
    first = list_devices()[0][0]
    info, _ = choose_device("0:0")
    assert (info.platform_index, info.device_index, info.platform, info.name) == (0, 0, first.platform, first.name)


def test_environment_variable_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GV_DEVICE", "no-such-device-anywhere")
    with pytest.raises(GvDeviceError, match="no-such-device-anywhere"):
        choose_device()
    # an explicit spec wins over the environment
    info, _ = choose_device("pocl")
    assert info.platform == POCL_PLATFORM


def test_unknown_spec_lists_available_devices() -> None:
    with pytest.raises(GvDeviceError) as err:
        choose_device("gpu-that-is-not-here")
    labels = [info.label for info, _ in list_devices()]
    assert labels and all(label in str(err.value) for label in labels)


def _without_platforms() -> dict[str, str]:
    """The environment with every OpenCL driver hidden from the ICD loader: OCL_ICD_FILENAMES
    names drivers directly and bypasses the vendors folder, so it goes too."""
    env = {k: v for k, v in os.environ.items() if k != "OCL_ICD_FILENAMES"}
    env["OCL_ICD_VENDORS"] = "/nonexistent-icd-dir"
    return env


def test_no_platform_says_what_to_install() -> None:
    env = _without_platforms()
    code = "from gv.cl.device import choose_device\nchoose_device()"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode != 0
    assert "no OpenCL platform found" in out.stderr
    assert "pocl-binary-distribution" in out.stderr


def test_cli_reports_missing_platform_with_exit_1(tmp_path) -> None:
    env = _without_platforms()
    out = subprocess.run(
        [sys.executable, "-m", "gv.pipelines.cli_render", "devices"], env=env, capture_output=True, text=True
    )
    assert out.returncode == 1
    assert out.stderr.count("\n") == 1 and "no OpenCL platform found" in out.stderr


def test_context_is_shared_per_device(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GV_DEVICE", raising=False)
    assert get_context("pocl") is get_context("cpu")
    assert device_mod.get_context() is get_context("pocl")


def _import(name: str) -> None:
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as exc:
        # A machine without an optional library (the GPU machine has no pyopenvdb) still
        # checks every struct it can import; gv's own modules must always import, and the
        # tests of the modules that need the library fail there on their own.
        if exc.name is None or exc.name.split(".")[0] == "gv":
            raise


def _import_all_gv_modules() -> None:
    for mod in pkgutil.walk_packages(gv.__path__, "gv."):
        _import(mod.name)
    for sub in ("gv.tools", "gv.runtime", "gv.pipelines"):
        pkg = importlib.import_module(sub)
        for mod in pkgutil.walk_packages(pkg.__path__, sub + "."):
            _import(mod.name)


def test_every_device_struct_matches_its_dtype(ctx) -> None:
    _import_all_gv_modules()
    expected = {"gv_volume", "gv_rnode", "gv_render_params", "gv_instance", "gv_bvh_node", "gv_noise"}
    assert expected <= {s.c_name for s in REGISTRY}
    for struct in REGISTRY:
        struct.check(ctx)


def test_layout_mismatch_is_detected(ctx) -> None:
    import numpy as np

    from gv.cl.structs import DeviceStruct

    wrong = DeviceStruct(
        "gv_volume",
        "gv_common.h",
        np.dtype(
            [
                ("origin", np.float32, (3,)),
                ("size", np.float32),
                ("brick_res", np.uint32),
                ("border", np.uint32),
                ("max_depth", np.uint32),
            ]
        ),
    )
    REGISTRY.remove(wrong)
    with pytest.raises(GvDeviceError, match="gv_volume"):
        wrong.check(ctx)


def gv_common_map(ctx, function: str, x, in_type: str, out_type: str, out_dtype):
    """``function`` of kernels/gv_common.h applied on the device to every element of ``x``."""
    import numpy as np
    import pyopencl as cl

    from gv.cl.programs import build_source

    source = f"""#include "gv_common.h"
__kernel void apply(__global const {in_type} *x, __global {out_type} *y)
{{
    size_t i = get_global_id(0);
    y[i] = {function}(x[i]);
}}
"""
    out = np.empty(x.size, out_dtype)
    mf = cl.mem_flags
    x_buf = cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=x)
    y_buf = cl.Buffer(ctx.context, mf.WRITE_ONLY, out.nbytes)
    build_source(ctx, source, function).apply(ctx.queue, (x.size,), None, x_buf, y_buf)
    cl.enqueue_copy(ctx.queue, out, y_buf)
    return out


def test_half_decoding_is_exact_for_every_half(ctx) -> None:
    """gv_half_to_float (kernels/gv_common.h, the CPUs' density loads) against NumPy's float16:
    every one of the 65,536 halves, subnormals, signed zeros, infinities and NaNs included."""
    import numpy as np

    halves = np.arange(1 << 16, dtype=np.uint32).astype(np.uint16)
    out = gv_common_map(ctx, "gv_half_to_float", halves, "ushort", "float", np.float32)
    want = halves.view(np.float16).astype(np.float32)
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(out), nan)
    assert np.array_equal(out[~nan].view(np.uint32), want[~nan].view(np.uint32))  # bits: -0 and subnormals too


def test_round_log2_is_log2_rounded(ctx) -> None:
    """gv_round_log2 (kernels/gv_common.h, the render kernel's nearest level) against float64
    floor(log2(x) + 1/2): powers of two, the floats either side of every sqrt(2) * 2^e (the
    halfway points) and random normal floats; +inf and NaN give 128 or more, zero -127."""
    import numpy as np

    e = np.arange(-125, 127, dtype=np.float64)
    halfway = (np.sqrt(2.0) * 2.0**e).astype(np.float32)
    near = np.concatenate([np.nextafter(halfway, np.float32(0)), halfway, np.nextafter(halfway, np.float32(np.inf))])
    rng = np.random.default_rng(7)
    random = (2.0 ** rng.uniform(-125, 127, 4096)).astype(np.float32)
    normal = np.concatenate([(2.0**e).astype(np.float32), near, random])
    x = np.concatenate([normal, np.float32([np.inf, np.nan, 0.0])]).astype(np.float32)
    out = gv_common_map(ctx, "gv_round_log2", x, "float", "int", np.int32)
    want = np.floor(np.log2(normal.astype(np.float64)) + 0.5).astype(np.int32)
    assert np.array_equal(out[: normal.size], want)
    inf, nan, zero = out[normal.size :]
    assert inf == 128 and nan >= 128 and zero == -127


def device_macros(ctx, names: list[str], c_type: str, dtype, headers: tuple[str, ...]):
    """The values of the macros ``names`` as the device's compiler sees them after ``headers``."""
    import numpy as np
    import pyopencl as cl

    from gv.cl.programs import build_source

    includes = "".join(f'#include "{h}"\n' for h in headers)
    body = "".join(f"    out[{i}] = ({c_type})({name});\n" for i, name in enumerate(names))
    source = f"{includes}__kernel void macros(__global {c_type} *out)\n{{\n{body}}}\n"
    out = np.zeros(len(names), dtype)
    buf = cl.Buffer(ctx.context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    build_source(ctx, source, "macros:" + ",".join(names)).macros(ctx.queue, (1,), None, buf)
    cl.enqueue_copy(ctx.queue, out, buf)
    return dict(zip(names, out.tolist(), strict=True))


def test_every_device_constant_matches_its_host_twin(ctx) -> None:
    """Each macro of kernels/*.h that the host also spells out, read back from the device."""
    import numpy as np

    from gv.format import layout
    from gv.pipelines.storage import DEPTH_CODES
    from gv.runtime import structs
    from gv.runtime.structs import TRACE_DTYPE

    headers = ("gv_common.h", "cache_types.h", "render_types.h", "depth.h")
    ints = {
        "GV_NONE": layout.NONE,
        "GV_EMPTY": layout.EMPTY,
        "GV_TERMINAL": layout.TERMINAL,
        "GV_BRICK": layout.BRICK,
        "GV_SLOT_BAD": structs.SLOT_BAD,
        "GV_TRACE_FIELDS": structs.TRACE_FIELDS,
        "GV_TRACE_MAX": structs.TRACE_MAX,
        "GV_RUNGS": structs.RUNGS,
        **{f"GV_DEPTH_{name.upper()}": code for name, code in DEPTH_CODES.items()},
    }
    floats = {
        "GV_EV_SAMPLE": structs.EV_SAMPLE,
        "GV_EV_EMPTY": structs.EV_EMPTY,
        "GV_EV_TERMINAL": structs.EV_TERMINAL,
        "GV_EV_ZERO": structs.EV_ZERO,
    }
    device_ints = device_macros(ctx, list(ints), "uint", np.uint32, headers)
    assert device_ints == ints
    assert device_macros(ctx, list(floats), "float", np.float32, headers) == floats
    # a trace record is GV_TRACE_FIELDS floats on the device; the host reads it as TRACE_DTYPE
    device_fields = device_ints["GV_TRACE_FIELDS"]
    assert TRACE_DTYPE.itemsize == 4 * device_fields
    assert len(TRACE_DTYPE.names or ()) == device_fields
    assert all(TRACE_DTYPE.fields[name][0] == np.float32 for name in TRACE_DTYPE.names or ())


def test_extra_build_options_reach_every_build(ctx, monkeypatch: pytest.MonkeyPatch) -> None:
    source = "#ifndef GV_EXTRA_PROBE\n#error no extra options\n#endif\n"
    source += "__kernel void k(__global int *o) { o[0] = GV_EXTRA_PROBE; }"
    with pytest.raises(GvDeviceError, match="building extra-options"):
        build_source(ctx, source, "extra-options")
    monkeypatch.setenv("GV_CL_OPTIONS", "-DGV_EXTRA_PROBE=3")
    build_source(ctx, source, "extra-options")  # built anew: the options are part of the cache key
    monkeypatch.setenv("GV_CL_OPTIONS", "-cl-no-such-option")
    with pytest.raises(GvDeviceError, match="building extra-options .* failed"):
        build_source(ctx, source, "extra-options")
