"""The FMI framework's cost per macro step (fmus/common/fmu_fmi2.c): every call the master's C step
loop makes on each FMU of the system, timed in C one by one, against a baseline build in the same run.

    .venv/bin/python bench/fmi_calls.py [--baseline OTHER_BUILD] [--steps 20000] [--repeats 3]

bench/fmi_calls.c (compiled here with cc) loads an FMU's binary and makes the calls of
fmus/common/coupling.c: fmi2SetReal of the inputs the system connects, fmi2SetRealInputDerivatives
of the ramped ones (interpolation = "derivatives": the links between coupled components), fmi2DoStep,
fmi2GetReal of the connected outputs and fmi2GetRealOutputDerivatives of the ramped ones. The inputs
keep their values after initialization (the machine at rest): what is measured is the framework's
work around a model step that costs little. Per call: the median over the steps in ns (best of
--repeats runs, interleaved with the baseline's), and with valgrind installed the instructions per
step (callgrind, inclusive; for fmi2DoStep also without the model's advance() and evaluate(), the
framework's own share), which the load of other jobs does not disturb.

--baseline: the build directory of an earlier commit (its fmus/*.fmu), e.g. from a `git worktree`.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from cosim.project import ROOT
from cosim.system import System, load_system

SOURCE = ROOT / "bench" / "fmi_calls.c"
HEADERS = ROOT / "fmus" / "common" / "fmi2"
CALLS = ("fmi2SetReal", "fmi2SetRealInputDerivatives", "fmi2DoStep", "fmi2GetReal", "fmi2GetRealOutputDerivatives")
MODEL_PARTS = ("advance", "evaluate")


@dataclass(frozen=True)
class Exchange:
    """The value references the master's loop passes to one component."""
    inputs: list[int]
    outputs: list[int]
    input_rates: list[int]
    output_rates: list[int]


def exchanges(system: System) -> dict[str, Exchange]:
    found = {c.name: Exchange([], [], [], []) for c in system.components}
    for connection in system.connections:
        if connection.at_initialization:
            continue
        source, target = system.component(connection.start_component), system.component(connection.end_component)
        out_vr = source.variables[connection.start_variable].valueReference
        in_vr = target.variables[connection.end_variable].valueReference
        ramped = source.name in system.coupled and target.name in system.coupled
        if out_vr not in found[source.name].outputs:
            found[source.name].outputs.append(out_vr)
            if ramped:
                found[source.name].output_rates.append(out_vr)
        found[target.name].inputs.append(in_vr)
        if ramped:
            found[target.name].input_rates.append(in_vr)
    return found


def unpack(fmu: Path, into: Path) -> tuple[Path, str, float]:
    """(the binary, the GUID, the default step size) of an FMU unpacked into `into`."""
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(into)
    description = read_model_description(str(into))
    identifier = description.coSimulation.modelIdentifier
    step = description.defaultExperiment.stepSize if description.defaultExperiment else None
    return into / "binaries" / "linux64" / f"{identifier}.so", description.guid, float(step or 1e-3)


def refs(values: list[int]) -> str:
    return ",".join(str(v) for v in values) if values else "-"


def command(host: Path, binary: Path, guid: str, steps: int, step: float, exchange: Exchange) -> list[str]:
    resources = (binary.parent.parent.parent / "resources").as_uri()
    return [str(host), str(binary), guid, resources, str(steps), repr(step), refs(exchange.inputs),
            refs(exchange.outputs), refs(exchange.input_rates), refs(exchange.output_rates)]


def timed(arguments: list[str]) -> dict[str, float]:
    done = subprocess.run(arguments, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{Path(arguments[1]).name}: {done.stderr.strip()}")
    return {fields[0]: float(fields[1]) for fields in (line.split() for line in done.stdout.splitlines())}


def instructions(arguments: list[str], steps: int) -> dict[str, float] | None:
    """Instructions per step of each call and of the model's parts (inclusive), by callgrind."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(tmp) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={profile}", *arguments],
                       capture_output=True, check=True)
        report = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(profile)],
                                capture_output=True, text=True, check=True).stdout
    counts: dict[str, float] = {}
    for line in report.splitlines():
        fields = line.split()
        if len(fields) >= 3 and fields[0].replace(",", "").isdigit():
            name = (fields[-2] if fields[-1].startswith("[") else fields[-1]).split(":")[-1]
            if name in CALLS + MODEL_PARTS and name not in counts:
                counts[name] = int(fields[0].replace(",", "")) / steps
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="build directory of an earlier commit")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    system = load_system()
    exchange = exchanges(system)
    builds = {"now": ROOT / "build"} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    with tempfile.TemporaryDirectory() as tmp:
        host = Path(tmp) / "fmi_calls"
        subprocess.run(["cc", "-O2", "-std=c99", f"-I{HEADERS}", str(SOURCE), "-o", str(host), "-ldl"], check=True)
        print(f"per macro step: median ns over {args.steps} steps (best of {args.repeats}); instructions (callgrind)")
        for component in system.components:
            runs = {}
            for label, build in builds.items():
                binary, guid, default_step = unpack(build / "fmus" / component.source.name, Path(tmp) / label /
                                                    component.name)
                step = 1e-3 if component.name in system.coupled else default_step
                runs[label] = command(host, binary, guid, args.steps, step, exchange[component.name])
            best: dict[str, dict[str, float]] = {label: {} for label in runs}
            for _ in range(args.repeats):
                for label, arguments in runs.items():
                    for call, ns in timed(arguments).items():
                        best[label][call] = min(best[label].get(call, ns), ns)
            counts = {label: instructions(arguments[:4] + [str(min(args.steps, 2000))] + arguments[5:],
                                          min(args.steps, 2000)) for label, arguments in runs.items()}
            e = exchange[component.name]
            print(f"\n{component.name} ({len(e.inputs)} inputs, {len(e.input_rates)} ramped; {len(e.outputs)} "
                  f"outputs, {len(e.output_rates)} ramped)")
            print(f"  {'call':<30}" + "".join(f"{label + ' ns':>13}{label + ' instr':>15}" for label in runs)
                  + ("   ratio ns  ratio instr" if len(runs) > 1 else ""))
            rows = list(CALLS) + ["fmi2DoStep without the model"]
            for call in rows:
                cells, values = "", []
                for label in runs:
                    count = counts[label]
                    if call == rows[-1]:
                        ns = float("nan")
                        n = (count["fmi2DoStep"] - sum(count.get(p, 0.0) for p in MODEL_PARTS)) if count else None
                        n = n if n is None or n >= 0 else None  # the model's own functions of those names nest
                    else:
                        ns = best[label].get(call, float("nan"))
                        n = count.get(call) if count else None
                    values.append((ns, n))
                    cells += f"{ns:13.0f}" + (f"{n:15.0f}" if n is not None else f"{'-':>15}")
                if len(values) > 1:
                    (a, na), (b, nb) = values[0], values[1]
                    cells += f"   {a / b:8.2f}" if b == b and b > 0 else f"   {'-':>8}"
                    cells += f"  {na / nb:11.2f}" if na and nb else f"  {'-':>11}"
                print(f"  {call:<30}{cells}")
            print(f"  (clock reading: {best['now'].get('clock', 0.0):.0f} ns, included in each timed call)")


if __name__ == "__main__":
    main()
