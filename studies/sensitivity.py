"""Is a scenario well posed? Runs it as written, then once with one parameter changed by a tiny
relative amount (default: the oil's bulk modulus by 1e-9) and once at half the macro step, and
prints per phase the largest distance of each tip path from the first run's, next to each run's
own largest tip error. In a contractive closed loop a 1e-9 change moves the tip by nanometres; in
a chaotic one the distance grows from phase to phase until it measures round-off, not settings.

    .venv/bin/python studies/sensitivity.py [scenarios/dig_cycle.toml]
        [--perturb hydraulics.oil.bulk_modulus] [--relative 1e-9] [--set instance.parameter=value ...]
        [--workers 1]
"""
from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import parse_assignments, phase_errors, simulate, tip_errors
from cosim.scenario import load_scenario
from cosim.system import System, load_system

Job = tuple[Path, dict[str, float], float]
Path3 = tuple[np.ndarray, np.ndarray, float, dict[str, float]]


def nominal(system: System, parameters: dict[str, float], name: str) -> float:
    """The value a run uses for `name`: the scenario's or --set's, else the system parameter's
    default, else the FMU's start value."""
    if name in parameters:
        return parameters[name]
    shared = system.parameter(name)
    if shared is not None:
        return shared.default
    instance, _, variable = name.partition(".")
    try:
        return float(system.component(instance).variables[variable].start)
    except (StopIteration, KeyError):
        raise SystemExit(f"--perturb {name}: neither a system parameter nor an FMU parameter") from None


def tip_path(job: Job) -> Path3:
    """(output times, tip positions in m, largest tip error in mm, largest tip error per phase in mm)."""
    scenario_file, parameters, step = job
    scenario = load_scenario(scenario_file)
    scenario = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, macro_step=step))
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, load_system(), parameters)
    tip = np.column_stack([result.columns[f"mechanics.tip.{a}"] for a in "xyz"])
    per_phase = {name: e["max_distance"] for name, e in phase_errors(result, plan).items()}
    return result.time, tip, tip_errors(result, plan)["max_distance"], per_phase


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--perturb", default="hydraulics.oil.bulk_modulus", metavar="NAME")
    parser.add_argument("--relative", type=float, default=1e-9, help="relative change of --perturb")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    try:
        scenario = load_scenario(args.scenario)
        parameters = {**scenario.parameters, **parse_assignments(args.set)}
    except ValueError as error:
        raise SystemExit(str(error)) from None
    value = nominal(load_system(), parameters, args.perturb)
    step = scenario.run.macro_step
    perturbed = {**parameters, args.perturb: value * (1.0 + args.relative)}
    jobs = [(args.scenario, parameters, step), (args.scenario, perturbed, step), (args.scenario, parameters, step / 2)]
    labels = [f"{args.perturb} x(1{args.relative:+g})", f"macro step {step * 1e3 / 2:g} ms"]
    plan = plan_scenario(scenario)
    with ProcessPoolExecutor(args.workers) as pool:
        (time, reference, reference_error, reference_phases), *runs = list(pool.map(tip_path, jobs))
    distances = [np.linalg.norm(np.column_stack([np.interp(time, t, tip[:, i]) for i in range(3)]) - reference,
                                axis=1) * 1e3 for t, tip, _, _ in runs]
    print(f"{args.scenario.name} at {step * 1e3:g} ms: largest tip distance from the run as written [mm]; "
          f"in brackets each run's largest tip error [mm]")
    print(f"  {'phase':<24}{'as written':>12}" + "".join(f"{label:>44}" for label in labels))
    for i, name in enumerate(plan.phase_names):
        inside = plan.in_phase(i, time)
        cells = "".join(f"{d[inside].max():>34.3g} ({run[3][name]:6.2f})" for d, run in zip(distances, runs))
        print(f"  {name:<24}{reference_phases[name]:>12.2f}" + cells)
    print(f"  {'tip_error_mm max_distance':<24}{reference_error:>12.2f}"
          + "".join(f"{run[2]:>44.2f}" for run in runs))


if __name__ == "__main__":
    main()
