"""Mechanics FMU: CPU cost per 1 ms communication step, measured side by side with a baseline.

    .venv/bin/python bench/mechanics.py [--seconds 35] [--repeats 3]

Drives Mechanics.fmu through FMPy's FMU2Slave for a 35 s profile of cylinder forces (the static
holding forces of a pose near the leveling line plus slow sinusoids), once without soil and once
with the tip starting in the ground, and times every doStep with its setReal. The baseline is the same
loop over Controller.fmu, whose step does almost nothing: the difference is what the mechanics
itself costs. Prints medians per step, the ratio to the baseline, and the integrator's work.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from fmpy.fmi2 import FMU2Slave

from cosim.dynamics import default as dynamics
from cosim import kinematics as kin
from cosim.machine import CYLINDERS

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fmu_helpers import extracted, model_description  # noqa: E402  (each FMU unpacked once, removed at exit)

STEP = 1e-3


def instance(name: str) -> tuple[FMU2Slave, dict[str, int]]:
    md = model_description(name)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(extracted(name)), modelIdentifier=name, instanceName="bench")
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def force_profile(seconds: float, soil_depth: float | None) -> tuple[np.ndarray, dict[str, float]]:
    """(steps, 5) swing torque and forces, and the parameters: the initial pose (tip 0.3 m above
    the leveling line's start) and a ground `soil_depth` above the tip's start (None: no soil)."""
    q = kin.inverse(7.0, 0.0, -0.7, np.radians(-110.0), 2.64)
    lengths = kin.joints_to_cylinders(q)
    hold = dynamics().holding_forces(q, 0.0)
    t = np.arange(int(round(seconds / STEP))) * STEP
    amplitude = np.array([1.5e4, 1.5e4, 1.0e4, 5e3, 3e3])
    frequency = np.array([0.05, 0.11, 0.07, 0.05, 0.13])
    profile = hold + amplitude * np.sin(2 * np.pi * frequency * t[:, None])
    parameters = {"initial.swing_angle": 0.0,
                  **{f"initial.{c}.length": float(lengths[i + 1]) for i, c in enumerate(CYLINDERS)},
                  "soil.profile_z[0]": -10.0 if soil_depth is None else -0.7 + soil_depth}
    return profile, parameters


def time_steps(name: str, profile: np.ndarray, pose: dict[str, float] | None, method: int = 0
               ) -> tuple[list[float], FMU2Slave, dict]:
    fmu, vr = instance(name)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if pose:
        fmu.setReal([vr[k] for k in pose], list(pose.values()))
        fmu.setInteger([vr["solver.method"]], [method])
    fmu.exitInitializationMode()
    inputs = ([vr["swing.torque"]] + [vr[f"{c}.force"] for c in CYLINDERS]) if pose else \
        [vr["swing.reference"]] + [vr[f"{c}.reference"] for c in CYLINDERS]
    times, t = [], 0.0
    clock = time.perf_counter
    for row in profile:
        values = [float(row[0])] + [float(v) for v in row[1:]] if pose else [0.0] * 5
        start = clock()
        fmu.setReal(inputs, values)
        fmu.doStep(t, STEP)
        times.append(clock() - start)
        t += STEP
    return times, fmu, vr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=35.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"communication step {STEP * 1e3:g} ms, {args.seconds:g} s profiles, best of {args.repeats} runs; "
          "us per step: median (mean)")
    print(f"  {'case':<44}{'loop':>16}{'ratio':>7}{'itself':>9}{'steps':>7}{'rej.':>6}{'evals':>7}")
    for label, depth in (("no soil", None), ("tip starting 0.25 m deep in sandy loam", 0.25)):
        profile, parameters = force_profile(args.seconds, depth)
        steps = len(profile)
        base = min(statistics.median(time_steps("Controller", profile, None)[0]) for _ in range(args.repeats))
        print(f"  {'baseline: Controller.fmu loop':<44}{base * 1e6:>9.2f}{'':>7}{1.0:>7.2f}")
        for method, name in ((0, "Bogacki-Shampine 3(2)"), (1, "Dormand-Prince 5(4)")):
            best = None
            for _ in range(args.repeats):
                times, fmu, vr = time_steps("Mechanics", profile, parameters, method)
                counters = fmu.getReal([vr["solver.accepted_steps"], vr["solver.rejected_steps"],
                                        vr["solver.evaluations"]])
                fmu.terminate()
                fmu.freeInstance()
                row = (statistics.median(times), statistics.mean(times), counters)
                best = row if best is None or row[0] < best[0] else best
            median, mean, (accepted, rejected, evaluations) = best
            print(f"  {label + ', ' + name:<44}{median * 1e6:>9.2f} ({mean * 1e6:>5.1f}){median / base:>7.2f}"
                  f"{(median - base) * 1e6:>9.2f}{accepted / steps:>7.2f}{rejected / steps:>6.2f}"
                  f"{evaluations / steps:>7.1f}")
    print("itself: the Mechanics loop's median minus the baseline's; steps, rejected steps and evaluations of "
          "the equations per communication step")
    print_accuracy(args.seconds)


def tip_path(profile: np.ndarray, parameters: dict[str, float], method: int, tolerance: float) -> np.ndarray:
    fmu, vr = instance("Mechanics")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[k] for k in parameters] + [vr["solver.relative_tolerance"]],
                list(parameters.values()) + [tolerance])
    fmu.setInteger([vr["solver.method"]], [method])
    fmu.exitInitializationMode()
    inputs = [vr["swing.torque"]] + [vr[f"{c}.force"] for c in CYLINDERS]
    outputs = [vr["tip.x"], vr["tip.y"], vr["tip.z"]]
    path, t = [], 0.0
    for row in profile:
        fmu.setReal(inputs, [float(v) for v in row])
        fmu.doStep(t, STEP)
        t += STEP
        path.append(fmu.getReal(outputs))
    fmu.terminate()
    fmu.freeInstance()
    return np.array(path)


def print_accuracy(seconds: float) -> None:
    """Tip path of each method at the default tolerance against Dormand-Prince at 1e-12."""
    print(f"\naccuracy: largest tip distance from a Dormand-Prince 5(4) run at tolerance 1e-12, {seconds:g} s")
    for label, depth in (("no soil", None), ("tip in sandy loam", 0.25)):
        profile, parameters = force_profile(seconds, depth)
        reference = tip_path(profile, parameters, 1, 1e-12)
        for method, name in ((0, "Bogacki-Shampine 3(2)"), (1, "Dormand-Prince 5(4)")):
            error = np.max(np.linalg.norm(tip_path(profile, parameters, method, 1e-6) - reference, axis=1))
            print(f"  {label + ', ' + name:<44}{error * 1e3:>10.4f} mm")

if __name__ == "__main__":
    main()
