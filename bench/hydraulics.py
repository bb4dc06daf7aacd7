"""Hydraulics FMU: accuracy and cost per 1 ms macro step of its integrator, measured side by side
in one run, on a 35 s valve-command profile (the dig cycle's seven phases) with loads in the loop.

    .venv/bin/python bench/hydraulics.py [--duration 35] [--repeats 3] [--baseline BIN] [--no-cvode]

1. The FMU through FMPy (Co-Simulation, TR-BDF2 inside fmi2DoStep, default tolerance), the loads
   of tests/test_hydraulics_reference.py closing the loop: cost per fmi2DoStep as a master sees it
   (Python call included). Its inputs are recorded.
2. The reference: the recorded inputs replayed through Model Exchange, CVODE (scikits.odes)
   at rtol 1e-10 on every macro step.
3. The C host build/bin/hydraulics_step_bench (same equations, same recorded inputs, no FMI or
   Python in the timing): TR-BDF2 at several tolerances, and SUNDIALS CVODE linked statically
   (BDF, dense, restarted at every macro step since the inputs jump there) with a
   difference-quotient or the model's analytic Jacobian.

4. With --baseline, another build of the C host (an earlier commit's, e.g. from a `git worktree`
   of it): the TR-BDF2 rows of both, runs interleaved, their cost as a ratio (current / baseline)
   and whether their outputs agree bit for bit; with valgrind installed also the instructions per
   macro step of the FMU's advance() and of its parts (callgrind, the first 10 s: a count the load
   of other jobs does not disturb).

Error: over every chamber, pump and swing pressure, the pump flow, the forces, the torque and the
pump energy, the largest max_t |x - x_ref| / max_t |x_ref|. Cost: median, 99th percentile and
maximum over the macro steps (best of --repeats runs for the C host). Counters per macro step:
TR-BDF2 steps, rejected steps, Newton failures, rate evaluations (rhs: the Newton iterations),
Jacobian evaluations with factorisations, and the nonzeros of the LU factors.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import test_hydraulics_reference as harness  # noqa: E402  (the profile, loads and reference)

HOST = ROOT / "build" / "bin" / "hydraulics_step_bench"
BUDGET_US = 30.0


def write_inputs(run: harness.Run, path: Path) -> None:
    dt = run.times[1] - run.times[0]
    rows = np.column_stack([run.commands, run.lengths, run.velocities, run.swing_speeds])
    with open(path, "w") as handle:
        handle.write(f"{float(dt)!r} {len(rows)}\n")
        handle.write(" ".join(f"{k}={float(v)!r}" for k, v in run.start.items()) + "\n")
        np.savetxt(handle, rows, fmt="%.17g")


def host_once(host: Path, method: str, rtol: float, inputs: Path, steps: int):
    """One run of a C host: (outputs (K+1, n), step seconds, its counters line)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.bin"
        done = subprocess.run([str(host), method, repr(rtol), str(inputs), str(out), *harness.COMPARED],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{host} {method} {rtol:g} failed: {done.stderr.strip()}")
        data = np.fromfile(out, dtype=np.float64)
    return data[steps:].reshape(steps + 1, len(harness.COMPARED)), data[:steps], done.stdout.strip()


def run_host(method: str, rtol: float, inputs: Path, steps: int, repeats: int, host: Path = HOST):
    """(outputs (K+1, n), step seconds of the fastest repeat, the host's counters line)."""
    runs = [host_once(host, method, rtol, inputs, steps) for _ in range(repeats)]
    return min(runs, key=lambda r: np.median(r[1]))


def per_macro_step(counters: str, steps: int) -> str:
    words = counters.split()
    return " ".join(f"{name} {int(value) / steps:.2f}" for name, value in zip(words[::2], words[1::2]))


# The FMU's advance() and the parts callgrind reports it by (inlined helpers count with their caller).
PARTS = ("advance", "trbdf2_integrate", "newton", "rates", "factor", "solve", "circuit", "evaluate")


def instructions(host: Path, inputs: Path, seconds: float) -> dict[str, float] | None:
    """Instructions per macro step of PARTS (inclusive) over the first `seconds` of the inputs, by
    callgrind; None without valgrind."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        return None
    lines = inputs.read_text().splitlines()
    dt = float(lines[0].split()[0])
    steps = min(int(round(seconds / dt)), len(lines) - 2)
    with tempfile.TemporaryDirectory() as tmp:
        short, profile = Path(tmp) / "inputs.txt", Path(tmp) / "callgrind.out"
        short.write_text("\n".join([f"{dt!r} {steps}", lines[1], *lines[2:2 + steps]]) + "\n")
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={profile}", str(host), "trbdf2-profile",
                        "1e-4", str(short), str(Path(tmp) / "out.bin"), "boom.force"],
                       capture_output=True, check=True)
        report = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(profile)], capture_output=True,
                                text=True, check=True).stdout
    counts = {}
    for line in report.splitlines():
        fields = line.split()
        if len(fields) >= 3 and fields[0].replace(",", "").isdigit():
            name = fields[-2].split(":")[-1] if fields[-1].startswith("[") else fields[-1].split(":")[-1]
            if name in PARTS and name not in counts:
                counts[name] = int(fields[0].replace(",", "")) / steps
    return counts


def compare_baseline(baseline: Path, inputs: Path, steps: int, repeats: int, reference: np.ndarray | None,
                     run: harness.Run) -> None:
    """The TR-BDF2 rows of this build and of the baseline's, interleaved; their ratio."""
    print(f"\nagainst the baseline {baseline} (runs interleaved, best of {repeats} each)")
    print(f"{'TR-BDF2 rtol':<14} {'median now':>10} {'baseline':>9} {'ratio':>6}   outputs   counters now / baseline")
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6):
        now, before = [], []
        for _ in range(repeats):
            now.append(host_once(HOST, "trbdf2", rtol, inputs, steps))
            before.append(host_once(baseline, "trbdf2", rtol, inputs, steps))
        now_best = min(now, key=lambda r: np.median(r[1]))
        before_best = min(before, key=lambda r: np.median(r[1]))
        same = np.array_equal(now_best[0], before_best[0])
        if same:
            agreement = "identical"
        else:
            scale = np.maximum(np.max(np.abs(before_best[0]), axis=0), 1e-300)
            agreement = f"differ {np.max(np.max(np.abs(now_best[0] - before_best[0]), axis=0) / scale):.1e}"
        ratio = np.median(now_best[1]) / np.median(before_best[1])
        print(f"{rtol:<14g} {1e6 * np.median(now_best[1]):10.2f} {1e6 * np.median(before_best[1]):9.2f} "
              f"{ratio:6.2f}   {agreement:<9} {per_macro_step(now_best[2], steps)} / "
              f"{per_macro_step(before_best[2], steps)}")
        if reference is not None and not same:
            for label, best in (("now", now_best), ("baseline", before_best)):
                replayed = harness.Run(run.times, run.commands, run.lengths, run.velocities, run.swing_speeds,
                                       best[0], best[1], run.start)
                errors = harness.relative_errors(replayed, reference)
                print(f"{'':<14} error {label}: {max(errors.values()):.2e}")
    counts = {label: instructions(host, inputs, 10.0) for label, host in (("now", HOST), ("baseline", baseline))}
    if counts["now"] is None:
        print("valgrind is missing: no instruction counts")
        return
    print("\ninstructions per macro step (callgrind, first 10 s, TR-BDF2 1e-4; inclusive)")
    print(f"{'part':<18} {'now':>8} {'baseline':>9} {'ratio':>6}")
    for part in PARTS:
        a, b = counts["now"].get(part), counts["baseline"].get(part)
        cells = [f"{v:.0f}" if v else "inlined" for v in (a, b)]
        print(f"{part:<18} {cells[0]:>8} {cells[1]:>9} {a / b if a and b else float('nan'):6.2f}")


def row(label: str, seconds: np.ndarray, errors: dict[str, float], counters: str = "") -> str:
    us = 1e6 * seconds
    worst = max(errors, key=errors.get)
    return (f"{label:<34} {np.median(us):8.2f} {np.percentile(us, 99):8.2f} {us.max():9.1f}   "
            f"{errors[worst]:8.1e} ({worst})  {counters}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=35.0, help="s of the profile (default 35)")
    parser.add_argument("--repeats", type=int, default=3, help="C host runs per method, the fastest kept")
    parser.add_argument("--baseline", type=Path, help="an earlier build of build/bin/hydraulics_step_bench to "
                        "compare TR-BDF2's cost and outputs with")
    parser.add_argument("--no-cvode", action="store_true", help="leave out the CVODE rows")
    args = parser.parse_args()

    print(f"profile: dig-cycle valve commands, {args.duration:g} s at 1 ms macro steps, loads in the loop")
    start = time.perf_counter()
    loads = harness.Loads(start_fraction=harness.DIG_CYCLE_START)
    run = harness.run_cs(harness.dig_cycle_commands, args.duration, loads=loads)
    fmpy_wall = time.perf_counter() - start
    steps = len(run.step_seconds)
    start = time.perf_counter()
    reference = harness.run_me_reference(run)
    reference_wall = time.perf_counter() - start
    print(f"reference: ME + CVODE rtol 1e-10, {reference_wall:.0f} s wall; FMU run {fmpy_wall:.1f} s wall\n")

    header = f"{'integrator':<34} {'median':>8} {'p99':>8} {'max':>9}   {'error':>8}"
    print("cost per macro step in microseconds; error relative to the reference (worst output)")
    print(header)
    print(row("FMU via FMPy doStep, TR-BDF2 1e-4", run.step_seconds, harness.relative_errors(run, reference)))
    if not HOST.is_file():
        print(f"\n{HOST} is missing (it needs libsundials-dev's static libraries): C host rows skipped")
        return
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "inputs.txt"
        write_inputs(run, inputs)
        results = {}
        methods = [("trbdf2", (1e-3, 1e-4, 1e-5, 1e-6))]
        if not args.no_cvode:
            methods += [("cvode-dq", (1e-4, 1e-5, 1e-6)), ("cvode-jac", (1e-4, 1e-5, 1e-6)),
                        ("cvode-keep", (1e-4, 1e-5, 1e-6))]
        for method, tolerances in methods:
            for rtol in tolerances:
                outputs, seconds, counters = run_host(method, rtol, inputs, steps, args.repeats)
                replayed = harness.Run(run.times, run.commands, run.lengths, run.velocities, run.swing_speeds,
                                       outputs, seconds, run.start)
                errors = harness.relative_errors(replayed, reference)
                results[(method, rtol)] = (np.median(seconds), max(errors.values()))
                print(row(f"C host {method} rtol {rtol:g}", seconds, errors,
                          f"per macro step: {per_macro_step(counters, steps)}"))
        if args.baseline is not None:
            compare_baseline(args.baseline, inputs, steps, args.repeats, reference, run)
    own, error = results[("trbdf2", 1e-4)]
    cheapest = min(((cost, key) for key, (cost, err) in results.items() if key[0] != "trbdf2" and err <= error),
                   default=None)
    print(f"\nTR-BDF2 at the FMU's default 1e-4: {1e6 * own:.2f} us per macro step, error {error:.1e};"
          f" budget {BUDGET_US:g} us")
    if not args.no_cvode:
        print(f"cheapest CVODE at least as accurate: {cheapest[1][0]} rtol {cheapest[1][1]:g}, "
              f"{1e6 * cheapest[0]:.2f} us ({cheapest[0] / own:.1f} x)" if cheapest else "no CVODE run is as accurate")


if __name__ == "__main__":
    main()
