"""An FMU that hands the master a value that is not finite with fmi2OK (tests/corrupt_fmu.py): the
co-simulation's step loop, its sampled exchanges and records, the monolithic reference, `excavator
run` and a sweep's run all stop with the instance, the model, the variable and the time, and write
nothing."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from corrupt_fmu import corrupted_fmu
from cosim import cli
from cosim import kinematics as kin
from cosim import run as run_module
from cosim.engine import make_bundle, run_one
from cosim.master import CoSimulation, NonFiniteError, Settings
from cosim.monolithic import Monolithic
from cosim.planning import plan_path
from cosim.project import ROOT
from cosim.scenario import KeyPoint, load_scenario
from cosim.system import SYSTEM_FILE, load_system

LEVELING = ROOT / "scenarios" / "leveling.toml"
NO_SOIL = {"mechanics.soil.profile_z[0]": -5.0}
MODELS = {"trajectory": "Trajectory", "controller": "Controller", "hydraulics": "Hydraulics", "mechanics": "Mechanics"}


@pytest.fixture(scope="module")
def one_second():
    """The leveling's first 0.1 m in 1 s."""
    scenario = load_scenario(LEVELING)
    start = scenario.plan.keypoints[0].tip
    points = (KeyPoint(0.0, start, None), KeyPoint(1.0, start + np.array([-0.1, 0.0, 0.0]), None))
    return plan_path(dataclasses.replace(scenario.plan, keypoints=points), str(LEVELING), kin.default())


def corrupted_system(directory: Path, instance: str, variable: str, from_time: float, value: str):
    fmu = corrupted_fmu(ROOT / "build" / "fmus" / f"{MODELS[instance]}.fmu", variable, from_time, value, directory)
    return load_system(SYSTEM_FILE, {instance: fmu})


def stopped(simulation: CoSimulation) -> NonFiniteError:
    try:
        with pytest.raises(NonFiniteError) as caught:
            simulation.run()
    finally:
        simulation.free()
    return caught.value


# where each is caught: a mechanics output the hydraulics take (the C step loop, at the first
# macro step whose input it is, 0.501 s: 0.5005 lies between records and samples), and a
# hydraulics output the mechanics take after the hydraulics' step (its value at the step's end);
# with Jacobi and with interpolation the loop reads inputs in another place and order; a
# trajectory output the controller takes (the sampled exchange, at the next sample: every 5 ms),
# an output no one takes (the records, at the record instant)
CASES = {
    "step loop, nan": ("mechanics", "boom.velocity", 0.5005, "nan", Settings(), 0.501),
    "step loop, after its source's step": ("hydraulics", "boom.force", 0.5005, "nan", Settings(), 0.501),
    "step loop, jacobi, inf": ("mechanics", "arm.length", 0.5005, "inf", Settings(algorithm="jacobi"), 0.501),
    "step loop, interpolation": ("hydraulics", "boom.force", 0.5005, "nan", Settings(interpolation="derivatives"),
                                 0.501),
    "sampled input, inf": ("trajectory", "boom.reference", 0.5025, "inf", Settings(), 0.505),
    "record, -inf": ("mechanics", "tip.x", 0.5, "-inf", Settings(), 0.5),
}


@pytest.mark.parametrize("case", CASES)
def test_cosimulation_stops_at_a_value_that_is_not_finite(one_second, tmp_path, case):
    instance, variable, from_time, value, settings, caught_at = CASES[case]
    system = corrupted_system(tmp_path, instance, variable, from_time, value)
    error = stopped(CoSimulation(system, one_second, settings, NO_SOIL))
    assert (error.component, error.variable, error.function) == (instance, variable, "fmi2GetReal")
    assert error.time == pytest.approx(caught_at, abs=1e-12)
    assert str(error.value) == value and math.isnan(error.value) == (value == "nan")
    assert str(error).startswith(f"{instance} (model {MODELS[instance]}): fmi2GetReal gave "
                                 f"{variable} = {value}, which is not finite, at t = {caught_at:g} s")


@pytest.mark.parametrize("instance, variable", [("mechanics", "boom.velocity"), ("hydraulics", "boom.pA")])
def test_monolithic_reference_stops_at_a_value_that_is_not_finite(one_second, tmp_path, instance, variable):
    """An output one coupled FMU gives the other, in the right-hand side CVODE evaluates: the run
    stops at the first evaluation past the time the value goes bad (not a retry with smaller
    steps, which crept up to that time in 10^5 steps), with what CVODE said in the log."""
    system = corrupted_system(tmp_path, instance, variable, 0.5005, "nan")
    error = stopped(Monolithic(system, one_second, Settings(algorithm="monolithic"), NO_SOIL))
    assert (error.component, error.variable, error.function) == (instance, variable, "fmi2GetReal")
    assert 0.5005 - 1e-9 <= error.time <= 0.51
    assert "CVODE" in error.log[-1]


def test_monolithic_reference_checks_the_values_it_records(one_second, tmp_path):
    system = corrupted_system(tmp_path, "mechanics", "tip.z", 0.3, "inf")
    error = stopped(Monolithic(system, one_second, Settings(algorithm="monolithic"), NO_SOIL))
    assert (error.component, error.variable, error.time) == ("mechanics", "tip.z", pytest.approx(0.3, abs=1e-12))


def short_scenario(directory: Path) -> Path:
    text = LEVELING.read_text().replace("time_s = 10.0", "time_s = 1.0").replace("[5500.0, 0.0, -1000.0]",
                                                                                 "[7400.0, 0.0, -1000.0]")
    path = directory / "short.toml"
    path.write_text(text)
    return path


def test_excavator_run_reports_it_and_keeps_the_previous_results(tmp_path, monkeypatch, capsys):
    """`excavator run` with the misbehaving FMU in the system: exit status 1, the error naming the
    instance, the model, the variable and the time, no traceback; the results directory of an
    earlier run as it was, nothing else written beside it."""
    corrupted = corrupted_system(tmp_path / "fmu", "mechanics", "boom.velocity", 0.2005, "nan")
    scenario = short_scenario(tmp_path)
    out = tmp_path / "results" / "short"
    out.mkdir(parents=True)
    (out / "summary.json").write_text('{"earlier": true}\n')
    monkeypatch.setattr(run_module, "load_system", lambda: corrupted)
    assert cli.main(["run", str(scenario), "--out", str(out)]) == 1
    stderr = capsys.readouterr().err
    assert stderr.startswith("excavator: error: mechanics (model Mechanics): fmi2GetReal gave "
                             "boom.velocity = nan, which is not finite, at t = 0.201 s")
    assert "Traceback" not in stderr
    assert [p.name for p in (tmp_path / "results").iterdir()] == ["short"]
    assert [p.name for p in out.iterdir()] == ["summary.json"]
    assert (out / "summary.json").read_text() == '{"earlier": true}\n'


def test_a_sweep_run_fails_with_its_parameters_and_the_reason(tmp_path):
    """The sweep's run of a point (cosim.engine.run_one, what every worker runs and the database
    stores): failed, its parameters kept, the reason the error `excavator run` prints."""
    corrupted = corrupted_fmu(ROOT / "build" / "fmus" / "Mechanics.fmu", "boom.velocity", 0.2005, "nan", tmp_path)
    system_file = tmp_path / "system.toml"
    system_file.write_text(SYSTEM_FILE.read_text().replace('"build/fmus/Mechanics.fmu"', f'"{corrupted}"'))
    bundle = make_bundle(short_scenario(tmp_path), system_file)
    record = run_one(bundle, {"controller.boom.ap": 6.5})
    assert (record.status, record.parameters, record.kpis) == ("failed", {"controller.boom.ap": 6.5}, {})
    assert record.reason.startswith("mechanics (model Mechanics): fmi2GetReal gave boom.velocity = "
                                    "nan, which is not finite, at t = 0.201 s")
