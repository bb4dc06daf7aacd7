"""Tune FMU parameters of a scenario by a Nelder-Mead search in log space. The objective is the
largest tip distance from the plan (tracked phases, outside soil contact), plus 10 mm per bar by
which any relief comes closer than --relief-margin to its setting, the worst over the scenario as
written, each --variant and each --gain-factors scaling of the varied gains (ap, ai, ad, kff, kpl:
a set that only works at one point is not wanted). With --well-posed R each of those runs is paired
with one whose oil bulk modulus is R (relative) larger, and 100 mm per mm by which any tip error
KPI (overall or per phase) of a pair differs is added: a contractive closed loop moves them by
~1e-4 mm at R = 1e-6, a chaotic one by millimetres, and an optimum on the edge of chaos measures
round-off, not settings. Prints each improvement and, at the end, the best set as TOML lines for
the scenario's [parameters].

    .venv/bin/python studies/tune_controller.py studies/scenarios/swing_loaded.toml \\
        --parameters-from scenarios/dig_cycle.toml \\
        --vary controller.swing.ap,controller.swing.ai,controller.swing.kpl \\
        --variant mechanics.initial.payload=0 [--gain-factors 0.85,1.15] [--evaluations 400] \\
        [--well-posed 1e-6] [--set name=value ...] [--workers 2]

The runs take the [parameters] of --parameters-from (the scenario being tuned, when the one run is
an isolated part of it), then the scenario's own, then --set. Start values are those, else the
FMU's defaults; all must be positive. The runs of one evaluation (variants times gain factors)
go through the sweep engine (cosim.engine.run_one) on --workers local Dask worker processes.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from cosim.engine import RunRecord, make_bundle
from cosim.master import ParameterError, resolve_parameters
from cosim.run import parse_assignments
from cosim.scenario import load_scenario
from cosim.system import System, load_system
from cosim.sweep import engine_runs
from gain_robustness import GAINS, RunFailed, measure
from sensitivity import nominal

PENALTY_MM_PER_BAR = 10.0
PENALTY_MM_PER_MM_APART = 100.0  # --well-posed: per mm between a pair's tip error KPIs
PERTURBED = "hydraulics.oil.bulk_modulus"
SIMPLEX_STEP = 0.35  # initial simplex: each parameter x exp(0.35) = x1.42


def defaults(system: System, names: list[str]) -> dict[str, float]:
    values = {}
    for name in names:
        instance, _, variable = name.partition(".")
        found = {v.name: v for v in system.component(instance).description.modelVariables}
        if variable not in found:
            raise SystemExit(f"--vary {name}: {instance} has no variable {variable!r}")
        values[name] = float(found[variable].start)
    return values


def scaled(trial: dict[str, float], factor: float) -> dict[str, float]:
    return {name: value * factor if name.rsplit(".", 1)[-1] in GAINS else value for name, value in trial.items()}


def measure_run(record: RunRecord) -> tuple[float, float] | None:
    """(largest tip distance in mm, smallest relief margin in bar) of one run; None if it failed."""
    try:
        distance, margin, _ = measure(record)
    except RunFailed:
        return None
    return distance, margin


def tip_kpis_apart(first: RunRecord, second: RunRecord) -> float:
    """The largest difference, mm, between two runs' tip error KPIs (overall and per phase)."""
    names = [n for n in first.kpis if n.startswith(("tip_error_mm.", "phase_tip_error_mm."))]
    return max(abs(first.kpis[n] - second.kpis[n]) for n in names)


class Objective:
    def __init__(self, run_all: Callable[[list[dict[str, float]]], list[RunRecord]], parameters: dict[str, float],
                 variants: list[dict[str, float]], factors: list[float], names: list[str],
                 relief_margin: float, perturbation: dict[str, float] | None = None) -> None:
        self.run_all = run_all
        self.parameters, self.variants, self.factors, self.names = parameters, variants, factors, names
        self.relief_margin, self.perturbation = relief_margin, perturbation
        self.evaluations, self.best = 0, np.inf

    def score(self, trial: dict[str, float]) -> tuple[float, float, float]:
        """(objective, largest tip distance in mm, smallest relief margin in bar) of the worst run
        over the gain factors and variants; infinite if an FMU failed in any."""
        runs = [{**self.parameters, **scaled(trial, factor), **variant}
                for factor in self.factors for variant in self.variants]
        pairs = [{**run, **self.perturbation} for run in runs] if self.perturbation else []
        records = self.run_all(runs + pairs)
        worst = (0.0, 0.0, np.inf)
        for i, result in enumerate(map(measure_run, records[:len(runs)])):
            if result is None or (pairs and records[len(runs) + i].status != "ok"):  # this set is unusable
                return np.inf, np.inf, -np.inf
            distance, margin = result
            penalty = PENALTY_MM_PER_BAR * max(0.0, self.relief_margin - margin)
            if pairs:
                penalty += PENALTY_MM_PER_MM_APART * tip_kpis_apart(records[i], records[len(runs) + i])
            worst = max(worst, (distance + penalty, distance, margin))
        return worst

    def __call__(self, logs: np.ndarray) -> float:
        # Scored as the scenario file will hold them (four significant digits): an optimum that
        # rounding to the printed digits loses is not one.
        trial = {name: float(f"{value:.4g}") for name, value in zip(self.names, np.exp(logs))}
        value, distance, margin = self.score(trial)
        self.evaluations += 1
        if value < self.best:
            self.best = value
            listed = " ".join(f"{name}={trial[name]:.4g}" for name in self.names)
            print(f"{self.evaluations:5d}  {value:8.2f}  ({distance:.1f} mm, relief margin {margin:.1f} bar)  {listed}",
                  flush=True)
        return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--vary", required=True, help="comma-separated instance.parameter names")
    parser.add_argument("--variant", action="append", default=[],
                        help="extra run with these name=value[,name=value] changes (repeatable)")
    parser.add_argument("--gain-factors", default="", help="also run with the varied gains scaled by these")
    parser.add_argument("--parameters-from", type=Path, metavar="SCENARIO")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--evaluations", type=int, default=400)
    parser.add_argument("--relief-margin", type=float, default=10.0, help="bar kept below every relief")
    parser.add_argument("--workers", type=int, default=2, help="processes for the runs of one evaluation")
    parser.add_argument("--well-posed", type=float, default=0.0, metavar="R",
                        help=f"pair every run with one whose {PERTURBED} is R (relative) larger; 0: off")
    args = parser.parse_args()

    names = [n.strip() for n in args.vary.split(",") if n.strip()]
    try:
        scenario = load_scenario(args.scenario)
        inherited = load_scenario(args.parameters_from).parameters if args.parameters_from else {}
        parameters = {**inherited, **scenario.parameters, **parse_assignments(args.set)}
        variants = [{}] + [parse_assignments(v.split(",")) for v in args.variant]
        factors = [1.0] + [float(f) for f in args.gain_factors.split(",") if f.strip()]
    except ValueError as error:  # a bad --set or --variant, or a scenario file the loader refuses
        raise SystemExit(str(error)) from None
    system = load_system()
    try:  # a name no FMU has fails every run: refused here, as a failed run is only an unusable set
        for variant in variants:
            resolve_parameters(system, {**parameters, **variant})
    except ParameterError as error:
        raise SystemExit(str(error)) from None
    start = {**defaults(system, names), **{n: parameters[n] for n in names if n in parameters}}
    if any(value <= 0.0 for value in start.values()):
        raise SystemExit("--vary: start values must be positive (log-space search): "
                         + ", ".join(f"{n}={v:g}" for n, v in start.items() if v <= 0.0))
    if not 0.0 <= args.well_posed < 1e-2:
        raise SystemExit(f"--well-posed {args.well_posed:g}: a relative change in [0, 0.01), e.g. 1e-6")
    perturbation = ({PERTURBED: nominal(system, parameters, PERTURBED) * (1.0 + args.well_posed)}
                    if args.well_posed > 0.0 else None)
    if args.workers < 1:
        raise SystemExit(f"--workers {args.workers}: must be at least 1")

    runs = len(variants) * len(factors) * (2 if perturbation else 1)
    print(f"{args.scenario}: {len(names)} parameters, {runs} run(s) per evaluation")
    print(f"{'eval':>5}  {'objective':>8}")
    x0 = np.log([start[n] for n in names])
    simplex = np.vstack([x0, x0 + SIMPLEX_STEP * np.eye(len(names))])
    bundle = make_bundle(args.scenario)
    with engine_runs(bundle, args.workers) as run_all:
        objective = Objective(run_all, parameters, variants, factors, names, args.relief_margin, perturbation)
        result = minimize(objective, x0, method="Nelder-Mead",
                          options={"initial_simplex": simplex, "maxfev": args.evaluations, "xatol": 0.01,
                                   "fatol": 0.2})
    print(f"best objective {result.fun:.2f} after {objective.evaluations} evaluations:")
    for name, value in zip(names, np.exp(result.x)):
        print(f'"{name}" = {value:.4g}')


if __name__ == "__main__":
    main()
