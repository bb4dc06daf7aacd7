"""`excavator export` (docs/system.md section 6): an SSP 1.0 archive that FMPy's SSP reader
validates, and that FMPy's own SSP master runs to the project's result."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv
from lxml import etree

from cosim.master import CoSimulation, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario
from cosim.ssp import RUN_ANNOTATION, SSC, SSD, fmpy_parameter_set
from cosim.system import load_system

LEVELING = ROOT / "scenarios" / "leveling.toml"


@pytest.fixture(scope="module")
def archive(tmp_path_factory) -> Path:
    target = tmp_path_factory.mktemp("ssp") / "leveling.ssp"
    result = subprocess.run([sys.executable, "-m", "cosim.cli", "export", str(LEVELING), "--out", str(target)],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stdout and "23 system parameters" in result.stdout
    return target


@pytest.fixture(scope="module")
def leveling_plan():
    """The leveling's plan, made once for the module (its pitch optimisation: a second or two)."""
    return plan_scenario(load_scenario(LEVELING))


def test_the_archive_holds_the_system(archive: Path):
    """Four FMUs under resources/, every connection, the system parameters as connected parameter
    connectors, units, and the experiment with its step; valid against FMPy's SSP 1.0 schemas."""
    system = load_system()
    with zipfile.ZipFile(archive) as zipped:
        names = set(zipped.namelist())
        root = etree.fromstring(zipped.read("SystemStructure.ssd"))
    assert names == {"SystemStructure.ssd", "resources/leveling.ssv"} | {
        f"resources/{c.source.name}" for c in system.components}
    structure = read_ssd(str(archive), validate=True)
    top = structure.system
    assert [e.name for e in top.elements] == [c.name for c in system.components]
    assert {c.name for c in top.connectors} == {p.name for p in system.parameters}
    assert all(c.kind == "parameter" for c in top.connectors)
    bindings = sum(len(p.bindings) for p in system.parameters)
    assert len(top.connections) == len(system.connections) + bindings
    bore = [(c.endElement, c.endConnector) for c in top.connections if c.startConnector == "boom.bore"
            and c.startElement is None]
    assert bore == [("controller", "boom.bore"), ("hydraulics", "boom.bore"), ("mechanics", "boom.bore")]
    units = {u.get("name") for u in root.iter(f"{{{SSC}}}Unit")}
    assert {"m", "Pa", "N", "N.m", "rad"} <= units
    experiment = root.find(f"{{{SSD}}}DefaultExperiment")
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == 10.0
    run = experiment.find(f".//{{{SSC}}}Annotation[@type='{RUN_ANNOTATION}']/run")
    assert float(run.get("macroStep")) == 1e-3 and run.get("algorithm") == "gauss-seidel"


def test_the_parameter_values_carry_the_scenario_and_its_start(archive: Path, leveling_plan):
    """The .ssv: the system parameters once, the scenario's own values, the plan's first pose and
    the start the FMUs computed for it (the holding forces, the connected inputs' initial values),
    as the project's own initialization has them."""
    values = {p.name: p for p in read_ssv(str(archive), resource="resources/leveling.ssv").parameters}
    system = load_system()
    assert values["boom.bore"].type == "Real" and float(values["boom.bore"].value) == system.parameter("boom.bore").default
    assert values["boom.count"].type == "Integer" and values["boom.count"].value == "2"
    assert "hydraulics.boom.bore" not in values, "a bound parameter appears once, by its system name"
    scenario = load_scenario(LEVELING)
    for name, value in scenario.parameters.items():
        assert float(values[name].value) == value
    simulation = CoSimulation(system, leveling_plan, Settings(), scenario.parameters)
    try:
        for (component, variable), value in simulation.connected_start.items():
            assert float(values[f"{component}.{variable}"].value) == value, f"{component}.{variable}"
        for component, pose in simulation.initial_pose.items():
            for variable, value in pose.items():
                assert float(values[f"{component}.{variable}"].value) == value
    finally:
        simulation.free()
    assert float(values["hydraulics.initial.boom.force"].value) > 1e5, "the boom's holding force"
    resolved = {p.name: p.value for p in fmpy_parameter_set(archive).parameters}
    assert resolved["controller.boom.bore"] == resolved["mechanics.boom.bore"] == values["boom.bore"].value
    assert "boom.bore" not in resolved


def test_fmpy_runs_the_exported_leveling(archive: Path, leveling_plan):
    """FMPy's own SSP master (its Jacobi loop at 1 ms, the parameter values from the archive)
    runs the leveling's first half (the start from rest and the first metre of the line), the tip
    within 2 mm of `excavator run`'s Jacobi co-simulation (measured: 0.80 mm, at 0.12 s, the
    largest over the whole 10 s too). The half: FMPy's loop takes 1.5 ms a macro step."""
    scenario = load_scenario(LEVELING)
    plan = leveling_plan
    step, stop = 1e-3, 5.0
    fmpy = simulate_ssp(str(archive), stop_time=stop, step_size=step, parameter_set=fmpy_parameter_set(archive))
    ours_simulation = CoSimulation(load_system(), plan, Settings(algorithm="jacobi"), scenario.parameters)
    try:
        ours = ours_simulation.run()
    finally:
        ours_simulation.free()
    # FMPy records each row after the step that starts at the row's time
    times = fmpy["time"] + step
    assert times[-1] == pytest.approx(stop, abs=1.5 * step)
    compared = ours.time <= times[-1]
    tip = np.column_stack([np.interp(ours.time[compared], times, fmpy[f"mechanics.tip.{a}"]) for a in "xyz"])
    expected = np.column_stack([ours.columns[f"mechanics.tip.{a}"][compared] for a in "xyz"])
    distance = np.linalg.norm(tip - expected, axis=1)
    assert np.max(distance) < 2e-3
    assert np.linalg.norm(expected[-1] - expected[0]) > 0.95, "the tip travelled the first metre of the line"


def test_a_bad_export_is_one_line_and_writes_nothing(tmp_path: Path, capfd):
    """An unknown or bound parameter is a one-line error naming it; no archive, no staging file.
    (The command in this process: its exit status as a process is the archive fixture's.)"""
    from cosim import cli

    target = tmp_path / "out.ssp"
    for assignment, message in (("boom.bor=0.1", "did you mean boom.bore"),
                                ("mechanics.boom.bore=0.1", "bound to the system parameter boom.bore")):
        capfd.readouterr()
        assert cli.main(["export", str(LEVELING), "--out", str(target), "--set", assignment]) == 2
        error = capfd.readouterr().err
        assert len(error.strip().splitlines()) == 1
        assert message in error
    assert not list(tmp_path.iterdir())
