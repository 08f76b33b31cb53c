"""Batch baking on a Dask distributed cluster (``gv-bake batch --scheduler ADDRESS``).

The batch itself is tools/batch.py's: the same manifest, content-hash cache, atomic
outputs, summary and exit codes; only the bakes run as Dask tasks instead of local
threads. Each task runs one ``gv-bake`` process on its worker, writing to the output
folder the manifest names, which every worker must see at the same path (a shared file
system). A worker that dies has its task run again elsewhere (the scheduler's
``allowed-failures``); a task raising is retried ``RETRIES`` times. A task that finds its
output already complete (the bake of a dead worker that still finished) does not bake it
again. Without an address, an embedded ``LocalCluster`` of processes does the work.

Dask is imported here only: the rest of gv runs without it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from dataclasses import replace
from pathlib import Path

from gv.errors import GvDeviceError, GvInputError
from gv.tools.batch import AssetResult, Manifest, _is_complete, run_batch

RETRIES = 2  # a task that raises (not a failed bake: that is a result) is tried this many more times
CONNECT_TIMEOUT_S = 10
POCL_THREADS = "POCL_MAX_PTHREAD_COUNT"


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A ``distributed.Client`` of the scheduler at ``scheduler`` or, without one, of an
    embedded ``LocalCluster`` of ``workers`` processes (default: the CPU count), one
    thread each (a task's work is a bake, which uses the cores itself). The embedded
    workers share the machine's cores: each one's PoCL gets its share of them
    (``POCL_MAX_PTHREAD_COUNT``, unless set), as bakes that each spread over every core run
    slower side by side than one after the other (bench/RESULTS.md)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:  # pragma: no cover - the cluster extra is not installed
        raise GvDeviceError(f"Dask distributed is not installed ({e}): pip install 'gv[cluster]'") from e
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as e:
            raise GvInputError(f"no Dask scheduler answers at {scheduler!r}: {e}") from e
        with client:
            yield client
        return
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.WARNING)  # gv's own lines say what happens
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise GvInputError(f"--workers must be at least 1, not {n}")
    env = {} if POCL_THREADS in os.environ else {POCL_THREADS: str(max(1, (os.cpu_count() or 1) // n))}
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            scheduler_kwargs={"dashboard": False},
            silence_logs=logging.ERROR,
            env=env,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


class DaskExecutor(Executor):
    """The ``Executor`` tools/batch.py submits its bakes to, running them as Dask tasks.
    Each bake becomes a task that first looks for its output (see ``bake_unless_done``);
    a task the cluster gave up on (its workers kept dying) is a failed asset, not a crash."""

    def __init__(self, client) -> None:
        self.client = client

    def submit(self, fn, /, *args, **kwargs) -> Future:
        asset, _base, output = args[0], args[1], args[2]
        task = self.client.submit(
            bake_unless_done, fn, *args, key=f"bake-{Path(output).stem}", pure=False, retries=RETRIES
        )
        done: Future = Future()

        def settle(task) -> None:
            try:
                done.set_result(task.result())
            except BaseException as e:  # KilledWorker, a lost scheduler: the asset failed
                done.set_result(AssetResult(asset.name, asset.kind, "failed", str(output), 0.0, 0, _one_line(e)))

        task.add_done_callback(settle)
        return done

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        pass  # the client belongs to the caller


def bake_unless_done(bake: Callable[..., AssetResult], asset, base: Path, output: Path, *rest) -> AssetResult:
    """Run ``bake`` unless ``output`` is already complete: a retried task whose first try's
    bake finished after all (its worker died after the rename) has nothing left to do."""
    t0 = time.perf_counter()
    if output.exists() and _is_complete(output):
        seconds = time.perf_counter() - t0
        return AssetResult(asset.name, asset.kind, "baked", str(output), seconds, output.stat().st_size)
    return bake(asset, base, output, *rest)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def absolute(manifest: Manifest) -> Manifest:
    """The manifest with absolute paths: workers do not share the client's working folder."""
    return replace(manifest, path=manifest.path.resolve(), output=manifest.output.resolve())


def run_batch_on_cluster(
    manifest: Manifest,
    client,
    *,
    device: str | None = None,
    progress: Callable[[AssetResult, int, int], None] | None = None,
) -> list[AssetResult]:
    """tools/batch.py's ``run_batch`` with the bakes as tasks of ``client``'s cluster."""
    return run_batch(absolute(manifest), device=device, progress=progress, executor=DaskExecutor(client))
