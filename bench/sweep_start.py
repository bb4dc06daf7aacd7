"""A sweep's start on a local cluster: its worker processes forked from a server that imported
distributed and the engine once (the engine's way), against each spawned as a new interpreter that
imports them (distributed's default), in one run, alternating.

    .venv/bin/python bench/sweep_start.py [--workers 2] [--rounds 3]

Each start is a process of its own (a fork server lives as long as its process): the cluster's
start, the warm-up, the bundle scattered, and one run of a short leveling on every worker, then
the cluster closed. Per way: the median wall time from the process's start to its first run's
result, and the median CPU time of the process and all it started (the fork server's children
included: this process is their subreaper, Linux only), and the ratio of the two ways.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STARTED = time.perf_counter()  # the child's start, before its imports
PR_SET_CHILD_SUBREAPER = 36
WAYS = ("spawn", "forkserver")
SHORT_LEVELING = """
[scenario]
name = "short_leveling"
description = "the leveling's first 1.5 s, the bucket's pitch given at the key points"

[run]
macro_step_s = 0.001
output_interval_s = 0.01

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


def child(way: str, workers: int, scenario: Path) -> None:
    """One start; prints the seconds from this process's start to the first run's result."""
    from distributed import Client, LocalCluster, as_completed

    from cosim.engine import make_bundle, run_one
    from cosim.sweep import _local_cluster, _warm_up

    bundle = make_bundle(scenario)
    with _local_cluster(LocalCluster, workers, way) as cluster, Client(cluster) as client:
        client.run(_warm_up)
        shipped = client.scatter(bundle, broadcast=True, hash=True)
        futures = [client.submit(run_one, shipped, {"controller.boom.ap": 5.0 + 0.1 * i}, pure=False)
                   for i in range(workers)]
        first = None
        for future in as_completed(futures):
            assert future.result().status == "ok"
            first = first or time.perf_counter() - STARTED
    print(first)


def measure(way: str, workers: int, scenario: Path) -> tuple[float, float]:
    """(seconds to the first run, CPU seconds of the start's processes)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = subprocess.run([sys.executable, __file__, "--child", way, "--workers", str(workers), str(scenario)],
                            capture_output=True, text=True, check=True)
    while True:  # the fork server and its children, orphaned when the start's process ended
        try:
            os.wait()
        except ChildProcessError:
            break
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return float(result.stdout.split()[-1]), cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--child", choices=WAYS, help=argparse.SUPPRESS)
    parser.add_argument("scenario", type=Path, nargs="?", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.workers, args.scenario)
        return
    if ctypes.CDLL(None).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise OSError("prctl(PR_SET_CHILD_SUBREAPER) failed: the fork server's CPU would go uncounted")
    with tempfile.TemporaryDirectory() as directory:
        scenario = Path(directory) / "short_leveling.toml"
        scenario.write_text(SHORT_LEVELING, encoding="utf-8")
        results: dict[str, list[tuple[float, float]]] = {way: [] for way in WAYS}
        for _ in range(args.rounds):
            for way in WAYS:
                results[way].append(measure(way, args.workers, scenario))
    print(f"a sweep's start on {args.workers} local workers, median of {args.rounds}:")
    medians = {}
    for way in WAYS:
        first = statistics.median(r[0] for r in results[way])
        cpu = statistics.median(r[1] for r in results[way])
        medians[way] = (first, cpu)
        print(f"  {way:10s} first run after {first:5.2f} s, CPU {cpu:5.2f} s "
              f"(all: {', '.join(f'{r[1]:.2f}' for r in results[way])})")
    print(f"  forkserver / spawn: first run {medians['forkserver'][0] / medians['spawn'][0]:.2f}, "
          f"CPU {medians['forkserver'][1] / medians['spawn'][1]:.2f}")


if __name__ == "__main__":
    main()
