"""The FMI 3.0 variants of the FMUs (build/fmus/fmi3/<Name>.fmu): the models' own C files under the
FMI 3.0 layer (fmus/common/fmu_fmi3.c) over the FMI 2.0 framework, described from the same
variable tables. FMPy validates them and simulates both interfaces of each, with moving inputs, to
the same numbers as the FMI 2.0 FMU, bit for bit (the same code computes them); the binary exports
every FMI 3.0 function and nothing else; what the models do not have is refused with a reason. The
master runs them (`excavator run --fmi 3`) to the FMI 2.0 result."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from cosim.planning import plan_scenario
from cosim.project import ROOT, build_dir
from cosim.run import simulate
from cosim.scenario import load_scenario
from cosim.system import fmi3_sources, load_system
from fmu_helpers import moving_plan

FMUS = ("Controller", "Trajectory", "Hydraulics", "Mechanics")
STOP = 0.3  # s
# the inputs FMPy moves in the simulations (signals of time), for the FMUs that have inputs
SIGNALS = {
    "Controller": {"boom.reference": lambda t: 2.5375 + 0.05 * np.sin(8 * t), "arm.length": lambda t: 2.845 + 0.01 * t,
                   "bucket.length": lambda t: 2.13 - 0.02 * np.sin(5 * t)},
    "Hydraulics": {"boom.command": lambda t: 0.5 * np.sin(20 * t), "arm.command": lambda t: -0.3 + t,
                   "boom.velocity": lambda t: 0.02 * np.cos(20 * t)},
    "Mechanics": {"boom.force": lambda t: 2e5 * (1 + np.sin(10 * t)), "swing.torque": lambda t: 1e4 * t},
}

# Int32 parameters set through fmi3SetInt32 (FMI 2.0: fmi2SetInteger)
START = {"Hydraulics": {"boom.count": 1, "arm.count": 2}, "Mechanics": {"boom.count": 1, "arm.count": 2}}


def fmi3(name: str) -> Path:
    return build_dir() / "fmus" / "fmi3" / f"{name}.fmu"


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory) -> dict[str, dict[str, Path]]:
    """Each FMU, both variants, unpacked; the Trajectories play the same moving plan."""
    directories: dict[str, dict[str, Path]] = {}
    for name in FMUS:
        for version, fmu in (("2", build_dir() / "fmus" / f"{name}.fmu"), ("3", fmi3(name))):
            directory = tmp_path_factory.mktemp(f"{name}{version}")
            with zipfile.ZipFile(fmu) as archive:
                archive.extractall(directory)
            if name == "Trajectory":
                moving_plan(directory / "resources" / "plan.csv", STOP)
            directories.setdefault(name, {})[version] = directory
    return directories


@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validates_the_fmi3_fmu_and_its_token_is_the_fmi2_guid(name):
    assert validate_fmu(str(fmi3(name))) == []
    description = read_model_description(str(fmi3(name)))
    assert description.fmiVersion == "3.0"
    assert description.guid == read_model_description(str(build_dir() / "fmus" / f"{name}.fmu")).guid
    fmi2_names = {v.name for v in read_model_description(str(build_dir() / "fmus" / f"{name}.fmu")).modelVariables}
    assert {v.name for v in description.modelVariables} == fmi2_names | {"time"}


def test_the_binary_exports_the_whole_fmi3_api_and_nothing_else(tmp_path):
    header = (ROOT / "fmus" / "common" / "fmi3" / "fmi3Functions.h").read_text()
    api = {line.split()[1].rstrip(";") for line in header.splitlines()
           if line.strip().startswith("FMI3_Export fmi3") and "TYPE" in line}
    api = {name.replace("TYPE", "") for name in api}
    for name in FMUS:
        with zipfile.ZipFile(fmi3(name)) as archive:
            binary = archive.read(f"binaries/x86_64-linux/{name}.so")
        path = tmp_path / f"{name}.so"
        path.write_bytes(binary)
        symbols = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True,
                                 check=True).stdout
        exported = {line.split()[-1] for line in symbols.splitlines() if line.split()[1] in "TtWi"}
        assert exported == api and len(api) > 70, sorted(exported ^ api)


def signals(name: str):
    if name not in SIGNALS:
        return None
    times = np.linspace(0.0, STOP, 31)
    columns = SIGNALS[name]
    rows = [(t, *(f(t) for f in columns.values())) for t in times]
    return np.array(rows, dtype=[("time", float)] + [(c, float) for c in columns])


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("name", FMUS)
def test_fmpy_simulates_the_fmi3_fmu_to_the_fmi2_results_bit_for_bit(unpacked, name, interface):
    results = {}
    for version, directory in unpacked[name].items():
        results[version] = simulate_fmu(str(directory), stop_time=STOP, output_interval=1e-3, fmi_type=interface,
                                        input=signals(name), solver="CVode", start_values=START.get(name, {}))
    fmi2, fmi3_result = results["2"], results["3"]
    assert fmi2.dtype.names == fmi3_result.dtype.names and len(fmi2) == len(fmi3_result) > 300
    for column in fmi2.dtype.names:
        np.testing.assert_array_equal(fmi3_result[column], fmi2[column], err_msg=column)
    moving = [c for c in fmi2.dtype.names if c != "time" and np.ptp(fmi2[c]) > 0]
    assert len(moving) >= 3, f"{name}: too few outputs move for the comparison to mean anything"


def test_what_the_models_do_not_have_is_refused_with_its_reason(unpacked):
    directory = unpacked["Controller"]["3"]
    description = read_model_description(str(directory / "modelDescription.xml"))
    messages = []
    slave = FMU3Slave(guid=description.guid, unzipDirectory=str(directory),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="controller")
    with pytest.raises(Exception):
        slave.instantiate(eventModeUsed=True, logMessage=lambda env, status, category, message: messages.append(message))
    assert any(b"no event mode in Co-Simulation" in m for m in messages), messages
    slave.instantiate(logMessage=lambda env, status, category, message: messages.append(message))
    slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.getFloat32([0])
    assert any(b"fmi3GetFloat32: the FMU has no variable of this type" in m for m in messages), messages
    time_reference = next(v.valueReference for v in description.modelVariables if v.name == "time")
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.025)
    assert slave.getFloat64([time_reference]) == [0.025]
    slave.terminate()
    slave.freeInstance()


def test_int32_parameters_are_set_and_read_through_fmi3(unpacked):
    directory = unpacked["Hydraulics"]["3"]
    description = read_model_description(str(directory / "modelDescription.xml"))
    references = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU3Slave(guid=description.guid, unzipDirectory=str(directory),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="hydraulics")
    slave.instantiate()
    slave.setInt32([references["boom.count"], references["arm.count"]], [1, 2])
    slave.enterInitializationMode(startTime=0.0)
    assert slave.getInt32([references["arm.count"], references["boom.count"]]) == [2, 1]
    slave.freeInstance()


@pytest.fixture(scope="module")
def held_leveling():
    """The leveling with held inputs: FMI 3.0 has no input derivatives to ramp them with."""
    scenario = load_scenario(ROOT / "scenarios" / "leveling.toml")
    scenario = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, interpolation="none"))
    return scenario, plan_scenario(scenario)


def test_the_master_runs_the_fmi3_fmus_to_the_fmi2_result(held_leveling):
    """The whole leveling through the master (its C step loop calling the FMI 3.0 FMUs through
    fmus/common/fmi3_adapter.c): the FMI 2.0 run's records to the bit (the target: 1e-9)."""
    scenario, plan = held_leveling
    fmi2_system = load_system()
    fmi3_system = load_system(sources=fmi3_sources(fmi2_system))
    assert {c.description.fmiVersion for c in fmi3_system.components} == {"3.0"}
    fmi2 = simulate(scenario, plan, fmi2_system, dict(scenario.parameters))
    fmi3_result = simulate(scenario, plan, fmi3_system, dict(scenario.parameters))
    assert fmi2.columns.keys() == fmi3_result.columns.keys()
    for name, values in fmi2.columns.items():
        np.testing.assert_array_equal(fmi3_result.columns[name], values, err_msg=name)
    tip = fmi2.columns["mechanics.tip.x"]
    assert np.ptp(tip) > 0.5  # the machine moves: metres of tip travel compared


def test_excavator_run_fmi3_refuses_ramped_inputs_with_the_way_out(tmp_path):
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(ROOT / "scenarios" / "leveling.toml"),
                           "--fmi", "3", "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    assert done.returncode != 0
    assert "FMI 3.0 has no input derivatives" in done.stderr and 'interpolation = "none"' in done.stderr
    assert not (tmp_path / "run").exists()
