"""The `excavator` command. Ctrl-C ends it with one line and exit status 130 (the heavier modules
are imported inside main, so that an interrupt while they load is caught too)."""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from .interrupted import Interrupted
from .project import ROOT, build_dir

INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt as interrupt:
        print(f"excavator: {interrupt if isinstance(interrupt, Interrupted) else 'interrupted'}", file=sys.stderr)
        return INTERRUPTED


def _main(argv: list[str] | None) -> int:
    from .schema import InputError

    parser = argparse.ArgumentParser(prog="excavator", description="Telescopic robotic excavator co-simulation.")
    commands = parser.add_subparsers(dest="command", required=True)
    plan = commands.add_parser("plan", help="plan a scenario from kinematics alone: plan.csv and figures")
    plan.add_argument("scenario", type=Path, help="scenario file (TOML)")
    plan.add_argument("--out", type=Path, help="output directory (default results/<scenario name>-plan/)")
    run = commands.add_parser("run", help="co-simulate a scenario: timeseries.csv, summary.json and figures")
    run.add_argument("scenario", type=Path, help="scenario file (TOML)")
    run.add_argument("--out", type=Path, help="output directory (default results/<scenario name>/)")
    run.add_argument("--set", dest="assignments", action="append", default=[], metavar="NAME=VALUE",
                     help="override an FMU parameter, e.g. --set controller.boom.ap=8 (repeatable)")
    run.add_argument("--reference", action="store_true",
                     help="also run the monolithic reference (CVODE on the Model Exchange FMUs) and report the "
                          "co-simulation's coupling error against it")
    run.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                     help="the FMI version of the FMUs to run (3: build/fmus/fmi3/, which couple with held or "
                          "extrapolated inputs only: FMI 3.0 has no input derivatives)")
    export = commands.add_parser("export", help="the scenario's coupled system as an SSP 1.0 archive (.ssp)")
    export.add_argument("scenario", type=Path, help="scenario file (TOML)")
    export.add_argument("--out", type=Path, help="the archive (default results/<scenario name>.ssp)")
    export.add_argument("--set", dest="assignments", action="append", default=[], metavar="NAME=VALUE",
                        help="override a system or FMU parameter, as for run (repeatable)")
    sweep = commands.add_parser("sweep", help="run a sweep file's design on Dask, every run in results/<sweep>/"
                                              "sweep.sqlite (resumable); or --report DIR")
    sweep.add_argument("sweep_file", type=Path, nargs="?", help="sweep file (TOML)")
    sweep.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--out", type=Path, help="output directory (default results/<sweep name>/)")
    sweep.add_argument("--report", type=Path, metavar="DIR", help="write the report of the sweep in DIR instead")
    commands.add_parser("build", help="configure and build the C code (kinematics library, FMUs)")
    commands.add_parser("validate", help="FMPy's validation of every FMU in build/fmus; non-zero exit on a problem")
    args = parser.parse_args(argv)
    try:
        if args.command == "plan":
            return _plan(args.scenario, args.out)
        if args.command == "validate":
            return _validate()
        if args.command == "run":
            return _run(args.scenario, args.out, args.assignments, args.reference, args.fmi)
        if args.command == "export":
            return _export(args.scenario, args.out, args.assignments)
        if args.command == "sweep":
            return _sweep(args, sweep)
        return _build()
    except InputError as error:
        print(f"excavator: error: {error}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as error:
        print(f"excavator: error: {error}", file=sys.stderr)
        return 2
    except RuntimeError as error:  # an FMU refused a call: CoSimulationError names it, the time and its log
        print(f"excavator: error: {error}", file=sys.stderr)
        return 1


def _plan(scenario_file: Path, out: Path | None) -> int:
    from . import planning
    from .machine import ACTUATORS
    from .kinematics import default
    from .results import output_directory, write_csv, write_json
    from .scenario import load_scenario

    started = time.perf_counter()
    scenario = load_scenario(scenario_file)
    kin = default()
    plan = planning.plan_scenario(scenario, kin)
    target = out or ROOT / "results" / f"{scenario.name}-plan"
    columns = plan.columns()
    from . import plots  # matplotlib's import: once there is a plan to draw, not for a scenario refused

    with output_directory(target) as staging:
        write_csv(staging / "plan.csv", columns)
        write_json(staging / "plan.json", {
            "scenario": str(scenario.path),
            "name": scenario.name,
            "description": scenario.description,
            "pitch": scenario.plan.pitch_mode,
            "tele_length_m": scenario.plan.tele_length,
            "sample_time_s": scenario.plan.sample_time,
            "samples": len(plan.time),
            "smallest_stroke_margin": dict(zip(ACTUATORS, plan.stroke_margin.tolist())),
            "units": {name: planning.column_units(name) for name in columns},
        })
        plots.plan_figures(plan, kin, staging / "figures", scenario.name)
    _print_plan_summary(scenario.name, plan, target, time.perf_counter() - started)
    return 0


def _print_plan_summary(name: str, plan, target: Path, seconds: float) -> None:
    from .machine import ACTUATORS

    lo = plan.actuators.min(axis=0)
    hi = plan.actuators.max(axis=0)
    print(f"{name}: {len(plan.time)} samples over {plan.time[-1] - plan.time[0]:.2f} s, planned in {seconds:.2f} s")
    print(f"  {'actuator':<10}{'min':>12}{'max':>12}{'margin to stroke ends':>24}")
    for i, actuator in enumerate(ACTUATORS):
        scale, unit = (57.29577951308232, "deg") if i == 0 else (1000.0, "mm")
        print(f"  {actuator:<10}{lo[i] * scale:>9.1f} {unit:<3}{hi[i] * scale:>8.1f} {unit:<3}"
              f"{plan.stroke_margin[i] * 100:>20.1f} %")
    print(f"  wrote {target}/plan.csv, plan.json, figures/")


def _run(scenario_file: Path, out: Path | None, assignments: list[str], reference: bool, fmi: int = 2) -> int:
    from .figure_worker import FigureWorker

    with FigureWorker() as figures:  # first: it imports matplotlib while this process imports the rest
        from .run import run_scenario

        target, report = run_scenario(scenario_file, out, assignments, ROOT, reference=reference, fmi=fmi,
                                      figures=figures)
    error = report["tip_error_mm"]
    print(f"{report['name']}: {report['wall_time_s']:.2f} s wall time, {report['real_time_factor']:.1f} x real time")
    print(f"  tip error [mm]   max x {error['max_x']:.1f}   max z {error['max_z']:.1f}   rms {error['rms']:.1f}   "
          f"max distance {error['max_distance']:.1f}   (tracked phases, outside soil contact)")
    relief, margin = min(report["relief_margin_bar"].items(), key=lambda item: item[1])
    print(f"  closest to its relief setting: {relief}, {margin:+.1f} bar" + ("  (EXCEEDED)" if margin < 0 else ""))
    print(f"  pump energy {report['pump_energy_kJ']:.1f} kJ, peak pump pressure {report['peak_pressure_bar']['pump']:.0f} bar, "
          f"payload {report['payload_max_kg']:.0f} kg, interface mismatch {report['interface_energy_mismatch_J']:.2f} J")
    if reference:
        error, pressure = report["cosim_error_mm"], report["cosim_port_pressure_difference_bar"]
        print(f"  against the monolithic reference ({report['reference']['wall_time_s']:.1f} s): tip distance max "
              f"{error['max']:.3f} mm, rms {error['rms']:.3f} mm; largest port pressure difference "
              f"{pressure['max']:.2f} bar ({pressure['port']} at {pressure['time_s']:.2f} s)")
        print("  per phase, max / rms [mm]:  " + "   ".join(
            f"{name} {values['max']:.3f} / {values['rms']:.3f}" for name, values in error["per_phase"].items()))
    print(f"  wrote {target}/timeseries.csv, summary.json, figures/"
          + (", timeseries_reference.csv" if reference else ""))
    return 0


def _export(scenario_file: Path, out: Path | None, assignments: list[str]) -> int:
    from .planning import plan_scenario
    from .run import checked_parameters
    from .scenario import load_scenario
    from .ssp import export
    from .system import load_system

    scenario = load_scenario(scenario_file)
    system = load_system()
    parameters = checked_parameters(scenario, system, assignments)
    plan = plan_scenario(scenario)
    target = export(system, scenario, plan, parameters, out or ROOT / "results" / f"{scenario.name}.ssp")
    print(f"{scenario.name}: wrote {target} ({target.stat().st_size / 1e6:.1f} MB): {len(system.components)} FMUs, "
          f"{len(system.connections)} connections, {len(system.parameters)} system parameters, "
          f"{plan.time[-1] - plan.time[0]:g} s at {scenario.run.macro_step * 1e3:g} ms macro steps")
    return 0


def _sweep(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.report is not None:
        if args.sweep_file is not None or args.workers is not None or args.scheduler or args.out:
            parser.error("--report DIR takes no sweep file, --workers, --scheduler or --out")
        from .sweep_report import report

        print(f"{args.report}: wrote {_written(args.report, report(args.report))}")
        return 0
    if args.sweep_file is None:
        parser.error("give a sweep file, or --report DIR")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers {args.workers}: must be at least 1")
    if args.workers is not None and args.scheduler:
        parser.error("--workers is for the local cluster; a --scheduler brings its own workers")
    from .sweep import run_sweep
    from .sweep_file import load_sweep
    from .sweep_report import report
    from .sweep_store import DATABASE, SweepStore

    sweep = load_sweep(args.sweep_file)
    points = [sweep.run_parameters(point) for point in sweep.points()]
    out = args.out or ROOT / "results" / sweep.name
    started = time.perf_counter()
    run_sweep(points, sweep.scenario_path, out, {"sweep_file": sweep.text, "sweep_path": str(sweep.path)},
              args.workers, args.scheduler, progress=True)
    with SweepStore(out / DATABASE) as store:
        total, failed = store.count()
        failures = [row for row in store.rows() if row["status"] == "failed"]
    print(f"{sweep.name}: {len(points)} points, {total} runs stored ({failed} failed), "
          f"{time.perf_counter() - started:.1f} s")
    for row in failures[:3]:
        settings = ", ".join(f"{p.name}={row['parameters'][p.name]:g}" for p in sweep.parameters
                             if p.name in row["parameters"])  # the swept ones
        print(f"  failed: point {row['design_index']} ({settings}): {row['reason'].splitlines()[0]}")
    if len(failures) > 3:
        print(f"  ... and {len(failures) - 3} more failed (the reason column of runs.csv)")
    print(f"  wrote {out}/{DATABASE}, runs.csv, {_written(out, report(out))}")
    return 0


def _written(directory: Path, written: list[Path]) -> str:
    """The report's tables by name and its figures by count."""
    tables = [p.name for p in written if p.parent == directory]
    return ", ".join(tables) + f" and {len(written) - len(tables)} figures in {directory}/figures"


def _validate() -> int:
    from .fmu_validate import print_table, validate_all

    rows = validate_all(build_dir())
    print_table(rows)
    return int(any(problems for _, problems in rows))


def _build() -> int:
    build = build_dir()
    if not (build / "CMakeCache.txt").exists():
        subprocess.run(["cmake", "-S", str(ROOT / "fmus"), "-B", str(build), f"-DPython3_EXECUTABLE={sys.executable}"],
                       check=True)
    return subprocess.run(["cmake", "--build", str(build), "-j", "2"]).returncode


if __name__ == "__main__":
    sys.exit(main())
