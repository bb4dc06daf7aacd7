"""The sweep engine: a run in it gives the KPIs of `excavator run`, failing runs are stored with
their reasons, a lost Dask worker loses no run, and a killed sweep resumes where it stopped."""
from __future__ import annotations

import json
import logging
import math
import multiprocessing
import os
import signal
import sqlite3
import subprocess
import sys
import time
import threading
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path

import pytest

from cosim import cli
from cosim.engine import flatten_kpis, make_bundle, run_key, run_one
from cosim.project import ROOT
from cosim.sweep import run_sweep
from cosim.sweep_store import DATABASE, SweepStore

TIMED = ("wall_time_s", "real_time_factor")  # the KPIs that differ between equal runs
SHORT_LEVELING = """
[scenario]
name = "short_leveling"
description = "the leveling's first 1.5 s: the same machine and controller, a shorter line"
# the bucket's pitch given at the key points (the optimal plan's, rounded): a process that plans
# it needs neither CasADi's and SciPy's imports nor the optimisation, a second or more

[run]
macro_step_s = 0.001
output_interval_s = 0.01

[parameters]
"mechanics.soil.profile_z[0]" = -1.05
"controller.boom.ap" = 5.0
"controller.boom.kff" = 5.3
"controller.boom.ai" = 60.0
"controller.boom.ad" = 0.3
"controller.arm.kff" = 1.4
"controller.arm.ai" = 60.0

[plan]
sample_time_s = 0.01
tele_length_mm = 2200.0
pitch = "keypoints"

[[plan.keypoints]]
time_s = 0.0
tip_mm = [7500.0, 0.0, -1000.0]
pitch_deg = -74.4

[[plan.keypoints]]
time_s = 1.5
tip_mm = [7350.0, 0.0, -1000.0]
pitch_deg = -78.6
"""
# each value in its declared range, but the initial payload above the capacity: the mechanics refuses
FAILING = {"mechanics.payload.capacity": 50.0, "mechanics.initial.payload": 100.0}
UNKNOWN = {"controller.boom.apx": 5.0}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "short_leveling.toml"
    path.write_text(SHORT_LEVELING, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def bundle(scenario):
    return make_bundle(scenario)


@pytest.fixture(scope="module")
def dask_scheduler() -> Iterator[str]:
    """The address of a LocalCluster of one single-threaded worker process, for the sweeps here that
    only need some cluster: one start for the module, closed with it. Its two tests are the
    module's last: idle, a cluster's heartbeats take CPU too (0.07 s a second here). The local
    cluster `excavator sweep` starts, and the cluster of separate processes that loses a worker,
    are their tests' own."""
    from distributed import Client, LocalCluster

    from cosim.sweep import _local_cluster

    with _local_cluster(LocalCluster, 1) as cluster:
        with Client(cluster) as client:
            client.wait_for_workers(1, timeout=60)
        yield cluster.scheduler_address


def gains(count: int) -> list[dict[str, float]]:
    return [{"controller.boom.ap": 4.0 + 0.1 * i, "controller.arm.ai": 50.0 + i} for i in range(count)]


def without_timing(kpis: dict[str, float | None]) -> dict[str, float | None]:
    return {name: value for name, value in kpis.items() if name not in TIMED}


def same(a: dict[str, float | None], b: dict[str, float | None]) -> bool:
    """Equal, NaN (or null) equal to itself."""
    def normal(v):
        return None if v is None or (isinstance(v, float) and math.isnan(v)) else v
    return a.keys() == b.keys() and all(normal(a[k]) == normal(b[k]) for k in a)


def rows(directory: Path) -> list[dict]:
    with SweepStore(directory / DATABASE) as store:
        return store.rows()


def excavator(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def test_run_key_is_the_complete_parameter_set(bundle):
    """The scenario's own value given again is the same run; another value, or another order of
    the same values, is not / is."""
    a = {"controller.boom.ap": 6.0, "boom.bore": 0.13}
    assert run_key(bundle, a) == run_key(bundle, dict(reversed(a.items())))
    assert run_key(bundle, {}) == run_key(bundle, {"controller.boom.kff": 5.3})
    assert run_key(bundle, {}) != run_key(bundle, {"controller.boom.kff": 5.3 + 1e-12})


def test_a_run_gives_the_kpis_of_excavator_run(scenario, bundle, tmp_path):
    """run_one's KPIs are the flattened summary.json of `excavator run` with the same --set
    values, all but the wall time and the real-time factor, to the last bit."""
    changes = {"controller.boom.ap": 6.5, "boom.bore": 0.13}
    result = excavator("run", str(scenario), "--out", str(tmp_path / "run"),
                       *(f"--set={name}={value!r}" for name, value in changes.items()))
    assert result.returncode == 0, result.stderr
    expected = flatten_kpis(json.loads((tmp_path / "run" / "summary.json").read_text()))
    record = run_one(bundle, changes)
    assert record.status == "ok", record.reason
    assert record.key == run_key(bundle, changes) and record.parameters == changes
    assert "tip_error_mm.max_distance" in record.kpis and "relief_margin_bar.boom.pA" in record.kpis
    assert "pump_energy_kJ" in record.kpis and "interface_energy_mismatch_J" in record.kpis
    assert same(without_timing(record.kpis), without_timing(expected))
    assert record.kpis != run_one(bundle, {**changes, "controller.boom.ap": 6.6}).kpis  # a parameter acts


def test_a_directory_of_another_sweep_is_refused(scenario, tmp_path):
    """Resuming into a directory whose runs came from another sweep file is an error, nothing run."""
    out = tmp_path / "sweep"
    with SweepStore(out / DATABASE) as store:
        store.set_meta({"sweep_file": "another"})
    with pytest.raises(ValueError, match="another sweep file"):
        run_sweep(gains(1), scenario, out, {"sweep_file": "this one"}, workers=1, progress=False)
    assert _count(out / DATABASE) == 0


def test_excavator_sweep_runs_a_sweep_file_and_reports(tmp_path: Path, capfd):
    """`excavator sweep` end to end: a 2 x 2 grid of a sweep file on two local workers, every run
    in the database, runs.csv, the report with the best runs, and a bad sweep file refused in one
    line before anything runs."""
    (tmp_path / "short.toml").write_text(SHORT_LEVELING)
    sweep_file = tmp_path / "grid.toml"
    sweep_file.write_text("""
[sweep]
name = "tiny_grid"
scenario = "short.toml"
[design]
kind = "grid"
[[parameters]]
name = "controller.boom.ap"
values = [4.0, 6.0]
[[parameters]]
name = "valves.spool_overlap"
values = [0.08, 0.12]
[kpis]
keep = ["tip_error_mm.max_distance"]
rank_by = "tip_error_mm.max_distance"
""")
    out = tmp_path / "out"
    # in this process (its interpreter has the imports, its fork server the workers' ones): what the
    # command does, all but the interpreter's start
    status = cli.main(["sweep", str(sweep_file), "--out", str(out), "--workers", "2"])
    result = capfd.readouterr()
    assert status == 0, result.err
    assert "4 points, 4 runs stored (0 failed)" in result.out
    with SweepStore(out / DATABASE) as store:
        rows = store.rows()
    assert sorted(row["design_index"] for row in rows) == [0, 1, 2, 3] and {r["status"] for r in rows} == {"ok"}
    overlaps = {row["parameters"]["valves.spool_overlap"] for row in rows}
    assert overlaps == {0.08, 0.12}
    best = (out / "best.md").read_text()
    assert best.count("`excavator run ") == 4 and "--set controller.boom.ap=" in best
    assert (out / "runs.csv").is_file() and (out / "figures" / "heatmap_tip_error_mm.max_distance.png").is_file()
    sweep_file.write_text(sweep_file.read_text().replace("valves.spool_overlap", "valves.spool_overlapp"))
    assert cli.main(["sweep", str(sweep_file), "--out", str(tmp_path / "b")]) == 2  # in this process
    bad = capfd.readouterr().err
    assert len(bad.strip().splitlines()) == 1
    assert str(sweep_file) in bad and "did you mean" in bad and not (tmp_path / "b").exists()


def _wait(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {timeout} s for {what}")
        time.sleep(0.05)


def _ran_on(database: Path, pid: int) -> bool:
    """Whether the worker process pid has stored a run yet."""
    if not database.exists():
        return False
    with sqlite3.connect(database, timeout=10) as connection:
        try:
            return connection.execute("SELECT COUNT(*) FROM runs WHERE worker LIKE ?", (f"%:{pid}",)).fetchone()[0] > 0
        except sqlite3.OperationalError:  # the table is not made yet
            return False


def _count(database: Path) -> int:
    if not database.exists():
        return 0
    with sqlite3.connect(database, timeout=10) as connection:
        try:
            return connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        except sqlite3.OperationalError:  # the table is not made yet
            return 0


def _kill(process: multiprocessing.process.BaseProcess) -> None:
    if process.is_alive():
        process.kill()
    process.join(timeout=30)


def _worker_process(address: str, name: str, directory: str) -> None:
    """A single-threaded Dask worker without a nanny (as `dask worker --nthreads 1 --no-nanny`),
    working in directory, until its scheduler closes or it is killed."""
    import asyncio

    from distributed import Worker

    os.chdir(directory)
    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # a killed partner is the test's plan

    async def serve() -> None:
        async with Worker(address, nthreads=1, name=name) as worker:
            await worker.finished()

    asyncio.run(serve())


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler in this process and two single-threaded workers without a nanny (a killed one
    stays lost), separate processes on localhost working in a directory of their own; yields the
    scheduler's address and the worker processes. distributed is imported here already, and the
    workers fork from the server that cosim.sweep's local clusters fork from (distributed and the
    engine imported): a `dask scheduler` and two `dask worker` processes imported them again, about
    6 s of CPU."""
    from distributed import Client, LocalCluster

    from cosim.sweep import _start_forkserver

    _start_forkserver()
    context = multiprocessing.get_context("forkserver")
    with LocalCluster(n_workers=0, dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                      silence_logs=logging.ERROR) as scheduler:
        address = scheduler.scheduler_address
        workers = [context.Process(target=_worker_process, args=(address, f"worker-{i}", str(tmp_path)), daemon=True)
                   for i in range(2)]
        try:
            for process in workers:
                process.start()
            with Client(address, timeout=60) as client:
                client.wait_for_workers(2, timeout=60)
            yield address, workers
        finally:
            for process in workers:
                if process.pid is not None:
                    _kill(process)


def test_a_lost_worker_loses_no_run(scenario, bundle, tmp_path, dask_cluster):
    """On a cluster whose two workers are separate processes, one of them killed (SIGKILL) in the
    middle of a sweep: every run ends in the database once, all ok, the rest run by the other
    worker."""
    address, workers = dask_cluster
    points = gains(24)
    out = tmp_path / "sweep"
    sweep: Future = Future()

    def target() -> None:
        try:
            sweep.set_result(run_sweep(points, scenario, out, {"sweep_file": "test"}, None, address, False))
        except BaseException as error:  # noqa: BLE001 - handed to the test
            sweep.set_exception(error)

    # a daemon thread: a sweep that never ends fails the test, and the fixture's kill ends the thread
    threading.Thread(target=target, daemon=True).start()
    # four runs stored, one of them by the worker to be killed (the other may take the first ones
    # while it starts: seen with the other test process busy)
    _wait(lambda: (_count(out / DATABASE) >= 4 and _ran_on(out / DATABASE, workers[0].pid)) or sweep.done(), 120,
          "four runs, one by the first worker")
    assert not sweep.done(), "the sweep finished before a worker could be killed"
    os.kill(workers[0].pid, signal.SIGKILL)
    sweep.result(timeout=240)
    stored = rows(out)
    assert sorted(row["key"] for row in stored) == sorted(run_key(bundle, p) for p in points)
    assert all(row["status"] == "ok" for row in stored)
    killed = f":{workers[0].pid}"
    assert any(row["worker"].endswith(killed) for row in stored)  # it did run some before it died
    assert sum(not row["worker"].endswith(killed) for row in stored) >= len(points) // 2


def test_failing_runs_are_stored_with_the_fmus_message(scenario, bundle, tmp_path, dask_scheduler, capfd):
    """A run the mechanics refuses and one with an unknown parameter are stored as failed with the
    message `excavator run` prints (all it prints, the FMUs' own output included); the other runs
    finish."""
    points = [gains(1)[0], FAILING, UNKNOWN, gains(2)[1]]
    run_sweep(points, scenario, tmp_path / "sweep", {"sweep_file": "test"}, scheduler=dask_scheduler, progress=False)
    stored = {row["design_index"]: row for row in rows(tmp_path / "sweep")}
    assert sorted(stored) == [0, 1, 2, 3]
    assert [stored[i]["status"] for i in range(4)] == ["ok", "failed", "failed", "ok"]
    capfd.readouterr()
    for index in (1, 2):
        assert stored[index]["kpis"] == {}
        status = cli.main(["run", str(scenario), "--out", str(tmp_path / "cli"),
                           *(f"--set={name}={value!r}" for name, value in points[index].items())])
        assert status != 0
        assert capfd.readouterr().err.strip() == f"excavator: error: {stored[index]['reason']}".strip()
    assert stored[1]["reason"].startswith("mechanics: fmi2GetReal returned error at t = 0 s")
    assert "initial.payload = 100 kg is outside [0, 50] kg" in stored[1]["reason"]  # the FMU's own log line
    assert "controller.boom.apx" in stored[2]["reason"] and "controller.boom.ap" in stored[2]["reason"]
    assert stored[0]["reason"] is None and stored[0]["kpis"]["tip_error_mm.max_distance"] > 0
    header = (tmp_path / "sweep" / "runs.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["design_index", "key", "status"] and header[-3:] == ["reason", "wall_time_s", "worker"]
    assert "controller.boom.ap" in header and "tip_error_mm.max_distance" in header


SWEEP_PROCESS = """
import json, sys
from cosim.sweep import run_sweep
points = json.loads(sys.argv[1])
run_sweep(points, sys.argv[2], sys.argv[3], {"sweep_file": "test"}, workers=1, progress=False)
"""


def test_a_killed_sweep_resumes_with_the_rest(scenario, bundle, tmp_path, dask_scheduler):
    """The sweep process killed (SIGKILL, with its workers) after some runs: started again, it runs
    only the others, and the database holds each key once with the KPIs of an uninterrupted sweep."""
    points = gains(12) + [UNKNOWN]
    out = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-c", SWEEP_PROCESS, json.dumps(points), str(scenario), str(out)],
                               cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait(lambda: _count(out / DATABASE) >= 3 or process.poll() is not None, 180, "three runs")
        assert process.poll() is None, process.stderr.read().decode()
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the sweep and the cluster's worker processes it started
        process.wait(timeout=30)
    before = _count(out / DATABASE)
    assert 3 <= before < len(points)
    restarted = time.time()
    run_sweep(points, scenario, out, {"sweep_file": "test"}, scheduler=dask_scheduler, progress=False)
    resumed = rows(out)
    assert len(resumed) == len(points)
    assert sum(row["finished"] >= restarted for row in resumed) == len(points) - before
    with SweepStore(out / DATABASE) as store:
        assert int(store.meta()["submitted"]) == len(points) - before  # what it ran, not only what it stored

    # what an uninterrupted sweep stores for each point: its index, and the record of its run here
    whole = {run_key(bundle, point): (index, run_one(bundle, point)) for index, point in enumerate(points)}
    assert {row["key"] for row in resumed} == set(whole)
    for row in resumed:
        index, reference = whole[row["key"]]
        assert (row["design_index"], row["status"], row["reason"]) == (index, reference.status, reference.reason)
        assert row["parameters"] == reference.parameters
        assert same(without_timing(row["kpis"]), without_timing(reference.kpis)), row["design_index"]
