"""The C driver (fmus/driver/driver.c, cosim.driver): the master's set-up and run without Python.
Its records equal the master's to the last bit, for every scheme the step loop has: the driver
makes the same FMI calls on the same values (the same step loop, coupling.h, the plan's outputs
replayed as recorded), so any difference is a set-up, a link or a flag the two make differently.
That the step loop does the scheme the master's docstrings state is test_master's plain-loop test."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim.driver import run_driver
from cosim.master import CoSimulation, Settings
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario
from cosim.system import load_system

DIG_CYCLE = ROOT / "scenarios" / "dig_cycle.toml"


@pytest.fixture(scope="module")
def dig_start():
    """The dig cycle's plan from the dig's start (10 s) for 1.5 s: the bucket cuts the bench of soil."""
    scenario = load_scenario(DIG_CYCLE)
    plan = plan_scenario(scenario)
    keep = (plan.time >= 10.0) & (plan.time <= 11.5)
    window = dataclasses.replace(plan, **{f: getattr(plan, f)[keep] for f in
                                          ("time", "tip", "tip_rate", "joints", "joint_rates", "actuators",
                                           "actuator_rates")}, keypoint_times=np.array([10.0, 11.5]),
                                 phase_names=("dig",), phase_tracked=(False,))
    return scenario, window


@pytest.mark.parametrize("settings", [Settings(interpolation="derivatives"), Settings(),
                                      Settings(algorithm="jacobi", extrapolation=True),
                                      Settings(algorithm="jacobi", interpolation="derivatives")],
                         ids=["derivatives (the dig cycle's)", "held", "jacobi extrapolated", "jacobi derivatives"])
@pytest.mark.parametrize("replay_plan", [True, False], ids=["plan replayed", "plan FMU"])
def test_driver_records_equal_the_masters(dig_start, settings, replay_plan):
    scenario, plan = dig_start
    system = load_system()
    simulation = CoSimulation(system, plan, settings, scenario.parameters)
    try:
        master = simulation.run()
    finally:
        simulation.free()
    simulation = CoSimulation(system, plan, settings, scenario.parameters)
    try:
        driver = run_driver(simulation, replay_plan)
    finally:
        simulation.free()
    assert master.time[0] == 10.0 and master.time[-1] == pytest.approx(11.5)
    assert np.max(master.columns["mechanics.soil.depth"]) > 0.02  # the bucket is in the soil
    assert set(driver.columns) == set(master.columns)
    assert len(driver.columns) > 60 and driver.loop_s > 0.0
    different = [name for name, values in driver.columns.items() if not np.array_equal(values, master.columns[name])]
    assert not different
