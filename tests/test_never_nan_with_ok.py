"""Never a non-finite Real with fmi2OK (issue 16, item 3), a guarantee of the framework
(fmus/common/fmu_fmi2.c) whatever the model computes: every getter that hands out Reals refuses a
non-finite one with fmi2Discard and a logged reason naming the variable, its value and the time;
fmi2ExitInitializationMode refuses (fmi2Error) to start from non-finite values; fmi2DoStep returns
fmi2Discard, back at the step's start, when a value it produced is not finite; and non-finite
values are refused where they are set.

The framework's test model FmuFrameworkTest (dx/dt = (u - x)/T, y = x) provokes the overflow
deterministically with finite arguments near the largest double; the machine's FMUs are driven with
absurd but finite values (Model Exchange states of 1e300, inputs of 1e300) that no declared range
can exclude.
"""
from __future__ import annotations

import ctypes
import math

import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime

from fmu_helpers import Instance, fails

BIG = 1.7e308  # (BIG - 0)/0.5 overflows to inf, BIG itself is finite


def reals(*values: float):
    return (ctypes.c_double * len(values))(*values)


def discards(inst: Instance, call, *args) -> str:
    """Run a call that must return fmi2Discard; its logged reason."""
    assert fails(call, *args) == 2
    return inst.log[-1][2]


def test_get_real_refuses_an_overflowed_derivative_in_model_exchange():
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start()
    inst.fmu.setTime(0.125)
    inst.set(u=BIG)  # der(x) = (u - x)/T = 3.4e308: inf
    reason = discards(inst, inst.fmu.getReal, inst.vr("der(x)"))
    assert reason == "fmi2GetReal: der(x) = inf at t = 0.125 s is not finite: the model's equations fail at these values"
    dx = reals(0.0)
    assert "der(x) = inf at t = 0.125 s" in discards(inst, inst.fmu.fmi2GetDerivatives, inst.fmu.component, dx, 1)
    assert inst.get("y") == [0.0] and inst.get("u") == [BIG]  # the finite ones still read OK
    inst.set(u=1.0)  # the instance is unharmed
    assert inst.get("der(x)") == [pytest.approx(2.0, abs=1e-15)]
    inst.free()


def test_model_exchange_states_and_directional_derivatives_are_guarded():
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start()
    fmu, c, x, dx = inst.fmu, inst.fmu.component, reals(math.inf), reals(0.0)
    assert fails(fmu.fmi2SetContinuousStates, c, x, 1) == 2  # refused where it is set
    assert "x = inf refused (not finite)" in inst.errors()
    x[0] = -BIG  # finite, but der(x) = (u - x)/T overflows
    fmu.fmi2SetContinuousStates(c, x, 1)
    x[0] = 0.0
    fmu.fmi2GetContinuousStates(c, x, 1)
    assert x[0] == -BIG
    assert "der(x) = inf" in discards(inst, fmu.fmi2GetDerivatives, c, dx, 1)
    x[0] = 0.0
    fmu.fmi2SetContinuousStates(c, x, 1)
    # d(der(x))/dx = -1/T = -2: a seed of 1e308 gives -2e308, which is no double
    reason = discards(inst, inst.fmu.getDirectionalDerivative, inst.vr("der(x)"), inst.vr("x"), [1e308])
    assert "the directional derivative of der(x) = -inf at t = 0 s" in reason
    assert inst.fmu.getDirectionalDerivative(inst.vr("der(x)"), inst.vr("x"), [1.0]) == [-2.0]
    inst.free()


def test_initialization_refuses_to_start_from_non_finite_values():
    inst = Instance("FmuFrameworkTest")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set_named({"u": BIG})
    assert fails(inst.fmu.getReal, inst.vr("der(x)")) == 2  # read during initialization: Discard
    assert fails(inst.fmu.exitInitializationMode) == 3
    assert "der(x) = inf at the start time 0 s is not finite" in inst.errors()
    inst.free()


def test_do_step_discards_a_non_finite_end_and_stands_at_the_step_start():
    inst = Instance("FmuFrameworkTest")
    inst.start(x_limit=BIG)
    inst.fmu.doStep(0.0, 0.1)
    x = inst.get("x")[0]
    state = inst.fmu.getFMUstate()
    inst.set(u=BIG)  # x(0.2) = u (1 - e^-0.2) is finite, der(x) = (u - x)/T is not
    reason = discards(inst, inst.fmu.doStep, 0.1, 0.1)
    assert reason.startswith("fmi2DoStep: step from 0.10000000000000001 s to 0.20000000000000001 s discarded: "
                             "der(x) = inf at its end is not finite; the FMU stands at 0.10000000000000001 s")
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.1
    assert inst.get("x") == [x]  # restored bit for bit
    assert fails(inst.fmu.doStep, 0.1, 0.1) == 3 and "step-failed state" in inst.errors()
    inst.fmu.setFMUstate(state)  # the importer's way on: its own state, a sane input
    inst.set(u=1.0)
    inst.fmu.doStep(0.1, 0.1)
    assert inst.get("y") == [pytest.approx(1.0 + (x - 1.0) * math.exp(-0.2), abs=1e-15)]
    inst.free()


def test_non_finite_values_are_refused_where_they_are_set():
    inst = Instance("FmuFrameworkTest")
    inst.start()
    for value in (math.nan, math.inf, -math.inf):
        assert fails(inst.fmu.setReal, inst.vr("u"), [value]) == 3
        assert "only finite values are accepted" in inst.log[-1][2]
        inst.fmu.reset()
        inst.start()
    inst.free()
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start()
    assert fails(inst.fmu.setTime, math.nan) == 3 and "it must be finite" in inst.errors()
    inst.free()
    inst = Instance("Hydraulics")
    inst.start()
    assert fails(inst.fmu.setRealInputDerivatives, inst.vr("boom.velocity"), [1], [math.inf]) == 3
    assert "der(boom.velocity) = inf refused" in inst.errors()
    inst.free()


@pytest.mark.parametrize("name", ["Hydraulics", "Mechanics"])
def test_states_of_1e300_in_the_machine_fmus_give_no_non_finite_value_with_ok(name):
    """Model Exchange states are the importer's: an absurd one cannot be refused by a range, so
    every Real read at it is either finite with OK or refused with a reason."""
    inst = Instance(name, kind="ME")
    inst.start()
    n = len(inst.md.derivatives)
    calculated = [v for v in inst.md.modelVariables if v.type == "Real" and v.causality not in ("parameter", "input")]
    refused = 0
    for i in range(n):
        x = (ctypes.c_double * n)()
        inst.fmu.fmi2GetContinuousStates(inst.fmu.component, x, n)
        x[i] = 1e300
        inst.fmu.fmi2SetContinuousStates(inst.fmu.component, x, n)
        for v in calculated:
            try:
                value = inst.fmu.getReal([v.valueReference])[0]
            except Exception as error:
                assert getattr(error, "status", None) == 2, v.name
                assert f"fmi2GetReal: {v.name} = " in inst.log[-1][2] and "at t = 0 s is not finite" in inst.log[-1][2]
                refused += 1
            else:
                assert math.isfinite(value), v.name
        inst.fmu.reset()
        inst.start()
    assert refused > 0  # the case of the issue is provoked, not avoided
    inst.free()


def test_hydraulics_input_of_1e300_discards_the_step_and_reads_no_non_finite_value():
    inst = Instance("Hydraulics")
    inst.start()
    before = inst.get("boom.pA")
    inst.set(boom_velocity=1e300)
    assert fails(inst.fmu.doStep, 0.0, 1e-3) == 2
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    assert inst.get("boom.pA") == before  # the step start, where the input was not yet in the states
    outputs = [v for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]
    for v in outputs:
        try:
            assert math.isfinite(inst.fmu.getReal([v.valueReference])[0]), v.name
        except Exception as error:
            assert getattr(error, "status", None) == 2 and v.name in inst.log[-1][2]
    inst.free()
