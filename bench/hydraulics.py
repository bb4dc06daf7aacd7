"""Hydraulics FMU: accuracy and cost per 1 ms macro step of its integrator, measured side by side
in one run, on a 35 s valve-command profile (the dig cycle's seven phases) with loads in the loop.

    .venv/bin/python bench/hydraulics.py [--duration 35] [--repeats 3]

1. The FMU through FMPy (Co-Simulation, TR-BDF2 inside fmi2DoStep, default tolerance), the loads
   of tests/test_hydraulics_reference.py closing the loop: cost per fmi2DoStep as a master sees it
   (Python call included). Its inputs are recorded.
2. The reference: the recorded inputs replayed through Model Exchange, CVODE (scikits.odes)
   at rtol 1e-10 on every macro step.
3. The C host build/bin/hydraulics_step_bench (same equations, same recorded inputs, no FMI or
   Python in the timing): TR-BDF2 at several tolerances, and SUNDIALS CVODE linked statically
   (BDF, dense, restarted at every macro step since the inputs jump there) with a
   difference-quotient or the model's analytic Jacobian.

Error: over every chamber, pump and swing pressure, the pump flow, the forces, the torque and the
pump energy, the largest max_t |x - x_ref| / max_t |x_ref|. Cost: median, 99th percentile and
maximum over the macro steps (best of --repeats runs for the C host).
"""
from __future__ import annotations

import argparse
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


def run_host(method: str, rtol: float, inputs: Path, steps: int, repeats: int):
    """(outputs (K+1, n), step seconds of the fastest repeat, the host's counters line)."""
    best = None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.bin"
        for _ in range(repeats):
            done = subprocess.run([str(HOST), method, repr(rtol), str(inputs), str(out), *harness.COMPARED],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                raise SystemExit(f"{HOST.name} {method} {rtol:g} failed: {done.stderr.strip()}")
            data = np.fromfile(out, dtype=np.float64)
            seconds = data[:steps]
            outputs = data[steps:].reshape(steps + 1, len(harness.COMPARED))
            if best is None or np.median(seconds) < np.median(best[1]):
                best = (outputs, seconds, done.stdout.strip())
    return best


def row(label: str, seconds: np.ndarray, errors: dict[str, float], counters: str = "") -> str:
    us = 1e6 * seconds
    worst = max(errors, key=errors.get)
    return (f"{label:<34} {np.median(us):8.2f} {np.percentile(us, 99):8.2f} {us.max():9.1f}   "
            f"{errors[worst]:8.1e} ({worst})  {counters}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=35.0, help="s of the profile (default 35)")
    parser.add_argument("--repeats", type=int, default=3, help="C host runs per method, the fastest kept")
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
        for method, tolerances in (("trbdf2", (1e-3, 1e-4, 1e-5, 1e-6)),
                                   ("cvode-dq", (1e-4, 1e-5, 1e-6)),
                                   ("cvode-jac", (1e-4, 1e-5, 1e-6)),
                                   ("cvode-keep", (1e-4, 1e-5, 1e-6))):
            for rtol in tolerances:
                outputs, seconds, counters = run_host(method, rtol, inputs, steps, args.repeats)
                replayed = harness.Run(run.times, run.commands, run.lengths, run.velocities, run.swing_speeds,
                                       outputs, seconds, run.start)
                errors = harness.relative_errors(replayed, reference)
                results[(method, rtol)] = (np.median(seconds), max(errors.values()))
                per_step = " ".join(f"{name} {int(value) / steps:.2f}" for name, value in
                                    zip(counters.split()[::2], counters.split()[1::2]))
                print(row(f"C host {method} rtol {rtol:g}", seconds, errors, f"per macro step: {per_step}"))
    own, error = results[("trbdf2", 1e-4)]
    cheapest = min(((cost, key) for key, (cost, err) in results.items() if key[0] != "trbdf2" and err <= error),
                   default=None)
    print(f"\nTR-BDF2 at the FMU's default 1e-4: {1e6 * own:.2f} us per macro step, error {error:.1e};"
          f" budget {BUDGET_US:g} us")
    print(f"cheapest CVODE at least as accurate: {cheapest[1][0]} rtol {cheapest[1][1]:g}, "
          f"{1e6 * cheapest[0]:.2f} us ({cheapest[0] / own:.1f} x)" if cheapest else "no CVODE run is as accurate")


if __name__ == "__main__":
    main()
