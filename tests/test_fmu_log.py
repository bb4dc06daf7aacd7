"""Each FMU's log messages reach the instance that sent them, with several FMUs in one process
(cosim.fmu_log: FMPy's logger proxy keeps one Python logger per process)."""
from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from cosim.fmi2 import Slave
from cosim.master import CoSimulation, CoSimulationError, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario
from cosim.system import load_system

FMUS = ROOT / "build" / "fmus"
REFUSAL = "boom.bore = -1 m is outside its allowed range"


def slave(name: str, directory: Path, log: list[tuple[int, str]]) -> tuple[Slave, dict[str, int]]:
    description = read_model_description(str(FMUS / f"{name}.fmu"))
    unpacked = extract(str(FMUS / f"{name}.fmu"), str(directory / name))
    instance = Slave(Path(unpacked), name, description.guid, name.lower(), lambda status, message: log.append((status, message)))
    return instance, {v.name: v.valueReference for v in description.modelVariables}


def test_a_refusal_is_in_the_log_of_the_instance_that_refused_only():
    logs: dict[str, list[tuple[int, str]]] = {"Controller": [], "Hydraulics": []}
    with tempfile.TemporaryDirectory() as directory:
        instances = {name: slave(name, Path(directory), log) for name, log in logs.items()}
        try:
            for refused in ("Controller", "Hydraulics"):  # the first-created and the last-created instance
                instance, references = instances[refused]
                assert instance.setup_experiment(0.0) == 0 and instance.enter_initialization() == 0
                assert instance.set_real((ctypes.c_uint * 1)(references["boom.bore"]), (ctypes.c_double * 1)(-1.0)) == 0
                assert instance.exit_initialization() == 3
                assert [m for _, m in logs[refused] if REFUSAL in m], logs
            assert len(logs["Controller"]) == len(logs["Hydraulics"]) == 1, logs
        finally:
            for instance, _ in instances.values():
                instance.free()


def test_the_master_reports_the_refusing_fmu_with_its_message():
    scenario = load_scenario(ROOT / "scenarios" / "leveling.toml")
    with pytest.raises(CoSimulationError) as raised:
        # in its declared range, so the master passes it on, but thicker than the bore: the FMUs refuse it
        CoSimulation(load_system(), plan_scenario(scenario), Settings(), {"boom.rod": 0.2})
    assert raised.value.component == "controller"  # the first FMU the master reads from
    assert any("boom.rod = 0.2 m is outside its allowed range [0.02, 0.12) m: it must be smaller than boom.bore"
               in line for line in raised.value.log), str(raised.value)
