"""Co-simulation master: wall time per macro step of `cosim.master` against its floor, the C driver
(fmus/driver/driver.c: the same FMI calls with no Python), and against a plain loop over FMPy's
high-level calls (getReal/setReal with Python lists) that does the same Gauss-Seidel exchange, and
the share of the FMUs' own doStep in it, all measured in one run: the three interleaved, each
repeat running one after the other, the best of the repeats kept for each.

    .venv/bin/python bench/master.py [--scenario scenarios/leveling.toml] [--repeats 3]

Default scenario: the leveling (10 s at 1 ms macro steps) with its own parameters; the master and
the driver run with the scenario's [run] settings (algorithm, extrapolation, interpolation) at 1 ms,
as `excavator run` does.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

from fmpy.fmi2 import FMU2Slave

from cosim.driver import run_driver
from cosim.master import CoSimulation, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import simulate
from cosim.scenario import load_scenario
from cosim.system import load_system


def at_1_ms(scenario):
    return dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, macro_step=1e-3))


def master_run(scenario, plan, system) -> float:
    """`excavator run`'s co-simulation with the scenario's [run] settings, at 1 ms macro steps."""
    return simulate(at_1_ms(scenario), plan, system, scenario.parameters).wall_time


def driver_run(scenario, plan, system) -> float:
    """The C driver on the same set-up: the wall time of its loop (the span of the master's)."""
    run = at_1_ms(scenario).run
    settings = Settings(run.macro_step, run.algorithm, run.output_interval, run.extrapolation, run.tolerance,
                        run.interpolation)
    simulation = CoSimulation(system, plan, settings, scenario.parameters)
    try:
        return run_driver(simulation).loop_s
    finally:
        simulation.free()


def fmpy_view(instance) -> FMU2Slave:
    """FMPy's own class on an instance the master has initialized (same binary, same component)."""
    description = instance.description
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(instance.unpacked),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName=instance.name)
    fmu.component = instance.component
    return fmu


def plain_loop(system, plan, parameters) -> tuple[float, dict[str, float]]:
    """The same exchange with FMPy's list-based calls; returns (wall, time inside each FMU's doStep)."""
    simulation = CoSimulation(system, plan, Settings(), parameters)  # same initialisation
    try:
        fmus = {name: fmpy_view(instance) for name, instance in simulation.instances.items()}
        variables = {name: instance.variables for name, instance in simulation.instances.items()}
        links = {}
        for c in system.connections:
            if not c.at_initialization:
                links.setdefault(c.end_component, []).append(
                    (c.start_component, variables[c.start_component][c.start_variable].valueReference,
                     variables[c.end_component][c.end_variable].valueReference))
        h, multiple = 1e-3, simulation.sample_multiple
        steps = int(round((plan.time[-1] - plan.time[0]) / h))
        inside = dict.fromkeys(fmus, 0.0)
        started = time.perf_counter()
        for k in range(steps):
            t = k * h
            if k % multiple == 0:  # the sampled components' inputs first, then their steps
                for name in system.sampled:
                    for source, out_vr, in_vr in links.get(name, []):
                        fmus[name].setReal([in_vr], fmus[source].getReal([out_vr]))
                for name in system.sampled:
                    begin = time.perf_counter()
                    fmus[name].doStep(t, multiple * h)
                    inside[name] += time.perf_counter() - begin
            for name in system.coupled:  # Gauss-Seidel
                for source, out_vr, in_vr in links[name]:
                    fmus[name].setReal([in_vr], fmus[source].getReal([out_vr]))
                begin = time.perf_counter()
                fmus[name].doStep(t, h)
                inside[name] += time.perf_counter() - begin
        return time.perf_counter() - started, inside
    finally:
        simulation.free()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "leveling.toml"))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    plan = plan_scenario(scenario)
    system = load_system()
    steps = int(round((plan.time[-1] - plan.time[0]) / 1e-3))
    duration = plan.time[-1] - plan.time[0]
    extrapolation = scenario.run.extrapolation  # the scenario's own choice; the plain loop has none
    masters, drivers, plains = [], [], []
    for _ in range(args.repeats):
        masters.append(master_run(scenario, plan, system))
        drivers.append(driver_run(scenario, plan, system))
        plains.append(plain_loop(system, plan, scenario.parameters))
    master, driver = min(masters), min(drivers)
    plain, inside = min(plains, key=lambda r: r[0])
    fmus = sum(inside.values())
    print(f"{scenario.name}, {steps} macro steps of 1 ms, best of {args.repeats} (interleaved)")
    print(f"  {'':<44}{'us/step':>10}{'/ plain':>9}{'/ driver':>10}")
    print(f"  {'plain FMPy loop (lists, one value each)':<44}{plain / steps * 1e6:>10.1f}{1.0:>9.3f}")
    print(f"  {'C driver (the same FMI calls, no Python)':<44}{driver / steps * 1e6:>10.1f}{driver / plain:>9.3f}"
          f"{1.0:>10.3f}")
    name = "cosim.master" + (f", {scenario.run.algorithm}" if scenario.run.algorithm != "gauss-seidel" else "") \
        + (", linear extrapolation" if extrapolation else "") \
        + (f", interpolation {scenario.run.interpolation}" if scenario.run.interpolation != "none" else "")
    print(f"  {name:<44}{master / steps * 1e6:>10.1f}{master / plain:>9.3f}{master / driver:>10.3f}")
    for name, seconds in inside.items():
        print(f"  {'  doStep of ' + name + ' (in the plain loop)':<44}{seconds / steps * 1e6:>10.1f}"
              f"{seconds / plain:>9.3f}")
    print(f"  master beyond the C driver: {(master - driver) / steps * 1e6:.1f} us/step "
          f"({(master - driver) / master:.0%} of its wall time); beyond the FMUs' steps in the plain loop: "
          f"{max(master - fmus, 0.0) / steps * 1e6:.1f} us/step; real-time factor {duration / master:.1f}")


if __name__ == "__main__":
    main()
