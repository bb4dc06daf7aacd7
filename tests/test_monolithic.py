"""The monolithic reference (cosim.monolithic): the Hydraulics and Mechanics through Model Exchange
as one ODE for CVODE. It converges with its tolerance, the co-simulation converges to it with the
macro step, the FMI calls around it change nothing, and `excavator run --reference` reports it."""
from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.master import CoSimulation, Settings
from cosim.monolithic import Monolithic
from cosim.planning import plan_path
from cosim.project import ROOT
from cosim.reference import coupling_error, tip_distance
from cosim.results import read_csv
from cosim.run import run_scenario
from cosim.scenario import KeyPoint, load_scenario
from cosim.system import load_system

LEVELING = ROOT / "scenarios" / "leveling.toml"
NO_SOIL = {"mechanics.soil.profile_z[0]": -5.0}


@pytest.fixture(scope="module")
def system():
    return load_system()


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(LEVELING)


@pytest.fixture(scope="module")
def short_leveling(scenario):
    """The leveling line's first 0.6 m in 3 s, with the leveling's controller."""
    start = scenario.plan.keypoints[0].tip
    points = (KeyPoint(0.0, start, None), KeyPoint(3.0, start + np.array([-0.6, 0.0, 0.0]), None))
    return plan_path(dataclasses.replace(scenario.plan, keypoints=points), str(LEVELING), kin.default())


def simulate(kind, system, plan, scenario, **settings):
    simulation = kind(system, plan, Settings(**settings), {**scenario.parameters, **NO_SOIL})
    try:
        return simulation.run()
    finally:
        simulation.free()


@pytest.fixture(scope="module")
def reference(system, short_leveling, scenario):
    return simulate(Monolithic, system, short_leveling, scenario, algorithm="monolithic")


def test_the_reference_converges_with_its_tolerance(system, short_leveling, scenario, reference):
    """rtol 1e-8 (the default) against 1e-10: the tip within 0.01 mm, the port pressures within
    0.05 bar; and both are far from a loose 1e-4, so the tolerance is what sets the error."""
    tight = simulate(Monolithic, system, short_leveling, scenario, algorithm="monolithic", tolerance=1e-10)
    loose = simulate(Monolithic, system, short_leveling, scenario, algorithm="monolithic", tolerance=1e-4)
    error = coupling_error(reference, tight, short_leveling, system)
    assert error["cosim_error_mm"]["max"] < 0.01
    assert error["cosim_port_pressure_difference_bar"]["max"] < 0.05
    assert np.max(tip_distance(loose, tight, "mechanics")) > 10 * error["cosim_error_mm"]["max"]
    assert reference.integrator["jacobian_evaluations"] > 0 and reference.integrator["restarts"] == 600  # 3 s / 5 ms


def test_the_co_simulation_converges_to_the_reference(system, short_leveling, scenario, reference):
    """Gauss-Seidel converges to the reference at first order in the macro step: 0.156 mm at 1 ms on
    this faster line (the whole leveling: 0.04 mm), 0.079 at 0.5 ms (measured; 0.039 at 0.25 ms)."""
    errors = {}
    for step in (1e-3, 5e-4):
        result = simulate(CoSimulation, system, short_leveling, scenario, macro_step=step)
        errors[step] = np.max(tip_distance(result, reference, "mechanics"))
    assert 0.05 < errors[1e-3] < 0.3
    assert 0.4 < errors[5e-4] / errors[1e-3] < 0.6


def test_completed_integrator_steps_change_nothing(system, scenario, short_leveling):
    """fmi2CompletedIntegratorStep after every CVODE step (one step per solver call; the project's
    FMUs do not need it) gives the same results to the bit as the run to each segment's end."""
    plan = dataclasses.replace(short_leveling, **{f.name: getattr(short_leveling, f.name)[:51]
                                                  for f in dataclasses.fields(short_leveling)
                                                  if f.name in ("time", "tip", "tip_rate", "joints", "joint_rates",
                                                                "actuators", "actuator_rates")},
                               keypoint_times=np.array([0.0, 0.5]))

    class EveryStep(Monolithic):
        complete_every_step = True

    plain = simulate(Monolithic, system, plan, scenario, algorithm="monolithic")
    every = simulate(EveryStep, system, plan, scenario, algorithm="monolithic")
    assert plain.time[-1] == pytest.approx(0.5)
    for name, values in plain.columns.items():
        np.testing.assert_array_equal(every.columns[name], values, err_msg=name)


def test_excavator_run_reference(tmp_path):
    """--reference writes the reference's time series, the coupling error (overall and per phase,
    as recomputed here from the two files) and its figure; a scenario that is the reference itself
    is refused."""
    text = LEVELING.read_text().replace("time_s = 10.0", "time_s = 2.0").replace("[5500.0, 0.0, -1000.0]",
                                                                                 "[7100.0, 0.0, -1000.0]")
    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text(text)
    target, report = run_scenario(scenario_file, tmp_path / "out", [], ROOT, progress=False, reference=True)
    saved = json.loads((target / "summary.json").read_text())
    run, reference = read_csv(target / "timeseries.csv"), read_csv(target / "timeseries_reference.csv")
    distance = 1000.0 * np.sqrt(sum((run[f"mechanics.tip.{a}"] - reference[f"mechanics.tip.{a}"]) ** 2 for a in "xyz"))
    error = saved["cosim_error_mm"]
    csv_digits = 2e-8  # mm: the time series' 12 significant digits of a tip 7 m out, in both files
    assert error["max"] == pytest.approx(np.max(distance), rel=1e-6, abs=csv_digits)
    assert error["rms"] == pytest.approx(np.sqrt(np.mean(distance ** 2)), rel=1e-6, abs=csv_digits)
    assert set(error["per_phase"]) == {"line 1"} and error["per_phase"]["line 1"]["max"] == error["max"]
    assert 0.0 < error["max"] < 0.5
    ports = [n for n in run if re.fullmatch(r"hydraulics\.\w+\.p[AB]", n)]
    assert len(ports) == 10
    pressure = saved["cosim_port_pressure_difference_bar"]
    assert pressure["max"] == pytest.approx(max(np.max(np.abs(run[p] - reference[p])) for p in ports) / 1e5, rel=1e-6)
    assert saved["reference"]["tolerance"] == 1e-8 and saved["reference"]["rhs_us_per_evaluation"] > 0
    assert (target / "figures" / "coupling_error.png").stat().st_size > 10_000
    monolithic = tmp_path / "monolithic.toml"
    monolithic.write_text(text.replace('algorithm = "gauss-seidel"', 'algorithm = "monolithic"'))
    with pytest.raises(ValueError, match="is the reference itself"):
        run_scenario(monolithic, tmp_path / "refused", [], ROOT, progress=False, reference=True)
    assert not (tmp_path / "refused").exists()


def test_the_jacobian_from_directional_derivatives_couples_the_fmus(system, short_leveling, scenario):
    """The reference's Jacobian from the FMUs' directional derivatives, at the start: its coupling
    blocks (the hydraulics' rates by the mechanics' states through the lengths and velocities it is
    given, the mechanics' by the hydraulics' through the forces and port pressures) agree with
    forward difference quotients of the whole right-hand side (their own truncation error: 4e-5 of
    a row's largest entry). Each FMU's own partials: tests/test_directional_derivatives.py."""
    from cosim.monolithic import _CoupledODE

    simulation = Monolithic(system, short_leveling, Settings(algorithm="monolithic"),
                            {**scenario.parameters, **NO_SOIL})
    try:
        ode = _CoupledODE([simulation.instances[n] for n in system.coupled], simulation._links)
        assert ode.exact_jacobian
        y = ode.enter_continuous_time(0.0)
        ode.segment(0.0, 5e-3)
        n, rates = len(y), np.zeros(len(y))
        ode.rates(0.0, y, rates)
        assert ode.evaluate_jacobian(0.0, y) == 0
        exact = ode.jacobian_matrix.copy()
        ode.exact_jacobian = False
        assert ode.evaluate_jacobian(0.0, y) == 0
        quotients = ode.jacobian_matrix.copy()
    finally:
        simulation.free()
    hydraulic = len(simulation.system.component("hydraulics").description.derivatives)
    for rows, columns in ((slice(0, hydraulic), slice(hydraulic, n)), (slice(hydraulic, n), slice(0, hydraulic))):
        scale = np.max(np.abs(quotients[rows, columns]), axis=1, keepdims=True)
        assert np.max(scale) > 0.0
        assert np.max(np.abs(exact[rows, columns] - quotients[rows, columns]) / np.maximum(scale, 1e-300)) < 2e-4
