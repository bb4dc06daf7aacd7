"""`excavator run`: plan a scenario, co-simulate it, and write timeseries.csv, summary.json and the
figures, all or nothing."""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .figure_worker import FigureWorker
from .machine import ACTUATORS, load_machine
from .master import (CoSimulation, ParameterError, RunResult, Settings, UnpackedFMUs, check_interpolation,
                     console_progress, resolve_parameters)
from .monolithic import ALGORITHM, Monolithic
from .planning import Plan, plan_scenario
from .reference import coupling_error, pressure_difference, tip_distance
from .results import output_directory, write_csv, write_json
from .scenario import Scenario, load_scenario
from .schema import InputError
from .system import System, fmi3_sources, load_system


def ground_profile(mechanics: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """The mechanics' ground profile as the run sets it (its parameters; flat at the machine file's
    height unless given), for drawing."""
    machine = load_machine()
    x = [mechanics.get(f"soil.profile_x[{i}]", 0.0) for i in range(8)]
    z = [mechanics.get(f"soil.profile_z[{i}]", machine["soil"]["ground_height"]) for i in range(8)]
    count = 1
    while count < 8 and x[count] > x[count - 1]:
        count += 1
    xs, zs = np.array(x[:count]), np.array(z[:count])
    return np.concatenate([[-5.0], xs, [20.0]]), np.concatenate([[zs[0]], zs, [zs[-1]]])


def parse_assignments(assignments: list[str]) -> dict[str, float]:
    """--set instance.parameter=value, as numbers."""
    values = {}
    for text in assignments:
        name, sep, value = text.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set {text!r}: expected instance.parameter=value")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set {text!r}: {value!r} is not a number") from None
    return values


def checked_parameters(scenario: Scenario, system: System, assignments: list[str]) -> dict[str, float]:
    """The scenario's [parameters] under the --set ones, each checked against the FMUs before
    anything runs (cosim.master.resolve_parameters): a bad scenario entry is named by its file
    and key, a bad --set by its name."""
    try:
        resolve_parameters(system, scenario.parameters)
    except ParameterError as error:
        if not error.key:
            raise
        raise InputError(scenario.path, f'parameters."{error.key}"', error.reason) from None
    given = parse_assignments(assignments)
    resolve_parameters(system, given)  # its message as a sweep stores it (cosim.engine.failure_text)
    return {**scenario.parameters, **given}


MECHANICS, HYDRAULICS = "Mechanics", "Hydraulics"  # the models whose outputs the KPIs read


def outside_soil(result: RunResult, mechanics: str = "mechanics") -> np.ndarray:
    """The samples where the bucket's tip is not in the soil (mechanics: its instance's name)."""
    return result.columns[f"{mechanics}.soil.depth"] <= 0.0


def tip_errors(result: RunResult, plan: Plan, selected: np.ndarray | None = None,
               mechanics: str = "mechanics") -> dict[str, float]:
    """Actual tip against the planned tip at the same times, mm (docs/system.md), over the
    selected samples (default: the plan's tracked phases, outside soil contact: no controller can
    follow a path through soil whose resistance it does not know)."""
    keep = plan.tracked(result.time) & outside_soil(result, mechanics) if selected is None else selected
    if not np.any(keep):
        return {key: float("nan") for key in ("max_x", "mean_x", "max_z", "mean_z", "rms", "max_distance")}
    error = {axis: (result.columns[f"{mechanics}.tip.{axis}"][keep]
                    - np.interp(result.time[keep], plan.time, plan.tip[:, index])) * 1000.0
             for index, axis in enumerate(("x", "y", "z"))}
    squared = error["x"] ** 2 + error["y"] ** 2 + error["z"] ** 2
    return {"max_x": float(np.max(np.abs(error["x"]))), "mean_x": float(np.mean(np.abs(error["x"]))),
            "max_z": float(np.max(np.abs(error["z"]))), "mean_z": float(np.mean(np.abs(error["z"]))),
            "rms": float(np.sqrt(np.mean(squared))), "max_distance": float(np.sqrt(np.max(squared)))}


def phase_errors(result: RunResult, plan: Plan, mechanics: str = "mechanics") -> dict[str, dict[str, float]]:
    """The tip errors of each phase outside soil contact, tracked or not."""
    errors = {}
    for index, name in enumerate(plan.phase_names):
        inside = plan.in_phase(index, result.time) & outside_soil(result, mechanics)
        errors[name] = {"tracked": plan.phase_tracked[index], **tip_errors(result, plan, inside, mechanics)}
    return errors


def relief_margins(system: System, result: RunResult) -> dict[str, float]:
    """Per relief valve, its setting minus the highest pressure it saw, bar (negative: exceeded).
    The swing motor's cross-port reliefs limit the port pressure difference; the cylinder ports'
    and the main relief, the absolute pressure. Settings as the run set them."""
    name = system.instance_of(HYDRAULICS)
    variables, given, columns = system.component(name).variables, result.parameters[name], result.columns

    def setting(variable: str) -> float:
        return float(given.get(variable, variables[variable].start)) / 1e5

    def peak(variable: str) -> float:
        return float(np.max(columns[f"{name}.{variable}"])) / 1e5

    margins = {"swing.cross_relief": setting("swing.cross_relief_pressure")
               - float(np.max(np.abs(columns[f"{name}.swing.pA"] - columns[f"{name}.swing.pB"]))) / 1e5}
    port = setting("valves.port_relief_pressure")
    for cylinder in ACTUATORS[1:]:
        for side in ("pA", "pB"):
            margins[f"{cylinder}.{side}"] = port - peak(f"{cylinder}.{side}")
    margins["pump"] = setting("pump.relief_pressure") - peak("pump.pressure")
    return margins


def summary(scenario: Scenario, plan: Plan, system: System, result: RunResult, parameters: dict[str, float]
            ) -> dict[str, Any]:
    columns = result.columns
    duration = float(result.time[-1] - result.time[0])
    hydraulics, mechanics = system.instance_of(HYDRAULICS), system.instance_of(MECHANICS)
    pressures = {f"{c}.{side}": float(np.max(columns[f"{hydraulics}.{c}.{side}"]))
                 for c in ACTUATORS for side in ("pA", "pB") if f"{hydraulics}.{c}.{side}" in columns}
    return {
        "scenario": str(scenario.path), "name": scenario.name, "description": scenario.description,
        "cosim_version": __version__,
        "tip_error_mm": tip_errors(result, plan, mechanics=mechanics),
        "phase_tip_error_mm": phase_errors(result, plan, mechanics),
        "peak_pressure_bar": {k: v / 1e5 for k, v in pressures.items()}
                             | {"pump": float(np.max(columns[f"{hydraulics}.pump.pressure"])) / 1e5},
        "relief_margin_bar": relief_margins(system, result),
        "pump_energy_kJ": float(columns[f"{hydraulics}.pump.energy"][-1]) / 1e3,
        "payload_max_kg": float(np.max(columns[f"{mechanics}.payload.mass"])),
        "interface_energy_mismatch_J": result.interface_energy_mismatch,
        "largest_coupling_jump": result.largest_jumps,
        "wall_time_s": result.wall_time,
        **({"integrator": result.integrator} if result.integrator else {}),
        "real_time_factor": duration / result.wall_time if result.wall_time > 0 else None,
        "fmu_sha256": {c.name: hashlib.sha256(c.source.read_bytes()).hexdigest() for c in system.components},
        "settings": {"macro_step_s": result.settings.macro_step, "algorithm": result.settings.algorithm,
                     "output_interval_s": result.settings.output_interval,
                     "extrapolation": result.settings.extrapolation, "tolerance": result.settings.tolerance,
                     "interpolation": result.settings.interpolation,
                     "plan_sample_time_s": scenario.plan.sample_time,
                     "tele_length_m": scenario.plan.tele_length, "pitch": scenario.plan.pitch_mode},
        "parameters": parameters,
    }


def run_settings(scenario: Scenario) -> Settings:
    """The co-simulation's settings as the scenario's [run] table gives them."""
    run = scenario.run
    return Settings(run.macro_step, run.algorithm, run.output_interval, run.extrapolation, run.tolerance,
                    run.interpolation)


def simulate(scenario: Scenario, plan: Plan, system: System, parameters: dict[str, float],
             progress: Callable[[float], None] | None = None, unpacked: UnpackedFMUs | None = None) -> RunResult:
    """Co-simulate the plan with the scenario's [run] settings and the given FMU parameters
    (unpacked: FMUs unpacked already, see cosim.master.CoSimulation)."""
    run = scenario.run
    settings = run_settings(scenario)
    if run.algorithm == ALGORITHM:
        simulation: CoSimulation = Monolithic(system, plan, settings, parameters, unpacked)
    else:
        simulation = CoSimulation(system, plan, settings, parameters, unpacked)
    try:
        return simulation.run(progress)
    finally:
        simulation.free()


def run_scenario(scenario_file: Path, out: Path | None, assignments: list[str], root: Path,
                 progress: bool = True, reference: bool = False, fmi: int = 2,
                 figures: FigureWorker | None = None) -> tuple[Path, dict[str, Any]]:
    """The scenario's run into out (default results/<name>/); with reference, its monolithic
    reference too (cosim.monolithic, written as timeseries_reference.csv) and the co-simulation's
    coupling error against it in summary.json and figures/coupling_error.png. The figures are
    drawn by a cosim.figure_worker (figures: one started already, as `excavator run` does first),
    which prepares them while the FMUs step. fmi 3: the FMUs' FMI 3.0 variants
    (cosim.system.fmi3_sources)."""
    scenario = load_scenario(scenario_file)
    if reference and scenario.run.algorithm == ALGORITHM:
        raise ValueError(f"{scenario_file}: run.algorithm = \"{ALGORITHM}\" is the reference itself: --reference "
                         "compares a co-simulation against it")
    if fmi == 3 and (reference or scenario.run.algorithm == ALGORITHM):
        raise ValueError(f"{scenario_file}: the monolithic reference runs the FMI 2.0 FMUs' Model Exchange "
                         "interface only: run it without --fmi 3")
    system = load_system() if fmi == 2 else load_system(sources=fmi3_sources(load_system()))
    parameters = checked_parameters(scenario, system, assignments)
    if scenario.run.algorithm != ALGORITHM:
        check_interpolation(system, run_settings(scenario))  # before the plan: refused at once
    plan = plan_scenario(scenario)
    target = out or root / "results" / scenario.name
    with contextlib.ExitStack() as stack:
        if figures is None:
            figures = stack.enter_context(FigureWorker())
        figures.prepare(plan, scenario.name)
        return target, _simulate_and_write(scenario, plan, system, parameters, target, figures, progress, reference)


def _simulate_and_write(scenario: Scenario, plan: Plan, system: System, parameters: dict[str, float], target: Path,
                        figures: FigureWorker, progress: bool, reference: bool) -> dict[str, Any]:
    result = simulate(scenario, plan, system, parameters, console_progress(scenario.name) if progress else None)
    report = summary(scenario, plan, system, result, parameters)
    monolithic = None
    if reference:
        as_reference = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, algorithm=ALGORITHM))
        monolithic = simulate(as_reference, plan, system, parameters,
                              console_progress(f"{scenario.name} reference") if progress else None)
        report = {**report, **coupling_error(result, monolithic, plan, system),
                  "reference": {"algorithm": ALGORITHM, "tolerance": monolithic.settings.tolerance,
                                "wall_time_s": monolithic.wall_time, **monolithic.integrator}}
    columns = timeseries_columns(result, plan)
    ground = ground_profile(result.parameters[system.instance_of(MECHANICS)])
    with output_directory(target) as staging:
        with figures.drawing(columns, staging / "figures", ground):
            write_csv(staging / "timeseries.csv", columns)
            write_json(staging / "summary.json", report)
        if monolithic is not None:
            from .plots import reference_figure

            write_csv(staging / "timeseries_reference.csv", timeseries_columns(monolithic, plan))
            reference_figure(result.time, tip_distance(result, monolithic, system.instance_of(MECHANICS)),
                             np.max(pressure_difference(result, monolithic, system.instance_of(HYDRAULICS)), axis=1),
                             plan, staging / "figures" / "coupling_error.png", scenario.name)
    return report


def timeseries_columns(result: RunResult, plan: Plan) -> dict[str, np.ndarray]:
    """timeseries.csv's columns: time, every output, the planned tip."""
    columns = {"time": result.time, **result.columns}
    for axis, index in (("x", 0), ("y", 1), ("z", 2)):
        columns[f"plan.tip.{axis}"] = np.interp(result.time, plan.time, plan.tip[:, index])
    return columns
