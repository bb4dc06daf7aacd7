"""The Hydraulics and the Controller work over their whole declared ranges at once, not one
parameter at a time only (tests/test_parameter_ranges.py): every parameter at its min or its max
(drawn at random, seeded), or log-uniform between, with each rod a fraction of its bore so that
validate() accepts the set, while the inputs move (valve commands, cylinder and swing speeds;
references, measurements and pressures). Every call must return fmi2OK and every Real stay finite.
controller.sample_time keeps its default (its range is the sampling's own: test_controller.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_helpers import Instance, model_description

CYLINDERS = ("boom", "arm", "tele", "bucket")
STEP = 1e-3
STEPS = 500
SETS = 24


def parameter_set(name: str, rng: np.random.Generator, at_bounds: bool) -> dict[str, float]:
    variables = {v.name: v for v in model_description(name).modelVariables}
    values: dict[str, float] = {}
    for v in variables.values():
        if v.causality != "parameter" or v.name == "sample_time":
            continue
        lo, hi = float(v.min), float(v.max)
        if v.type == "Integer":
            values[v.name] = int(rng.integers(int(lo), int(hi) + 1))
        elif at_bounds:
            values[v.name] = lo if rng.random() < 0.5 else hi
        elif lo > 0.0 and hi / lo > 100.0:
            values[v.name] = float(np.exp(rng.uniform(math.log(lo), math.log(hi))))
        else:
            values[v.name] = float(rng.uniform(lo, hi))
    for c in CYLINDERS:  # a thin or a thick rod, inside the rod's own range
        rod = variables[f"{c}.rod"]
        values[rod.name] = min(float(rod.max), max(float(rod.min), values[f"{c}.bore"] * rng.choice([0.3, 0.9])))
    return values


def moving_inputs(name: str, rng: np.random.Generator, values: dict[str, float]) -> dict[str, float]:
    inputs: dict[str, float] = {}
    for v in model_description(name).modelVariables:
        if v.causality != "input":
            continue
        channel, _, quantity = v.name.partition(".")
        if quantity == "command":
            inputs[v.name] = float(rng.uniform(-1.0, 1.0))
        elif quantity == "velocity":
            inputs[v.name] = float(rng.uniform(-0.3, 0.3))
        elif quantity == "speed":
            inputs[v.name] = float(rng.uniform(-0.5, 0.5))
        elif quantity in ("reference", "length") and channel in CYLINDERS and name == "Controller":
            low = values[f"{channel}.min_length"]
            inputs[v.name] = float(rng.uniform(low - 0.05, low + values[f"{channel}.stroke"] + 0.05))
        elif quantity in ("reference", "angle") and channel == "swing":
            inputs[v.name] = float(rng.uniform(-math.pi, math.pi))
        elif quantity == "reference_rate":
            inputs[v.name] = float(rng.uniform(-0.5, 0.5))
        elif quantity == "reference_acceleration":
            inputs[v.name] = float(rng.uniform(-5.0, 5.0))
        elif quantity == "reference_jerk":
            inputs[v.name] = float(rng.uniform(-50.0, 50.0))
        elif quantity in ("pA", "pB"):
            inputs[v.name] = float(rng.uniform(0.0, 450e5))
    return inputs


@pytest.mark.parametrize("name, every", [("Hydraulics", 50), ("Controller", 7)])
@pytest.mark.parametrize("at_bounds", [True, False], ids=["at the bounds", "between"])
def test_any_combination_of_declared_values_runs_finite(name, every, at_bounds):
    rng = np.random.default_rng(16)
    md = model_description(name)
    reals = [v for v in md.modelVariables if v.type == "Real"]
    refs = [v.valueReference for v in reals]
    for _ in range(SETS):
        values = parameter_set(name, rng, at_bounds)
        fmu = Instance(name)
        try:
            integers = {n: x for n, x in values.items() if fmu.variables[n].type == "Integer"}
            fmu.fmu.setupExperiment(startTime=0.0)
            fmu.fmu.enterInitializationMode()
            fmu.fmu.setInteger(fmu.vr(*integers), list(integers.values()))
            fmu.set_named({n: x for n, x in values.items() if n not in integers})
            fmu.fmu.exitInitializationMode()
            for n in range(STEPS):
                if n % every == 0:
                    fmu.set_named(moving_inputs(name, rng, values))
                fmu.fmu.doStep(currentCommunicationPoint=n * STEP, communicationStepSize=STEP)
            bad = [v.name for v, x in zip(reals, fmu.fmu.getReal(refs)) if not math.isfinite(x)]
            assert bad == [], f"{name} with {values}: not finite after {STEPS * STEP:g} s: {bad}"
        except Exception as error:
            raise AssertionError(f"{name} with {values}: {error}; log: {fmu.errors()}") from error
        finally:
            fmu.free()
