"""The FMI fuzz test at length: random and directed FMI 2.0 call sequences on the built FMUs (both
interfaces, several instances, FMU states from other instances and FMUs, corrupted serialized
states, extreme values and steps), each sequence in a child process; prints the calls and
refusals per function, and every kind of failure once, shrunk to a replayable sequence.

    .venv/bin/python studies/fuzz_fmus.py [--seed 1] [--calls 100000] [--fmu Controller ...]
        [--out results/fuzz]                 # writes each shrunk failure as <fmu>_<n>.json
        [--longest-step 1]                   # no longer steps: what a known hang in them hides
    .venv/bin/python studies/fuzz_fmus.py --replay results/fuzz/Controller_1.json
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from cosim.fmi_fuzz import CHUNK_CALLS, SHRINK_REPLAYS, Report, campaign, counts_table, replay, unpack
from cosim.project import build_dir

FMUS = ["Controller", "Hydraulics", "Mechanics", "Trajectory"]


def progress(report: Report) -> None:
    if report.chunks % 20 == 0:
        print(f"  {report.fmu}: {sum(report.counts.values())} calls, {report.chunks} sequences, "
              f"{sum(report.occurrences.values())} failed", file=sys.stderr, flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", default="1", help="the campaign's seed (any string)")
    parser.add_argument("--calls", type=int, default=100_000, help="FMI calls per FMU")
    parser.add_argument("--fmu", action="append", choices=FMUS + ["FmuFrameworkTest"],
                        help="an FMU to fuzz (repeatable; default: the four of the machine)")
    parser.add_argument("--chunk", type=int, default=CHUNK_CALLS, help="calls per child process")
    parser.add_argument("--replays", type=int, default=SHRINK_REPLAYS, help="replays to shrink one failure")
    parser.add_argument("--longest-step", type=float, default=math.inf,
                        help="leave out finite steps longer than this (s), to look past a known hang")
    parser.add_argument("--out", type=Path, help="directory for the shrunk failures as JSON")
    parser.add_argument("--replay", type=Path, help="replay one failure file and say how it ends")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="fuzz_fmus_") as directory:
        fmus = unpack(FMUS + ["FmuFrameworkTest"], build_dir(), Path(directory))
        if arguments.replay:
            recorded = json.loads(arguments.replay.read_text())
            failure = replay(fmus, recorded["ops"]).failure
            print(f"recorded: {recorded['kind']} in {recorded['function']}: {recorded['message']}")
            print("replayed: " + ("no failure" if failure is None else
                                  f"{failure.kind} in {failure.function}: {failure.message}"))
            return 0 if failure is None else 1
        reports = []
        for name in arguments.fmu or FMUS:
            began = time.perf_counter()
            other = FMUS[(FMUS.index(name) + 1) % len(FMUS)] if name in FMUS else "Controller"
            reports.append(campaign(fmus, name, arguments.seed, arguments.calls, other, arguments.chunk,
                                    arguments.replays, progress=progress, longest_step=arguments.longest_step))
            print(f"{name}: {sum(reports[-1].counts.values())} calls in {reports[-1].chunks} child processes, "
                  f"{time.perf_counter() - began:.1f} s", file=sys.stderr)
        print(f"seed {arguments.seed}, {arguments.calls} calls per FMU requested\n")
        print(counts_table(reports))
        for report in reports:
            for n, failure in enumerate(report.failures, 1):
                print(f"\n{failure.describe()}\n  (this kind: {report.occurrences[failure.signature]} of "
                      f"{report.chunks} sequences)")
                if arguments.out:
                    arguments.out.mkdir(parents=True, exist_ok=True)
                    (arguments.out / f"{report.fmu}_{n}.json").write_text(failure.to_json())
    return 1 if any(r.failures for r in reports) else 0


if __name__ == "__main__":
    sys.exit(main())
