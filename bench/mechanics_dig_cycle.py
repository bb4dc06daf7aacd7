"""Mechanics FMU on the dig cycle: cost per 1 ms macro step of this build, against a baseline build
of the same FMU in the same run, both replaying the inputs the master gave the Mechanics.

    .venv/bin/python bench/mechanics_dig_cycle.py --baseline OTHER/Mechanics.fmu [--repeats 5]

The coupled dig cycle (scenarios/dig_cycle.toml, its [run] settings at 1 ms) runs once with this
build; the master's coupling history holds every value and rate given to the Mechanics at every
macro step. Each build then replays them alone (fmi2SetReal, fmi2SetRealInputDerivatives for the
ramped links, fmi2DoStep) from the master's initialization; the two builds alternate, best of
--repeats. Reported: us per doStep (wall median and mean, CPU median), the ratios to the baseline, the integrator's
steps, rejections and evaluations per macro step, and the largest tip distance between the two
replays per phase, so that a faster build shows at once whether it still computes the same motion.
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import time
from pathlib import Path

import numpy as np
from fmpy.fmi2 import FMU2Slave
from numpy.typing import NDArray

import cosim.master
from cosim.master import CoSimulation, Settings
from cosim.planning import Plan, plan_scenario
from cosim.project import ROOT
from cosim.run import checked_parameters
from cosim.scenario import Scenario, load_scenario
from cosim.system import System, load_system

STEP = 1e-3
PHASES = ("telescope", "position", "dig", "lift", "swing", "dump", "return")  # 5 s each (the scenario)
COUNTERS = ("solver.accepted_steps", "solver.rejected_steps", "solver.evaluations")
TIP = ("tip.x", "tip.y", "tip.z")


class Recorded:
    """What the master gave the Mechanics at every macro step: input names, values, rates."""

    def __init__(self, names: list[str], ramped: list[bool], values: NDArray[np.float64], rates: NDArray[np.float64]):
        self.names, self.ramped, self.values, self.rates = names, ramped, values, rates


def settings_at_1_ms(scenario: Scenario) -> Settings:
    run = scenario.run
    return Settings(STEP, run.algorithm, run.output_interval, run.extrapolation, run.tolerance, run.interpolation)


def record_inputs(scenario: Scenario, plan: Plan, system: System, parameters: dict[str, float]) -> Recorded:
    """The coupled run, with the StepLoop's history and slopes kept (the master drops them)."""
    kept: list[tuple] = []
    original = cosim.master.StepLoop

    class Keeping(original):  # type: ignore[misc, valid-type]
        def __init__(self, stages, lagging, jacobi, extrapolate, weights, start, step, history, slopes=None,
                     ramped=lambda link: False):
            super().__init__(stages, lagging, jacobi, extrapolate, weights, start, step, history, slopes, ramped)
            kept.append((stages, history, slopes, ramped))

    cosim.master.StepLoop = Keeping
    simulation = CoSimulation(system, plan, settings_at_1_ms(scenario), parameters)
    try:
        simulation.run()
    finally:
        cosim.master.StepLoop = original
        simulation.free()
    stages, history, slopes, ramped = kept[0]
    names: list[str] = []
    columns: list[int] = []
    ramps: list[bool] = []
    for instance, links in stages:
        if instance.name != "mechanics":
            continue
        for link in links:
            for i, name in enumerate(link.names):
                names.append(name.split(".", 1)[1])
                columns.append(link.offset + i)
                ramps.append(slopes is not None and bool(ramped(link)))
    rates = slopes[:, columns] if slopes is not None else np.zeros((history.shape[0], len(columns)))
    return Recorded(names, ramps, history[:, columns].copy(), rates.copy())


def replay(system: System, plan: Plan, scenario: Scenario, parameters: dict[str, float], recorded: Recorded
           ) -> tuple[list[float], list[float], NDArray[np.float64], list[float]]:
    """The Mechanics alone from the master's initialization: doStep wall and CPU times, tip path,
    counters."""
    simulation = CoSimulation(system, plan, settings_at_1_ms(scenario), parameters)
    try:
        instance = simulation.instances["mechanics"]
        description = instance.description
        fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(instance.unpacked),
                        modelIdentifier=description.coSimulation.modelIdentifier, instanceName=instance.name)
        fmu.component = instance.component
        vr = {name: v.valueReference for name, v in instance.variables.items()}
        inputs = (ctypes.c_uint * len(recorded.names))(*(vr[n] for n in recorded.names))
        ramped = [vr[n] for n, r in zip(recorded.names, recorded.ramped) if r]
        ramped_refs = (ctypes.c_uint * max(1, len(ramped)))(*ramped)
        ramped_columns = [i for i, r in enumerate(recorded.ramped) if r]
        orders = (ctypes.c_int * max(1, len(ramped)))(*([1] * len(ramped)))
        tip_refs = (ctypes.c_uint * 3)(*(vr[n] for n in TIP))
        tip_values = (ctypes.c_double * 3)()
        dll, component = fmu.dll, fmu.component
        set_real, set_rates, do_step, get_real = (dll.fmi2SetReal, dll.fmi2SetRealInputDerivatives,
                                                  dll.fmi2DoStep, dll.fmi2GetReal)
        steps = recorded.values.shape[0] - 1
        values = [(ctypes.c_double * len(recorded.names))(*row) for row in recorded.values[:steps]]
        rates = [(ctypes.c_double * max(1, len(ramped)))(*row[ramped_columns]) for row in recorded.rates[:steps]]
        times, cpu_times, path = [], [], np.zeros((steps, 3))
        clock, cpu_clock = time.perf_counter, time.thread_time
        t0 = float(plan.time[0])
        for k in range(steps):
            set_real(component, inputs, len(recorded.names), values[k])
            if ramped:
                set_rates(component, ramped_refs, len(ramped), orders, rates[k])
            start, cpu_start = clock(), cpu_clock()
            status = do_step(component, ctypes.c_double(t0 + k * STEP), ctypes.c_double(STEP), 1)
            cpu_times.append(cpu_clock() - cpu_start)
            times.append(clock() - start)
            if status != 0:
                raise RuntimeError(f"fmi2DoStep returned {status} at step {k}")
            get_real(component, tip_refs, 3, tip_values)
            path[k] = tip_values[:]
        counters = fmu.getReal([vr[n] for n in COUNTERS])
        return times, cpu_times, path, counters
    finally:
        simulation.free()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the Mechanics.fmu to compare against")
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    plan = plan_scenario(scenario)
    systems = {"this build": load_system(), "baseline": load_system(sources={"mechanics": args.baseline})}
    parameters = checked_parameters(scenario, systems["this build"], [])
    recorded = record_inputs(scenario, plan, systems["this build"], parameters)
    steps = recorded.values.shape[0] - 1
    best: dict[str, tuple[float, float, float]] = {}
    paths: dict[str, NDArray[np.float64]] = {}
    counts: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        for label in ("baseline", "this build"):  # alternating: both see the same load on the machine
            times, cpu_times, path, counters = replay(systems[label], plan, scenario, parameters, recorded)
            row = (statistics.median(times), statistics.mean(times), statistics.median(cpu_times))
            best[label] = (min(row[0], best[label][0]), min(row[1], best[label][1]),
                           min(row[2], best[label][2])) if label in best else row
            paths[label], counts[label] = path, counters
    print(f"{scenario.name}: the Mechanics alone, replaying the master's inputs, {steps} macro steps of 1 ms, "
          f"best of {args.repeats} (alternating)")
    print(f"  {'build':<14}{'wall median':>12}{'mean':>8}{'ratio':>7}{'CPU median':>12}{'ratio':>7}"
          f"{'steps':>7}{'rej.':>7}{'evals':>7}")
    for label in ("baseline", "this build"):
        median, mean, cpu = best[label]
        accepted, rejected, evaluations = counts[label]
        print(f"  {label:<14}{median * 1e6:>12.2f}{mean * 1e6:>8.2f}{median / best['baseline'][0]:>7.3f}"
              f"{cpu * 1e6:>12.2f}{cpu / best['baseline'][2]:>7.3f}"
              f"{accepted / steps:>7.3f}{rejected / steps:>7.3f}{evaluations / steps:>7.2f}")
    print("  us per doStep, each the best of the repeats; CPU: the thread's (steadier than the wall clock on a "
          "loaded machine); steps, rej., evals: the integrator's accepted and rejected steps and evaluations "
          "of the right-hand side per macro step")
    distance = np.linalg.norm(paths["this build"] - paths["baseline"], axis=1)
    per_phase = int(round(5.0 / STEP))
    print("largest tip distance between the two replays per phase, mm: " + "  ".join(
        f"{name} {np.max(distance[i * per_phase:(i + 1) * per_phase]) * 1e3:.2g}"
        for i, name in enumerate(PHASES) if i * per_phase < steps))


if __name__ == "__main__":
    main()
