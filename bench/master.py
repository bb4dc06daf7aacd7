"""Co-simulation master: wall time per macro step of `cosim.master` against its floor, the C driver
(fmus/driver/driver.c: the same FMI calls with no Python, the plan's FMU replayed from its
recorded outputs, and beside it with the plan's FMU itself), and against a plain loop over FMPy's
high-level calls (getReal/setReal with Python lists) that does the same Gauss-Seidel exchange, and
the share of the FMUs' own doStep in it, all measured in one run, interleaved: each
repeat running one after the other, the best of the repeats kept for each.

    .venv/bin/python bench/master.py [--scenario scenarios/leveling.toml] [--repeats 3]

Default scenario: the leveling (10 s at 1 ms macro steps) with its own parameters; the master and
the driver run with the scenario's [run] settings (algorithm, extrapolation, interpolation) at 1 ms,
as `excavator run` does.
"""
from __future__ import annotations

import argparse
import time

from fmpy.fmi2 import FMU2Slave

from cosim.driver import run_driver
from cosim.master import CoSimulation, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario
from cosim.system import load_system


def settings_at_1_ms(scenario) -> Settings:
    """The scenario's [run] settings (as `excavator run` takes them) at 1 ms macro steps."""
    run = scenario.run
    return Settings(1e-3, run.algorithm, run.output_interval, run.extrapolation, run.tolerance, run.interpolation)


def master_run(scenario, plan, system) -> tuple[float, float]:
    """`excavator run`'s co-simulation: the wall and the CPU time of its loop, as it reports them."""
    simulation = CoSimulation(system, plan, settings_at_1_ms(scenario), scenario.parameters)
    try:
        result = simulation.run()
        return result.wall_time, result.cpu_time
    finally:
        simulation.free()


def driver_run(scenario, plan, system, replay_plan: bool = True) -> tuple[float, float]:
    """The C driver on the same set-up: the wall and the CPU time of its loop (the span of the
    master's); the plan's FMU replayed from its recorded outputs, or run itself."""
    simulation = CoSimulation(system, plan, settings_at_1_ms(scenario), scenario.parameters)
    try:
        result = run_driver(simulation, replay_plan)
        return result.loop_s, result.loop_cpu_s
    finally:
        simulation.free()


def fmpy_view(instance) -> FMU2Slave:
    """FMPy's own class on an instance the master has initialized (same binary, same component)."""
    description = instance.description
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(instance.unpacked),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName=instance.name)
    fmu.component = instance.component
    return fmu


def plain_loop(system, plan, parameters) -> tuple[float, float, dict[str, float]]:
    """The same exchange with FMPy's list-based calls; returns (wall, CPU time, wall time inside each
    FMU's doStep)."""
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
        cpu_started = time.process_time()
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
        return time.perf_counter() - started, time.process_time() - cpu_started, inside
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
    runs: dict[str, list[tuple[float, float]]] = {"plain": [], "driver": [], "driver_fmu": [], "master": []}
    inside_runs = []
    for _ in range(args.repeats):
        runs["master"].append(master_run(scenario, plan, system))
        runs["driver"].append(driver_run(scenario, plan, system))
        runs["driver_fmu"].append(driver_run(scenario, plan, system, replay_plan=False))
        wall, cpu, inside = plain_loop(system, plan, scenario.parameters)
        runs["plain"].append((wall, cpu))
        inside_runs.append(inside)
    best = {name: (min(w for w, _ in times), min(c for _, c in times)) for name, times in runs.items()}
    inside = inside_runs[min(range(args.repeats), key=lambda i: runs["plain"][i][0])]
    (plain, plain_cpu), (driver, driver_cpu), (master, master_cpu) = best["plain"], best["driver"], best["master"]
    fmus = sum(inside.values())
    print(f"{scenario.name}, {steps} macro steps of 1 ms, best of {args.repeats} (interleaved); "
          "wall time, and CPU time (less changed by other jobs on the machine)")
    print(f"  {'':<44}{'us/step':>9}{'/ plain':>9}{'/ driver':>10}{'CPU us':>10}{'/ plain':>9}{'/ driver':>10}")

    def row(label: str, wall: float, cpu: float, of_driver: bool = True) -> None:
        ratios = f"{wall / driver:>10.3f}" if of_driver else f"{'':>10}"
        cpu_ratios = f"{cpu / driver_cpu:>10.3f}" if of_driver else f"{'':>10}"
        print(f"  {label:<44}{wall / steps * 1e6:>9.1f}{wall / plain:>9.3f}{ratios}"
              f"{cpu / steps * 1e6:>10.1f}{cpu / plain_cpu:>9.3f}{cpu_ratios}")

    row("plain FMPy loop (lists, one value each)", plain, plain_cpu, of_driver=False)
    row("C driver (the plan replayed, no Python)", driver, driver_cpu)
    row("C driver with the plan's FMU (the same calls)", *best["driver_fmu"])
    name = "cosim.master" + (f", {scenario.run.algorithm}" if scenario.run.algorithm != "gauss-seidel" else "") \
        + (", linear extrapolation" if extrapolation else "") \
        + (f", interpolation {scenario.run.interpolation}" if scenario.run.interpolation != "none" else "")
    row(name, master, master_cpu)
    for name, seconds in inside.items():
        print(f"  {'  doStep of ' + name + ' (in the plain loop)':<44}{seconds / steps * 1e6:>9.1f}"
              f"{seconds / plain:>9.3f}")
    fmu_wall, fmu_cpu = best["driver_fmu"]
    print(f"  master beyond the C driver: {(master - driver) / steps * 1e6:.1f} us/step wall, "
          f"{(master_cpu - driver_cpu) / steps * 1e6:.1f} us/step CPU; beyond the driver with the plan's FMU: "
          f"{(master - fmu_wall) / steps * 1e6:.1f} / {(master_cpu - fmu_cpu) / steps * 1e6:.1f} us/step, master / it "
          f"{master / fmu_wall:.3f} / {master_cpu / fmu_cpu:.3f}; beyond the FMUs' steps in the plain loop: "
          f"{max(master - fmus, 0.0) / steps * 1e6:.1f} us/step; real-time factor {duration / master:.1f}")


if __name__ == "__main__":
    main()
