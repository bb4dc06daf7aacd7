"""The C driver (fmus/driver/driver.c, build/bin/excavator_driver): a co-simulation the master has set
up, run with the master's FMI calls and no Python, as the floor of the master's cost (bench/master.py)
and a check of its scheme (tests/test_driver.py). This module writes what the master set up (the FMUs
it unpacked, the start values it set, the connections, its step loop's links, its records) into the
driver's input, with the outputs of the plan component, which has no inputs, recorded at the sample
instants; the driver gives those where the master gives that component's outputs."""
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

RECORDED = -1  # the driver's source index of a recorded value


def driver_program() -> Path:
    path = build_dir() / "bin" / "excavator_driver"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: build the C code first (`make build` or `excavator build`)")
    return path


@dataclass
class DriverResult:
    loop_s: float  # the run's loop, the span of cosim.master.RunResult.wall_time
    columns: dict[str, NDArray[np.float64]]  # per `<instance>.<variable>` of the driven FMUs, at the record instants


def recorded_plan(simulation: CoSimulation) -> tuple[list[str], NDArray[np.float64]]:
    """The plan component's Real outputs at every sample instant of the run (row r at t0 + r H, as
    the master reads them there, before the component steps over [t0 + r H, t0 + (r + 1) H)), by
    stepping its instance of this simulation alone: which leaves the simulation fit only for free()."""
    system, settings = simulation.system, simulation.settings
    name = system.plan
    if any(c.end_component == name for c in system.connections):
        raise ValueError(f"{name} has inputs: its outputs cannot be recorded apart from the run")
    instance = simulation.instances[name]
    outputs = system.component(name).real_outputs()
    refs = instance.references(outputs)
    h, multiple, t0 = settings.macro_step, simulation.sample_multiple, float(simulation.plan.time[0])
    steps = int(round((float(simulation.plan.time[-1]) - t0) / h))
    rows = np.empty(((steps + multiple - 1) // multiple, len(outputs)))
    values = (ctypes.c_double * len(outputs))()
    for r, k in enumerate(range(0, steps, multiple)):
        t = t0 + k * h
        instance.get(refs, values, t)
        rows[r] = np.frombuffer(values, dtype=np.float64)
        instance.step(t, multiple * h)
    return outputs, rows


def driver_input(simulation: CoSimulation, recorded: list[str], rows: NDArray[np.float64]) -> str:
    """The driver's input file (its format: read_set_up and read_links in driver.c)."""
    system, settings = simulation.system, simulation.settings
    driven = [c.name for c in system.components if c.name != system.plan]
    index = {name: i for i, name in enumerate(driven)}
    column = {variable: j for j, variable in enumerate(recorded)}
    h, t0 = settings.macro_step, float(simulation.plan.time[0])
    steps = int(round((float(simulation.plan.time[-1]) - t0) / h))
    every = max(1, int(round(settings.output_interval / h)))
    jacobi = settings.algorithm == "jacobi"
    lines = ["excavator_driver 1",
             f"run {steps} {h!r} {t0!r} {simulation.sample_multiple} {every}",
             f"scheme {int(jacobi)} {int(settings.extrapolation)} {int(settings.interpolation == 'derivatives')} "
             f"{float(EXTRAPOLATION_WEIGHTS[0])!r} {float(EXTRAPOLATION_WEIGHTS[1])!r}",
             f"instances {len(driven)}"]
    for name in driven:
        instance = simulation.instances[name]
        identifier = instance.description.coSimulation.modelIdentifier
        binary = instance.unpacked / "binaries" / "linux64" / f"{identifier}.so"
        lines.append(f"{name} {binary} {instance.description.guid} {(instance.unpacked / 'resources').resolve().as_uri()}")
    starts = []
    for name in driven:  # as cosim.master.Instance.set_named: the Real values, then the Integer ones
        values = {**simulation.initial_pose.get(name, {}), **simulation.parameters[name]}
        variables = simulation.instances[name].variables
        for wanted in ("Real", "Integer"):
            for variable, value in values.items():
                if (variables[variable].type == "Integer") == (wanted == "Integer"):
                    number = repr(float(value)) if wanted == "Real" else str(int(value))
                    starts.append(f"{index[name]} {wanted} {variables[variable].valueReference} {number}")
    lines += [f"starts {len(starts)}", *starts, f"recorded {rows.shape[0]} {rows.shape[1]}"]
    lines += [" ".join(repr(float(x)) for x in row) for row in rows]

    def source(name: str, variable: str) -> str:
        if name == system.plan:
            return f"{RECORDED} {column[variable]}"
        return f"{index[name]} {simulation.instances[name].variables[variable].valueReference}"

    lines.append(f"connections {len(system.connections)}")
    for c in system.connections:
        target = simulation.instances[c.end_component].variables[c.end_variable].valueReference
        lines.append(f"{source(c.start_component, c.start_variable)} {index[c.end_component]} {target}")

    def refs(link: Link) -> list[str]:
        if link.source.name == system.plan:
            names = {v.valueReference: n for n, v in link.source.variables.items()}
            return [str(column[names[r]]) for r in link.source_refs]
        return [str(r) for r in link.source_refs]

    links = simulation._links
    sampled = [str(index[name]) for name in system.sampled if name != system.plan]
    lines.append(" ".join(["sampled", str(len(sampled)), *sampled]))
    sampled_links = [link for name in system.sampled for link in links[name]]
    lines.append(f"sampled_links {len(sampled_links)}")
    for link in sampled_links:
        from_plan = link.source.name == system.plan
        lines.append(" ".join([str(RECORDED if from_plan else index[link.source.name]), str(index[link.target.name]),
                               str(len(link.source_refs)), *refs(link), *(str(r) for r in link.target_refs)]))
    lines.append(f"stages {len(system.coupled)}")
    offset = 0
    for name in system.coupled:  # the columns as cosim.master.CoSimulation.run gives them
        lines.append(f"{index[name]} {len(links[name])}")
        for link in links[name]:
            lines.append(" ".join([str(index[link.source.name]), str(index[link.target.name]),
                                   str(len(link.source_refs)), str(offset), str(int(simulation._lagging(link, jacobi))),
                                   str(int(simulation._ramped(link))), *refs(link),
                                   *(str(r) for r in link.target_refs)]))
            offset += len(link.source_refs)
    lines.append(f"records {len(driven)}")
    for name in driven:
        outputs = system.component(name).real_outputs()
        lines.append(" ".join([str(index[name]), str(len(outputs)),
                               *(str(r) for r in simulation.instances[name].references(outputs))]))
    return "\n".join(lines) + "\n"


def run_driver(simulation: CoSimulation) -> DriverResult:
    """The driver's run of what this simulation set up (which it leaves fit only for free())."""
    system = simulation.system
    recorded, rows = recorded_plan(simulation)
    text = driver_input(simulation, recorded, rows)
    with tempfile.TemporaryDirectory(prefix="cosim_driver_") as work:
        (Path(work) / "input.txt").write_text(text)
        done = subprocess.run([str(driver_program()), str(Path(work) / "input.txt"), str(Path(work) / "records")],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"the C driver failed: {done.stderr.strip()}")
        table = np.fromfile(Path(work) / "records", dtype=np.float64)
    names = [f"{c.name}.{v}" for c in system.components if c.name != system.plan for v in c.real_outputs()]
    table = table.reshape(-1, len(names))
    keyword, seconds = done.stdout.split()
    if keyword != "loop_s":
        raise RuntimeError(f"the C driver printed {done.stdout!r}")
    return DriverResult(float(seconds), {name: table[:, j] for j, name in enumerate(names)})
