"""Every parameter of every FMU has a declared physical range, and the FMU works over all of it.

Each parameter in turn (the others at their start values) is set to its minimum, its maximum and
three values between; the FMU is initialized and stepped through 0.2 s of Co-Simulation with its
inputs held (inputs with a declared maximum half way from their start to it, so that the
hydraulics' valves are open and the attachment moves). A value the FMU accepts must give fmi2OK
on every call and a finite value of every Real variable after initialization and after the steps.
A value may also be refused, but only at initialization, with a logged reason: a parameter's range
is declared alone, and one value in range may still contradict another parameter's default (a
cylinder's minimum length above the initial length); the FMU's validate() says so. Each
parameter's own start value is always accepted.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_helpers import Instance, model_description

FMUS = ["Controller", "Hydraulics", "Mechanics", "Trajectory"]
STEP = 1e-3
STEPS = 200


def parameters(name: str):
    return [v for v in model_description(name).modelVariables if v.causality == "parameter"]


def trial_values(variable) -> list[float]:
    """min, max and three between: evenly spaced, or log-spaced for a positive range over decades."""
    lo, hi = float(variable.min), float(variable.max)
    if variable.type == "Integer":
        return sorted({int(lo), int(hi), int(round((lo + hi) / 2))})
    if lo > 0.0 and hi / lo > 100.0:
        between = np.geomspace(lo, hi, 5)[1:-1]
    else:
        between = np.linspace(lo, hi, 5)[1:-1]
    return [lo, *map(float, between), hi]


def cases():
    for name in FMUS:
        for variable in parameters(name):
            if variable.type in ("Real", "Integer"):
                yield pytest.param(name, variable.name, id=f"{name}:{variable.name}")


@pytest.mark.parametrize("name", FMUS)
def test_every_parameter_declares_a_finite_range(name):
    missing = [
        v.name for v in parameters(name)
        if v.type in ("Real", "Integer")
        and not (v.min is not None and v.max is not None and math.isfinite(float(v.min)) and math.isfinite(float(v.max)))
    ]
    assert missing == [], f"{name}: parameters without a finite min and max: {missing}"


def run(name: str, parameter: str, value: float) -> str | None:
    """None when the value is accepted and the run is finite; else the reason it was refused.
    A non-finite value or a failing call after an accepted initialization fails the test."""
    fmu = Instance(name)
    try:
        variable = fmu.variables[parameter]
        reals = [v for v in fmu.md.modelVariables if v.type == "Real"]
        refs = [v.valueReference for v in reals]
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.fmu.enterInitializationMode()
        try:
            if variable.type == "Integer":
                fmu.fmu.setInteger([variable.valueReference], [int(value)])
            else:
                fmu.fmu.setReal([variable.valueReference], [value])
            fmu.fmu.exitInitializationMode()
        except FMICallException:
            reason = fmu.errors()
            assert reason, f"{name}: {parameter} = {value!r} refused without a logged reason"
            return reason
        drive = [v for v in fmu.md.modelVariables if v.causality == "input" and v.type == "Real" and v.max is not None]
        if drive:
            fmu.fmu.setReal([v.valueReference for v in drive],
                            [float(v.start) + 0.5 * (float(v.max) - float(v.start)) for v in drive])
        values = np.array(fmu.fmu.getReal(refs))
        bad = [v.name for v, x in zip(reals, values) if not math.isfinite(x)]
        assert bad == [], f"{name}: {parameter} = {value!r}: not finite after initialization: {bad}"
        t = 0.0
        for _ in range(STEPS):
            try:
                fmu.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
            except FMICallException:
                pytest.fail(f"{name}: {parameter} = {value!r}: fmi2DoStep at t = {t:g} s failed: {fmu.errors()}")
            t += STEP
        values = np.array(fmu.fmu.getReal(refs))
        bad = [v.name for v, x in zip(reals, values) if not math.isfinite(x)]
        assert bad == [], f"{name}: {parameter} = {value!r}: not finite after {STEPS * STEP:g} s: {bad}"
        return None
    finally:
        fmu.free()


@pytest.mark.parametrize("name, parameter", list(cases()))
def test_the_fmu_works_over_the_whole_range_of(name, parameter):
    variable = {v.name: v for v in model_description(name).modelVariables}[parameter]
    if variable.min is None or variable.max is None:
        pytest.fail(f"{name}: {parameter} has no declared range")
    assert run(name, parameter, float(variable.start)) is None, f"{name}: the start value of {parameter} is refused"
    for value in trial_values(variable):
        run(name, parameter, value)
