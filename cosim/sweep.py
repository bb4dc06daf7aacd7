"""Many runs of one scenario on Dask, each stored the moment it finishes (cosim.sweep_store), and
resumable: runs whose key the database holds are not run again.

By default a LocalCluster of one single-threaded worker process per core; with a scheduler
address, that cluster's workers (they need the cosim package, not the project's files: the
bundle carries the scenario, the system file and the FMUs). The bundle goes to every worker once
(Client.scatter with broadcast) and each task names it; a worker that is lost has its tasks rerun
by Dask, and a run that arrives twice is stored once.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from .engine import Bundle, RunRecord, make_bundle, run_key, run_one, worker_name
from .interrupted import Interrupted
from .sweep_store import DATABASE, SweepStore

RUNS_CSV = "runs.csv"
TASK_PREFIX = "excavator-run-"


class SweepError(ValueError):
    """A sweep that cannot start: its directory holds another sweep's runs, or its scheduler is out of reach."""


def run_sweep(points: list[dict[str, float]], scenario_path: str | Path, out_dir: str | Path,
              meta: dict[str, str], workers: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> Path:
    """Run every point not in out_dir/sweep.sqlite yet; then write out_dir/runs.csv. Returns
    out_dir. Ctrl-C keeps the finished runs (KeyboardInterrupt propagates after the cluster is
    closed)."""
    out_dir = Path(out_dir)
    bundle = make_bundle(scenario_path)
    keys = [run_key(bundle, point) for point in points]
    with SweepStore(out_dir / DATABASE) as store:
        _check_same_sweep(store, bundle, meta)
        store.set_meta({**meta, "scenario_path": str(scenario_path), "scenario_name": bundle.scenario_name,
                        "bundle_sha256": bundle.digest, "points": str(len(points))})
        done = store.done_keys()
        todo: dict[str, tuple[int, dict[str, float]]] = {}
        for index, (key, point) in enumerate(zip(keys, points)):
            if key not in done and key not in todo:
                todo[key] = (index, point)
        store.set_meta({"started": repr(time.time()), "submitted": str(len(todo))})  # by this start
        try:
            if todo:
                _run_on_dask(bundle, todo, store, workers, scheduler, progress and sys.stderr.isatty())
        finally:
            store.export_csv(out_dir / RUNS_CSV)
    return out_dir


def _check_same_sweep(store: SweepStore, bundle: Bundle, meta: dict[str, str]) -> None:
    stored = store.meta()
    for name, value in (("bundle_sha256", bundle.digest), ("sweep_file", meta.get("sweep_file"))):
        if value is not None and name in stored and stored[name] != value:
            what = "scenario, system or FMUs" if name == "bundle_sha256" else "sweep file"
            raise SweepError(f"{store.path} holds the runs of another {what}: give another output directory, "
                             "or remove it to start over")


def _run_on_dask(bundle: Bundle, todo: dict[str, tuple[int, dict[str, float]]], store: SweepStore,
                 workers: int | None, scheduler: str | None, show: bool) -> None:
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    cluster = client = None
    unrun: list[BaseException] = []  # tasks Dask could not run (not stored: the next start retries them)
    try:
        if scheduler is None:
            cluster = _local_cluster(LocalCluster, workers or os.cpu_count() or 1)
        try:
            client = Client(cluster if cluster is not None else scheduler)
        except OSError as error:
            raise SweepError(f"cannot reach the Dask scheduler {scheduler}: {error}") from None
        client.run(_warm_up)  # every worker imports the engine before its first run
        shipped = client.scatter(bundle, broadcast=True, hash=True)
        futures = {client.submit(run_one, shipped, point, key=f"{TASK_PREFIX}{key}"): (key, index, point)
                   for key, (index, point) in todo.items()}
        meter = Progress(len(todo), show)
        for future in as_completed(futures):
            key, index, point = futures[future]
            if future.status == "finished":
                record = future.result()
            elif future.status == "error" and isinstance(future.exception(), KilledWorker):
                record = _crashed(key, point, future.exception())
            else:  # cancelled, or the task could not start on a worker (e.g. cosim missing there)
                unrun.append(future.exception() if future.status == "error" else RuntimeError(future.status))
                continue
            if store.add(record, index):
                meter.finished(record.status == "failed")
            future.release()
        meter.close()
    except KeyboardInterrupt:
        total, failed = store.count()
        if show:
            sys.stderr.write("\n")  # below the progress line
        raise Interrupted(f"interrupted: {total} runs kept in {store.path} ({failed} failed); "
                                "the same command runs the rest") from None
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    if unrun:
        raise RuntimeError(f"{len(unrun)} runs did not run on Dask (the first: {type(unrun[0]).__name__}: "
                           f"{unrun[0]}); the finished ones are kept, the same command retries the others")


@contextlib.contextmanager
def engine_runs(bundle: Bundle, workers: int) -> Iterator[Callable[[list[dict[str, float]]], list[RunRecord]]]:
    """For studies that choose their next runs from the last ones (no database): a function that
    runs the bundle's scenario with each of a list of parameter sets through run_one on a local
    cluster of `workers` single-threaded worker processes (the bundle scattered to them once),
    returning the RunRecords in the list's order."""
    from distributed import Client, LocalCluster

    with _local_cluster(LocalCluster, workers) as cluster, Client(cluster) as client:
        shipped = client.scatter(bundle, broadcast=True, hash=True)

        def run_all(parameter_sets: list[dict[str, float]]) -> list[RunRecord]:
            return client.gather(client.map(run_one, [shipped] * len(parameter_sets), parameter_sets))

        yield run_all


# Worker settings for CPU-bound runs: Dask's statistical profiler (a stack sample every 10 ms) and
# its GIL monitor (every 1 ms) take the GIL from the run in every worker: with them, two workers'
# runs took 13-24 % longer each than one worker's (bench/sweep.py).
QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.system-monitor.gil.enabled": False}


# The local cluster's worker processes fork from one server process that has imported these once
# (multiprocessing's "forkserver"), instead of each starting an interpreter that imports them
# (1.4 s of CPU for distributed, 0.9 s for the engine, per worker): bench/sweep_start.py.
FORKSERVER_PRELOAD = ["distributed", "cosim.engine"]


def _local_cluster(factory, workers: int, start_method: str = "forkserver"):
    """A LocalCluster of single-threaded worker processes (QUIET_WORKERS) that ignore SIGINT (a
    Python process started with SIGINT ignored keeps ignoring it, and the fork server gives its
    children the disposition it started with): Ctrl-C interrupts this process alone, which closes
    them. Started from another thread than the main one, which cannot ignore SIGINT, the workers
    are spawned as new interpreters, not forked from a server that would keep SIGINT for later
    clusters. start_method "spawn" starts every worker as a new interpreter (bench/sweep_start.py's
    baseline)."""
    import dask

    def start(method: str):
        with dask.config.set({**QUIET_WORKERS, "distributed.worker.multiprocessing-method": method}):
            # no dashboard; the scheduler's HTTP server (health and metrics) on a free port, not on
            # 8787 with a warning when another cluster of this machine has it
            return factory(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR)

    if threading.current_thread() is not threading.main_thread():
        return start("spawn")
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        if start_method == "forkserver":
            _start_forkserver()
        return start(start_method)
    finally:
        signal.signal(signal.SIGINT, previous)


def _start_forkserver() -> None:
    """This process's fork server, started now with SIGINT ignored if it is not running (its
    children, the workers, keep that): later clusters of this process fork from the same one. From
    the main thread (the one that may set a signal's handler)."""
    import multiprocessing
    import multiprocessing.forkserver

    import dask
    from distributed.utils import get_mp_context

    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        get_mp_context()  # distributed sets its preload list on the first call: ours replaces it
    multiprocessing.get_context("forkserver").set_forkserver_preload(FORKSERVER_PRELOAD)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


def _warm_up() -> None:
    """Import what a run needs (NumPy, FMPy, CasADi through the planning module the plan is of)."""
    import cosim.engine  # noqa: F401


def _crashed(key: str, point: dict[str, float], error: BaseException) -> RunRecord:
    """The record of a run whose worker process died under it again and again (Dask's KilledWorker:
    a crash in an FMU, or the memory it took)."""
    return RunRecord(key, {name: float(value) for name, value in point.items()}, {}, "failed",
                     f"its worker process died running it: {error}", float("nan"), worker_name())


class Progress:
    """One line on stderr: finished, failed, the estimated time left (nothing when not shown)."""

    def __init__(self, total: int, show: bool):
        self.total, self.show = total, show
        self.done = self.failed = 0
        self.started = time.monotonic()
        self._draw()

    def finished(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        self._draw()

    def _draw(self) -> None:
        if not self.show:
            return
        elapsed = time.monotonic() - self.started
        left = elapsed / self.done * (self.total - self.done) if self.done else None
        eta = "estimating" if left is None else f"about {_duration(left)} left"
        sys.stderr.write(f"\r{self.done}/{self.total} runs finished, {self.failed} failed, {eta}   ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.show:
            sys.stderr.write(f"\r{self.done}/{self.total} runs finished, {self.failed} failed, in "
                             f"{_duration(time.monotonic() - self.started)}{' ' * 12}\n")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
