"""Bounded calls and exact time comparisons (issue 16, item 2).

No FMI call may work without bound whatever its arguments: fmi2DoStep refuses (fmi2Discard, back at
the step's start, with the reason) a step holding more than 10000 time events (fmu_fmi2.c) or
needing more integrator steps than the model's budget (Mechanics 3000, Hydraulics 5000); the
Controller's sample time has physical bounds. These tests assert the refusals and the work counts;
bench/bounded_calls.py measures how long the calls take.

Time comparisons hold to a few units in the last place of the times (fmu_fmi2.c, time_tolerance),
so that the Controller samples at its instants t_0 + k Ts at any start time: the same samples in
the same steps, and the same commands, at startTime 0, 1e6 and 1e9 s.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime

from fmu_helpers import Instance, fails

MAX_TIME_EVENTS = 10000
MECHANICS_MAX_STEPS = 3000
HYDRAULICS_MAX_STEPS = 5000


def discarded(inst: Instance, t: float, h: float) -> str:
    """doStep(t, h) must return fmi2Discard and leave the FMU at t; its logged reason."""
    assert fails(inst.fmu.doStep, t, h) == 2
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t
    return inst.log[-1][2]


@pytest.mark.parametrize("h", [1e6, 1e300])
def test_controller_refuses_a_step_with_too_many_samples_and_stays_at_its_start(h):
    inst = Instance()
    inst.start(boom_reference=2.6, boom_length=2.5)
    before = inst.get("boom.command")
    reason = discarded(inst, 0.0, h)
    assert f"more than {MAX_TIME_EVENTS} time events (the next at 50.005000000000003 s): take shorter steps" in reason
    assert inst.get("boom.command") == before
    inst.free()


def test_the_event_budget_is_exactly_the_stated_one():
    """FmuFrameworkTest with an event every ms: a step holding 9999 events passes, one holding
    10001 is refused; nothing else in the model limits the step."""
    for end, expected in ((9.9995, 9999), (10.0015, 10001)):
        inst = Instance("FmuFrameworkTest")
        inst.start(period=1e-3, jump=0.0, x_limit=1e300, u=1.0)
        if expected <= MAX_TIME_EVENTS:
            inst.fmu.doStep(0.0, end)
            assert inst.get("y") == [pytest.approx(1.0 - math.exp(-end / 0.5), abs=1e-12)]
        else:
            assert f"more than {MAX_TIME_EVENTS} time events (the next at 10.000999999999999 s)" in discarded(inst, 0.0, end)
            assert inst.get("y") == [0.0]
        inst.free()


@pytest.mark.parametrize("sample_time", [1e-12, 2.2e-308, 9.9e-5, 0.11])
def test_controller_sample_time_has_physical_bounds(sample_time):
    inst = Instance()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set_named({"sample_time": sample_time})
    assert fails(inst.fmu.exitInitializationMode) == 3
    assert "sample_time" in inst.errors() and "outside its allowed range [0.0001, 0.1" in inst.errors()
    inst.free()


@pytest.mark.parametrize("sample_time", [1e-4, 0.1])
def test_controller_sample_time_bounds_are_accepted(sample_time):
    inst = Instance()
    inst.start(sample_time=sample_time)
    inst.fmu.doStep(0.0, 0.2)
    assert math.isfinite(inst.get("boom.command")[0])
    inst.free()


@pytest.mark.parametrize("h", [1e6, 1e300])
def test_mechanics_refuses_a_huge_step_before_any_work(h):
    inst = Instance("Mechanics")
    inst.start()
    before = inst.get("joint.theta2", "solver.accepted_steps")
    reason = discarded(inst, 0.0, h)
    assert f"need more than {MECHANICS_MAX_STEPS} integrator steps of at most 0.001 s" in reason
    assert inst.get("joint.theta2", "solver.accepted_steps") == before
    inst.free()


def test_mechanics_crawling_integrator_ends_at_its_budget():
    inst = Instance("Mechanics")
    inst.fmu.setupExperiment(tolerance=1e-15, startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    assert f"more than {MECHANICS_MAX_STEPS} integrator steps between t = 0 and 2 s" in discarded(inst, 0.0, 2.0)
    inst.free()
    inst = Instance("Mechanics")  # the same step at the default tolerance passes within the budget
    inst.start()
    inst.fmu.doStep(0.0, 2.0)
    accepted, rejected = inst.get("solver.accepted_steps", "solver.rejected_steps")
    assert 2000 <= accepted + rejected <= MECHANICS_MAX_STEPS
    inst.free()


def test_hydraulics_huge_or_crawling_steps_end_at_the_budget():
    inst = Instance("Hydraulics")
    inst.start()
    assert f"TR-BDF2: {HYDRAULICS_MAX_STEPS} steps from t = 0 s did not reach 1.0000000000000001e+300 s" in \
        discarded(inst, 0.0, 1e300)
    inst.free()
    inst = Instance("Hydraulics")
    inst.fmu.setupExperiment(tolerance=1e-15, startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.set(boom_command=1.0, arm_command=-1.0)
    assert f"TR-BDF2: {HYDRAULICS_MAX_STEPS} steps from t = 0 s did not reach 10 s" in discarded(inst, 0.0, 10.0)
    inst.free()
    inst = Instance("Hydraulics")  # a long step at the default tolerance: the steps grow, it passes
    inst.start()
    inst.set(boom_command=1.0, arm_command=-1.0)
    inst.fmu.doStep(0.0, 1e6)
    assert math.isfinite(inst.get("boom.pA")[0])
    inst.free()


def sampled_run(start_time: float, steps: int = 100, h: float = 1e-3) -> tuple[list[int], np.ndarray]:
    """The Controller from start_time with a moving measurement: the samples taken in each step
    (from its log) and the commands after each step."""
    inst = Instance(logging_on=True)
    inst.start(start_time=start_time, boom_reference=2.6, boom_length=2.5, arm_reference=1.9, arm_length=2.0)
    vr_in, vr_out = inst.vr("boom.length", "arm.length"), inst.vr("boom.command", "arm.command")
    samples, commands = [], []
    for k in range(steps):
        inst.fmu.setReal(vr_in, [2.5 + 0.01 * math.sin(0.37 * k), 2.0 - 0.005 * k / steps])
        logged = len(inst.log)
        inst.fmu.doStep(start_time + k * h, h)
        samples.append(sum("time event at" in m for _, _, m in inst.log[logged:]))
        commands.append(inst.fmu.getReal(vr_out))
    inst.free()
    return samples, np.array(commands)


def test_controller_samples_at_its_instants_at_any_start_time():
    """Ts = 5 ms, 1 ms steps: sample k is taken at the start of step 5 k (an event on a communication
    point), one per five steps. The discrete equations use Ts and the inputs, never t itself, so the
    same samples from the same inputs give the same commands bit for bit."""
    samples, commands = sampled_run(0.0)
    assert samples == [1 if k % 5 == 0 and k > 0 else 0 for k in range(100)]
    for start_time in (1e6, 1e9):
        samples_later, commands_later = sampled_run(start_time)
        assert samples_later == samples, start_time
        np.testing.assert_array_equal(commands_later, commands)
