"""What the monolithic reference (cosim.monolithic) costs, measured side by side in one run: one
right-hand side evaluation in C and through the Python callback CVODE calls, its Jacobian from the
FMUs' directional derivatives against difference quotients of the whole right-hand side, and the
whole reference against the co-simulation of the same scenario.

    .venv/bin/python bench/monolithic.py [--scenario scenarios/leveling.toml] [--repeats 2000]
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from cosim.master import Settings
from cosim.monolithic import ALGORITHM, Monolithic, _CoupledODE
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import simulate
from cosim.scenario import load_scenario
from cosim.system import load_system


def per_call(function, repeats: int) -> float:
    """Seconds per call, the best of three rounds."""
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - started) / repeats)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "leveling.toml")
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    plan, system = plan_scenario(scenario), load_system()
    simulation = Monolithic(system, plan, Settings(algorithm=ALGORITHM), dict(scenario.parameters))
    try:
        ode = _CoupledODE([simulation.instances[n] for n in system.coupled], simulation._links)
        y = ode.enter_continuous_time(float(plan.time[0]))
        ode.segment(float(plan.time[0]), 5e-3)
        n = len(y)
        rates = np.zeros(n)
        in_c = per_call(lambda: ode._rates(ode._address, 0.5, ode._y_address, ode._ydot_address), args.repeats)
        callback = per_call(lambda: ode.rates(0.5, y, rates), args.repeats)
        ode.exact_jacobian = True
        exact = per_call(lambda: ode.evaluate_jacobian(0.5, y), args.repeats // 20)
        ode.exact_jacobian = False
        quotients = per_call(lambda: ode.evaluate_jacobian(0.5, y), args.repeats // 20)
    finally:
        simulation.free()
    cosim = simulate(scenario, plan, system, dict(scenario.parameters))
    reference = simulate(dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, algorithm=ALGORITHM)),
                         plan, system, dict(scenario.parameters))
    stats = reference.integrator
    print(f"{scenario.name}: {n} states")
    print(f"  right-hand side: {1e6 * in_c:.1f} us in C, {1e6 * callback:.1f} us through the Python callback "
          f"({callback / in_c:.2f}x)")
    print(f"  Jacobian: {1e6 * exact:.0f} us from directional derivatives, {1e6 * quotients:.0f} us by difference "
          f"quotients ({quotients / exact:.2f}x)")
    print(f"  whole run: reference {reference.wall_time:.2f} s ({stats['steps']} CVODE steps, {stats['restarts']} "
          f"restarts, {stats['rhs_evaluations']} right-hand sides, {stats['jacobian_evaluations']} Jacobians), "
          f"co-simulation {cosim.wall_time:.2f} s: {reference.wall_time / cosim.wall_time:.1f}x")


if __name__ == "__main__":
    main()
