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
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.dynamics import default as dynamics
from cosim import kinematics as kin

FMUS = Path(__file__).resolve().parent.parent / "build" / "fmus"
CYLINDERS = ("boom", "arm", "tele", "bucket")
STEP = 1e-3


def instance(name: str) -> tuple[FMU2Slave, dict[str, int]]:
    path = FMUS / f"{name}.fmu"
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=name, instanceName="bench")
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
                  "soil.profile_z[0]": -50.0 if soil_depth is None else -0.7 + soil_depth}
    return profile, parameters


def time_steps(name: str, profile: np.ndarray, pose: dict[str, float] | None) -> tuple[list[float], FMU2Slave, dict]:
    fmu, vr = instance(name)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if pose:
        fmu.setReal([vr[k] for k in pose], list(pose.values()))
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
    for label, depth in (("no soil", None), ("tip starting 0.25 m deep in sandy loam", 0.25)):
        profile, parameters = force_profile(args.seconds, depth)
        steps = len(profile)
        rows = []
        for _ in range(args.repeats):
            base, controller, _ = time_steps("Controller", profile, None)
            controller.terminate()
            controller.freeInstance()
            mech, mechanics, vr = time_steps("Mechanics", profile, parameters)
            rows.append((statistics.median(base), statistics.median(mech), statistics.mean(mech)))
        counters = dict(zip(("accepted", "rejected", "evaluations", "loss"),
                            mechanics.getReal([vr["solver.accepted_steps"], vr["solver.rejected_steps"],
                                               vr["solver.evaluations"], vr["energy.soil_loss"]])))
        mechanics.terminate()
        mechanics.freeInstance()
        base, mech, mean = (min(r[i] for r in rows) for i in range(3))
        print(f"{label}: {steps} communication steps of {STEP * 1e3:g} ms, best of {args.repeats} runs")
        print(f"  {'':<34}{'us/step':>10}{'ratio':>8}")
        print(f"  {'baseline: Controller.fmu loop':<34}{base * 1e6:>10.2f}{1.0:>8.2f}")
        print(f"  {'Mechanics.fmu loop, median':<34}{mech * 1e6:>10.2f}{mech / base:>8.2f}")
        print(f"  {'Mechanics.fmu loop, mean':<34}{mean * 1e6:>10.2f}{mean / base:>8.2f}")
        print(f"  {'Mechanics itself (median - base)':<34}{(mech - base) * 1e6:>10.2f}")
        print(f"  integrator: {counters['accepted'] / steps:.2f} accepted, {counters['rejected'] / steps:.2f} rejected "
              f"steps, {counters['evaluations'] / steps:.1f} evaluations per communication step; "
              f"soil work {counters['loss'] / 1e3:.1f} kJ")


if __name__ == "__main__":
    main()
