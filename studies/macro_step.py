"""Is a scenario's coupling converged, and which coupling is best? Runs the scenario's co-simulation
with several couplings (macro step, Gauss-Seidel order, Jacobi, linear extrapolation of the lagging
inputs, FMI 2.0's input and output derivatives: interpolation = "derivatives") and reports per phase the largest distance of each tip path from the monolithic reference
(cosim.monolithic: the same FMUs through Model Exchange as one ODE, CVODE), next to each run's own
largest tip error (tracked phases outside soil contact, as `excavator run` reports it).

    .venv/bin/python studies/macro_step.py [scenarios/dig_cycle.toml] [--tolerance 1e-8]
        [--set instance.parameter=value ...] [--workers 2]
"""
from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cosim.monolithic import ALGORITHM
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import parse_assignments, simulate, tip_errors
from cosim.scenario import load_scenario
from cosim.system import load_system


@dataclasses.dataclass(frozen=True)
class Coupling:
    label: str
    macro_step: float  # s
    algorithm: str = "gauss-seidel"
    extrapolation: bool = False
    reversed_order: bool = False  # Gauss-Seidel with the system file's coupled order reversed
    interpolation: str = "none"


CASES = (
    Coupling("1 ms", 1e-3),
    Coupling("0.5 ms", 5e-4),
    Coupling("0.25 ms", 2.5e-4),
    Coupling("1 ms, linear", 1e-3, extrapolation=True),
    Coupling("1 ms, reversed", 1e-3, reversed_order=True),
    Coupling("1 ms, Jacobi", 1e-3, algorithm="jacobi"),
    Coupling("1 ms, deriv.", 1e-3, interpolation="derivatives"),
    Coupling("0.5 ms, deriv.", 5e-4, interpolation="derivatives"),
    Coupling("0.25 ms, deriv.", 2.5e-4, interpolation="derivatives"),
    Coupling("1 ms, rev. deriv.", 1e-3, reversed_order=True, interpolation="derivatives"),
    Coupling("1 ms, Jac. deriv.", 1e-3, algorithm="jacobi", interpolation="derivatives"),
)


def tip_path(job: tuple[Path, dict[str, float], Coupling | None, float]) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(output times, tip positions in m, largest tip error in mm, wall time in s) of one run; the
    reference for coupling None."""
    scenario_file, changes, coupling, tolerance = job
    scenario = load_scenario(scenario_file)
    system = load_system()
    if coupling is None:
        run = dataclasses.replace(scenario.run, algorithm=ALGORITHM, tolerance=tolerance, interpolation="none")
    else:
        run = dataclasses.replace(scenario.run, macro_step=coupling.macro_step, algorithm=coupling.algorithm,
                                  extrapolation=coupling.extrapolation, interpolation=coupling.interpolation)
        if coupling.reversed_order:
            system = dataclasses.replace(system, coupled=tuple(reversed(system.coupled)))
    scenario = dataclasses.replace(scenario, run=run)
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, system, {**scenario.parameters, **changes})
    tip = np.column_stack([result.columns[f"mechanics.tip.{a}"] for a in "xyz"])
    return result.time, tip, tip_errors(result, plan)["max_distance"], result.wall_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--tolerance", type=float, default=1e-8, help="the reference's relative tolerance")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    try:
        changes = parse_assignments(args.set)
        scenario = load_scenario(args.scenario)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    if not 1e-14 <= args.tolerance <= 1e-3:
        raise SystemExit(f"--tolerance {args.tolerance:g}: must lie in [1e-14, 1e-3]")
    plan = plan_scenario(scenario)
    jobs = [(args.scenario, changes, None, args.tolerance)] + [(args.scenario, changes, c, args.tolerance)
                                                               for c in CASES]
    with ProcessPoolExecutor(args.workers) as pool:
        (time, reference, reference_error, reference_wall), *runs = list(pool.map(tip_path, jobs))
    print(f"{args.scenario.name}: largest tip distance from the monolithic reference (rtol {args.tolerance:g}, "
          f"{reference_wall:.1f} s; its own largest tip error {reference_error:.1f} mm) [mm]")
    print(f"  {'phase':<24}" + "".join(f"{c.label:>18}" for c in CASES))
    distances = [np.linalg.norm(np.column_stack([np.interp(time, t, tip[:, i]) for i in range(3)]) - reference,
                                axis=1) * 1e3 for t, tip, _, _ in runs]
    for i, name in enumerate(plan.phase_names):
        inside = plan.in_phase(i, time)
        print(f"  {name:<24}" + "".join(f"{d[inside].max():>18.4f}" for d in distances))
    print(f"  {'whole run':<24}" + "".join(f"{d.max():>18.4f}" for d in distances))
    print(f"  {'largest tip error [mm]':<24}" + "".join(f"{error:>18.1f}" for _, _, error, _ in runs))
    print(f"  {'wall time [s]':<24}" + "".join(f"{wall:>18.2f}" for _, _, _, wall in runs))


if __name__ == "__main__":
    main()
