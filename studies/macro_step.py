"""Is a scenario's coupling converged? Runs it at macro steps of 1 and 0.5 ms, each without and
with linear extrapolation of the lagging coupling inputs, and reports per phase the largest
distance of the tip path from a reference run at a finer step, next to each run's own largest tip
error (tracked phases outside soil contact, as `excavator run` reports it).

    .venv/bin/python studies/macro_step.py [scenarios/dig_cycle.toml] [--reference-step 0.00025]
        [--set instance.parameter=value ...] [--workers 2]
"""
from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import parse_assignments, simulate, tip_errors
from cosim.scenario import load_scenario
from cosim.system import load_system

CASES = ((1e-3, False), (1e-3, True), (5e-4, False), (5e-4, True))


def label(step: float, extrapolation: bool) -> str:
    return f"{step * 1e3:g} ms, {'linear' if extrapolation else 'none'}"


def tip_path(job: tuple[Path, dict[str, float], float, bool]) -> tuple[np.ndarray, np.ndarray, float]:
    """(output times, tip positions in m, largest tip error in mm) of one run."""
    scenario_file, changes, step, extrapolation = job
    scenario = load_scenario(scenario_file)
    scenario = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, macro_step=step,
                                                                     extrapolation=extrapolation))
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, load_system(), {**scenario.parameters, **changes})
    tip = np.column_stack([result.columns[f"mechanics.tip.{a}"] for a in "xyz"])
    return result.time, tip, tip_errors(result, plan)["max_distance"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--reference-step", type=float, default=2.5e-4, help="s, without extrapolation")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    try:
        changes = parse_assignments(args.set)
        scenario = load_scenario(args.scenario)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    if not 0.0 < args.reference_step < min(step for step, _ in CASES):
        raise SystemExit(f"--reference-step {args.reference_step:g} s: must lie in (0, {min(s for s, _ in CASES):g}) s")
    plan = plan_scenario(scenario)
    jobs = [(args.scenario, changes, args.reference_step, False)] + [(args.scenario, changes, s, x) for s, x in CASES]
    with ProcessPoolExecutor(args.workers) as pool:
        (time, reference, reference_error), *runs = list(pool.map(tip_path, jobs))
    print(f"{args.scenario.name}: largest tip distance from the {label(args.reference_step, False)} run [mm] "
          f"(its own largest tip error {reference_error:.1f} mm)")
    print(f"  {'phase':<24}" + "".join(f"{label(s, x):>16}" for s, x in CASES))
    distances = [np.linalg.norm(np.column_stack([np.interp(time, t, tip[:, i]) for i in range(3)]) - reference,
                                axis=1) * 1e3 for t, tip, _ in runs]
    for i, name in enumerate(plan.phase_names):
        inside = (time > plan.keypoint_times[i]) & (time <= plan.keypoint_times[i + 1])
        print(f"  {name:<24}" + "".join(f"{d[inside].max():>16.2f}" for d in distances))
    print(f"  {'largest tip error [mm]':<24}" + "".join(f"{error:>16.1f}" for _, _, error in runs))


if __name__ == "__main__":
    main()
