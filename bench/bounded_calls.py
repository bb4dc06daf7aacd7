"""Bounded calls (issue 16, item 2): the longest single FMI call of each FMU under the arguments
that make it work hardest, with its status and the FMU's logged reason.

    .venv/bin/python bench/bounded_calls.py [--repeats 3]

Every FMI call must end within 1 s whatever its arguments. The cases: communication steps of
1e6 s and 1e300 s, the Controller's smallest sample time, inputs and parameters that make the
integrators crawl (the smallest tolerance, a valve slammed open, absurd masses); a case whose
parameters the FMU refuses at initialization is reported as such. For the budgets' figures
(fmu_fmi2.c MAX_TIME_EVENTS_PER_STEP, the integrators' max_steps in mechanics.c and
hydraulics_fmu.c) the cost per unit of work is printed too: the worst call's time over the
number of time events or attempted integrator steps its refusal names. The tests assert the
refusals (tests/test_bounded_calls.py); only this script times them.
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from fmpy.fmi1 import FMICallException

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fmu_helpers import Instance  # noqa: E402  (each FMU unpacked once, removed at exit)


@dataclass
class Case:
    fmu: str
    label: str
    step: float
    parameters: dict[str, float] = field(default_factory=dict)
    inputs: dict[str, float] = field(default_factory=dict)
    tolerance: float | None = None


CASES = [
    Case("Controller", "step 1e6 s", 1e6),
    Case("Controller", "step 1e300 s", 1e300),
    Case("Controller", "sample_time 1e-4 s, step 1 s (1e4 samples)", 1.0, {"sample_time": 1e-4}),
    Case("Controller", "sample_time 1e-4 s, step 1e6 s", 1e6, {"sample_time": 1e-4}),
    Case("Hydraulics", "step 1e6 s, valves open", 1e6, inputs={"boom.command": 1.0, "arm.command": -1.0}),
    Case("Hydraulics", "step 1e300 s", 1e300),
    Case("Hydraulics", "boom.velocity 1e300 m/s", 1e-3, inputs={"boom.velocity": 1e300}),
    Case("Hydraulics", "tolerance 1e-15, valves open, step 10 s", 10.0,
         inputs={"boom.command": 1.0, "arm.command": -1.0}, tolerance=1e-15),
    Case("Mechanics", "step 1e6 s", 1e6),
    Case("Mechanics", "step 1e300 s", 1e300),
    Case("Mechanics", "solver.relative_tolerance 1e-12, step 2 s", 2.0,
         {"solver.relative_tolerance": 1e-12}),
    Case("Mechanics", "tolerance 1e-15, step 2 s", 2.0, tolerance=1e-15),
    Case("Mechanics", "tele.cylinder_mass 1e300 kg", 1e-3, {"tele.cylinder_mass": 1e300}),
    Case("Mechanics", "inner_arm.mass 1e300 kg", 1e-3, {"inner_arm.mass": 1e300}),
    Case("Mechanics", "end_stop.penetration 5e-324 m", 1e-3, {"end_stop.penetration": 5e-324}),
]


def timed(calls: list[tuple[str, float, int]], name: str, call, *args):
    """Run one FMI call, note (name, seconds, status); its result or None when refused."""
    start = time.perf_counter()
    status, result = 0, None
    try:
        result = call(*args)
    except FMICallException as error:
        status = error.status
    calls.append((name, time.perf_counter() - start, status))
    return result


def run(case: Case) -> tuple[list[tuple[str, float, int]], str]:
    inst = Instance(case.fmu)
    calls: list[tuple[str, float, int]] = []
    try:
        timed(calls, "setupExperiment", inst.fmu.setupExperiment, case.tolerance, 0.0)
        timed(calls, "enterInitializationMode", inst.fmu.enterInitializationMode)
        if case.parameters:
            timed(calls, "setReal (parameters)", inst.set_named, case.parameters)
        timed(calls, "exitInitializationMode", inst.fmu.exitInitializationMode)
        if calls[-1][2] != 0:
            return calls, "refused at initialization: " + inst.errors().splitlines()[-1]
        if case.inputs:
            timed(calls, "setReal (inputs)", inst.set_named, case.inputs)
        timed(calls, "doStep", inst.fmu.doStep, 0.0, case.step)
        reals = [v.valueReference for v in inst.md.modelVariables if v.type == "Real"]
        timed(calls, "getReal (all)", inst.fmu.getReal, reals)
        return calls, inst.errors().splitlines()[-1] if inst.errors() else ""
    finally:
        inst.free()


def work_units(reason: str) -> int | None:
    """The number of events or integrator steps a refusal names ("more than 5000 ...")."""
    found = re.search(r"more than (\d+) (time events|integrator steps)|TR-BDF2: (\d+) steps", reason)
    if found is None:
        return None
    return int(found.group(1) or found.group(3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    status_names = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
    print(f"longest single FMI call per case, best of {args.repeats} runs")
    print(f"  {'FMU':<11}{'case':<60}{'call':<24}{'ms':>9}{'status':>9}{'us/unit':>9}")
    worst = 0.0
    for case in CASES:
        best = None
        for _ in range(args.repeats):
            calls, reason = run(case)
            name, seconds, status = max(calls, key=lambda c: c[1])
            best = (name, seconds, status, reason) if best is None or seconds < best[1] else best
        name, seconds, status, reason = best
        worst = max(worst, seconds)
        units = work_units(reason)
        per_unit = f"{seconds / units * 1e6:9.2f}" if units else f"{'':>9}"
        print(f"  {case.fmu:<11}{case.label:<60}{name:<24}{seconds * 1e3:>9.2f}{status_names[status]:>9}{per_unit}")
        if reason:
            print(f"  {'':<11}{reason[:150]}")
    print(f"longest call of all: {worst * 1e3:.1f} ms (bound: 1000 ms)")


if __name__ == "__main__":
    main()
