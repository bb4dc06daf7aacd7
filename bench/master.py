"""Co-simulation master: wall time per macro step of `cosim.master` against a plain loop over FMPy's
high-level calls (getReal/setReal with Python lists) that does the same Gauss-Seidel exchange, and
the share of the FMUs' own doStep in it, all measured in one run.

    .venv/bin/python bench/master.py [--repeats 3]

Scenario: the leveling line (10 s at 1 ms macro steps), without soil.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.master import CoSimulation, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario
from cosim.system import load_system

PARAMETERS = {"mechanics.soil.profile_z[0]": -5.0}


def master_run(system, plan) -> float:
    simulation = CoSimulation(system, plan, Settings(), PARAMETERS)
    try:
        return simulation.run().wall_time
    finally:
        simulation.free()


def plain_loop(system, plan) -> tuple[float, float]:
    """The same exchange with FMPy's list-based calls; returns (wall, time inside doStep)."""
    simulation = CoSimulation(system, plan, Settings(), PARAMETERS)  # same initialisation
    try:
        fmus = {name: instance.fmu for name, instance in simulation.instances.items()}
        variables = {name: instance.variables for name, instance in simulation.instances.items()}
        links = {}
        for c in system.connections:
            links.setdefault(c.end_component, []).append(
                (c.start_component, variables[c.start_component][c.start_variable].valueReference,
                 variables[c.end_component][c.end_variable].valueReference))
        references = [variables["controller"][f"{a}.{kind}"].valueReference
                      for kind in ("reference", "reference_rate") for a in ("swing", "boom", "arm", "tele", "bucket")]
        table = simulation._references
        h, multiple = 1e-3, simulation.controller_multiple
        steps = int(round((plan.time[-1] - plan.time[0]) / h))
        inside = 0.0
        started = time.perf_counter()
        for k in range(steps):
            t = k * h
            order = ["hydraulics", "mechanics"]
            if k > 0 and k % multiple == 0:
                order.insert(0, "controller")
            for name in order:
                for source, out_vr, in_vr in links[name]:
                    fmus[name].setReal([in_vr], fmus[source].getReal([out_vr]))
                if name == "controller":
                    fmus[name].setReal(references, list(table[min(k // multiple, len(table) - 1)]))
                    begin = time.perf_counter()
                    fmus[name].doStep(t - multiple * h, multiple * h)
                else:
                    begin = time.perf_counter()
                    fmus[name].doStep(t, h)
                inside += time.perf_counter() - begin
        return time.perf_counter() - started, inside
    finally:
        simulation.free()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "leveling.toml")
    plan = plan_scenario(scenario)
    system = load_system()
    steps = int(round((plan.time[-1] - plan.time[0]) / 1e-3))
    master = min(master_run(system, plan) for _ in range(args.repeats))
    plain, inside = min(plain_loop(system, plan) for _ in range(args.repeats))
    print(f"leveling, {steps} macro steps of 1 ms, best of {args.repeats}")
    print(f"  {'':<40}{'us/step':>10}{'ratio':>8}")
    print(f"  {'plain FMPy loop (lists, one value each)':<40}{plain / steps * 1e6:>10.1f}{1.0:>8.2f}")
    print(f"  {'cosim.master':<40}{master / steps * 1e6:>10.1f}{master / plain:>8.2f}")
    print(f"  {'the FMUs own doStep (in the plain loop)':<40}{inside / steps * 1e6:>10.1f}{inside / plain:>8.2f}")
    print(f"  master overhead beyond the FMUs' steps: {max(master - inside, 0.0) / steps * 1e6:.1f} us/step "
          f"({max(master - inside, 0.0) / master:.0%} of its wall time); real-time factor {10.0 / master:.1f}")


if __name__ == "__main__":
    main()
