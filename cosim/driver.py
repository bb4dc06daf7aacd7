"""The C driver (fmus/driver/driver.c, build/bin/excavator_driver): a co-simulation the master has set
up, run with the master's FMI calls and no Python, as the floor of the master's cost (bench/master.py)
and a check of its scheme (tests/test_driver.py). This module writes what the master set up (the FMUs
it unpacked, the start values it set, the connections, its step loop's links, its records) into the
driver's input, with the outputs of the plan component, which has no inputs, recorded at the sample
instants; the driver plays them back where the master calls that component."""
from __future__ import annotations

import ctypes
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .master import EXTRAPOLATION_WEIGHTS, CoSimulation, Link
from .project import build_dir

def driver_program() -> Path:
    path = build_dir() / "bin" / "excavator_driver"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: build the C code first (`make build` or `excavator build`)")
    return path


@dataclass
class DriverResult:
    loop_s: float  # the run's loop, the span of cosim.master.RunResult.wall_time
    loop_cpu_s: float  # the driver's CPU time in it
    columns: dict[str, NDArray[np.float64]]  # per `<instance>.<variable>`, at the record instants


def recorded_plan(simulation: CoSimulation) -> tuple[list[str], NDArray[np.float64]]:
    """The plan component's Real outputs at every sample instant of the run (row r at t0 + r H, as
    the master reads them there, before the component steps over [t0 + r H, t0 + (r + 1) H)) and
    after its last step, by stepping its instance of this simulation alone: which leaves the
    simulation fit only for free()."""
    system, settings = simulation.system, simulation.settings
    name = system.plan
    if any(c.end_component == name for c in system.connections):
        raise ValueError(f"{name} has inputs: its outputs cannot be recorded apart from the run")
    instance = simulation.instances[name]
    outputs = system.component(name).real_outputs()
    refs = instance.references(outputs)
    h, multiple, t0 = settings.macro_step, simulation.sample_multiple, float(simulation.plan.time[0])
    steps = int(round((float(simulation.plan.time[-1]) - t0) / h))
    instants = range(0, steps, multiple)
    rows = np.empty((len(instants) + 1, len(outputs)))
    values = (ctypes.c_double * len(outputs))()
    for r, k in enumerate(instants):
        t = t0 + k * h
        instance.get(refs, values, t)
        rows[r] = np.frombuffer(values, dtype=np.float64)
        instance.step(t, multiple * h)
    instance.get(refs, values, t0 + steps * h)
    rows[-1] = np.frombuffer(values, dtype=np.float64)
    return outputs, rows


def driver_input(simulation: CoSimulation, rows: NDArray[np.float64] | None) -> str:
    """The driver's input file (its format: read_set_up, read_stages and read_links in driver.c);
    rows: recorded_plan's, whose column j the driver's player gives as value reference j, or None
    for the plan's own FMU (its resources/plan.csv as the master wrote it)."""
    system, settings = simulation.system, simulation.settings
    played = system.plan if rows is not None else None
    rows = rows if rows is not None else np.empty((0, 0))
    names = [c.name for c in system.components]
    index = {name: i for i, name in enumerate(names)}
    column = {variable: j for j, variable in enumerate(system.component(system.plan).real_outputs())}
    h, t0 = settings.macro_step, float(simulation.plan.time[0])
    steps = int(round((float(simulation.plan.time[-1]) - t0) / h))
    every = max(1, int(round(settings.output_interval / h)))
    jacobi = settings.algorithm == "jacobi"
    lines = ["excavator_driver 2",
             f"run {steps} {h!r} {t0!r} {simulation.sample_multiple} {every}",
             f"scheme {int(jacobi)} {int(settings.extrapolation)} {int(settings.interpolation == 'derivatives')} "
             f"{float(EXTRAPOLATION_WEIGHTS[0])!r} {float(EXTRAPOLATION_WEIGHTS[1])!r}",
             f"recorded {rows.shape[0]} {rows.shape[1]}",
             *(" ".join(repr(float(x)) for x in row) for row in rows),
             f"instances {len(names)}"]
    for name in names:
        instance = simulation.instances[name]
        if name == played:
            lines.append(f"{name} recorded - -")
            continue
        identifier = instance.description.coSimulation.modelIdentifier
        binary = instance.unpacked / "binaries" / "linux64" / f"{identifier}.so"
        lines.append(f"{name} {binary} {instance.description.guid} {(instance.unpacked / 'resources').resolve().as_uri()}")
    starts = []
    for name in names:  # as cosim.master.Instance.set_named: the Real values, then the Integer ones
        if name == played:  # the recording holds what its own were
            continue
        values = {**simulation.initial_pose.get(name, {}), **simulation.parameters[name]}
        variables = simulation.instances[name].variables
        for wanted in ("Real", "Integer"):
            for variable, value in values.items():
                if (variables[variable].type == "Integer") == (wanted == "Integer"):
                    number = repr(float(value)) if wanted == "Real" else str(int(value))
                    starts.append(f"{index[name]} {wanted} {variables[variable].valueReference} {number}")
    lines += [f"starts {len(starts)}", *starts]

    def refs(name: str, variables: list[str]) -> list[str]:
        if name == played:
            return [str(column[v]) for v in variables]
        return [str(simulation.instances[name].variables[v].valueReference) for v in variables]

    lines.append(f"connections {len(system.connections)}")
    for c in system.connections:
        lines.append(f"{index[c.start_component]} {refs(c.start_component, [c.start_variable])[0]} "
                     f"{index[c.end_component]} {refs(c.end_component, [c.end_variable])[0]}")

    def link_refs(link: Link) -> list[str]:
        by_reference = {v.valueReference: n for n, v in link.source.variables.items()}
        return [*refs(link.source.name, [by_reference[r] for r in link.source_refs]),
                *(str(r) for r in link.target_refs)]

    links = simulation._links
    lines.append(f"sampled {len(system.sampled)}")
    for name in system.sampled:
        lines.append(f"{index[name]} {len(links[name])}")
        for link in links[name]:
            lines.append(" ".join([str(index[link.source.name]), str(index[link.target.name]),
                                   str(len(link.source_refs)), *link_refs(link)]))
    lines.append(f"stages {len(system.coupled)}")
    offset = 0
    for name in system.coupled:  # the columns as cosim.master.CoSimulation.run gives them
        lines.append(f"{index[name]} {len(links[name])}")
        for link in links[name]:
            lines.append(" ".join([str(index[link.source.name]), str(index[link.target.name]),
                                   str(len(link.source_refs)), str(offset), str(int(simulation._lagging(link, jacobi))),
                                   str(int(simulation._ramped(link))), *link_refs(link)]))
            offset += len(link.source_refs)
    lines.append(f"records {len(names)}")
    for name in names:
        outputs = system.component(name).real_outputs()
        lines.append(" ".join([str(index[name]), str(len(outputs)), *refs(name, outputs)]))
    return "\n".join(lines) + "\n"


def run_driver(simulation: CoSimulation, replay_plan: bool = True) -> DriverResult:
    """The driver's run of what this simulation set up (which it leaves fit only for free()): the
    plan's FMU replaced by its recorded outputs, or with replay_plan False run itself, which makes
    the driver's FMI calls the master's to the last one."""
    system = simulation.system
    text = driver_input(simulation, recorded_plan(simulation)[1] if replay_plan else None)
    with tempfile.TemporaryDirectory(prefix="cosim_driver_") as work:
        (Path(work) / "input.txt").write_text(text)
        done = subprocess.run([str(driver_program()), str(Path(work) / "input.txt"), str(Path(work) / "records")],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"the C driver failed: {done.stderr.strip()}")
        table = np.fromfile(Path(work) / "records", dtype=np.float64)
    names = [f"{c.name}.{v}" for c in system.components for v in c.real_outputs()]
    table = table.reshape(-1, len(names))
    keyword, wall, cpu = done.stdout.split()
    if keyword != "loop_s":
        raise RuntimeError(f"the C driver printed {done.stdout!r}")
    return DriverResult(float(wall), float(cpu), {name: table[:, j] for j, name in enumerate(names)})
