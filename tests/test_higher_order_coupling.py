"""FMI 2.0's higher-order coupling in the Hydraulics and Mechanics FMUs (fmus/common/fmu_model.h,
fmu_time_derivative), through FMPy as any importer: fmi2GetRealOutputDerivatives against difference
quotients of the outputs over short doSteps, fmi2SetRealInputDerivatives against many short steps
with the input set to the ramp's value, how long a derivative holds, and the refusals."""
from __future__ import annotations

import numpy as np
import pytest

from fmu_helpers import Instance, fails, model_description

CYLINDERS = ("boom", "arm", "tele", "bucket")
TIGHT = 1e-12  # the integrators' relative tolerance in these tests


@pytest.mark.parametrize("name", ["Hydraulics", "Mechanics"])
def test_the_model_description_declares_first_order_coupling(name):
    cs = model_description(name).coSimulation
    assert cs.canInterpolateInputs and cs.maxOutputDerivativeOrder == 1


def mechanics(load: float = 1.1) -> Instance:
    """The Mechanics at its default pose, pushed by `load` times its holding forces (so it moves)."""
    fmu = Instance("Mechanics", "CS")
    fmu.set_named({"solver.relative_tolerance": TIGHT, "soil.profile_z[0]": -5.0})
    fmu.start()
    holding = fmu.get(*[f"{c}.holding_force" for c in CYLINDERS])
    fmu.set_named({f"{c}.force": load * f for c, f in zip(CYLINDERS, holding)} | {"swing.torque": 2e4})
    return fmu


def hydraulics() -> Instance:
    """The Hydraulics with the boom valve half open and the boom cylinder moving out."""
    fmu = Instance("Hydraulics", "CS")
    fmu.fmu.setupExperiment(tolerance=TIGHT, startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    fmu.set_named({"boom.command": 0.5, "swing.command": -0.3, "boom.velocity": 0.02, "swing.speed": -0.05})
    return fmu


def central_difference(fmu: Instance, names: list[str], t: float, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """(the output derivatives at t + delta, the central difference quotient of the outputs over
    [t, t + 2 delta]) with the inputs held."""
    vr = fmu.vr(*names)
    before = np.array(fmu.fmu.getReal(vr))
    fmu.fmu.doStep(t, delta)
    derivative = np.array(fmu.fmu.getRealOutputDerivatives(vr, [1] * len(vr)))
    fmu.fmu.doStep(t + delta, delta)
    after = np.array(fmu.fmu.getReal(vr))
    return derivative, (after - before) / (2 * delta)


def test_mechanics_output_derivatives_are_the_rates_of_its_outputs():
    """The angle's, the lengths' and the velocities' derivatives (the last through the kinematic
    maps' curvature) equal the central difference quotients over 2 x 0.1 ms to 1e-6 relative."""
    fmu = mechanics()
    try:
        fmu.fmu.doStep(0.0, 0.05)  # moving, and accelerating
        names = ["swing.angle", *[f"{c}.length" for c in CYLINDERS],
                 "swing.speed", *[f"{c}.velocity" for c in CYLINDERS]]
        derivative, quotient = central_difference(fmu, names, 0.05, 1e-4)
        assert np.all(np.abs(derivative[5:]) > 1e-3), "the velocities change"
        np.testing.assert_allclose(derivative, quotient, rtol=1e-6, atol=1e-9)
    finally:
        fmu.free()


def test_hydraulics_output_derivatives_are_the_rates_of_its_outputs():
    """The port pressures' and the forces' and torque's derivatives equal the central difference
    quotients over 2 x 10 us to 1e-5 of the largest while the pressures build up."""
    fmu = hydraulics()
    try:
        fmu.fmu.doStep(0.0, 0.01)
        names = ["boom.pA", "boom.pB", "swing.pA", "swing.pB", *[f"{c}.force" for c in CYLINDERS], "swing.torque"]
        derivative, quotient = central_difference(fmu, names, 0.01, 1e-5)
        assert abs(derivative[1]) > 1e6 and abs(derivative[4]) > 1e4, "the boom's rod side and force change"
        scale = np.maximum(np.abs(quotient), 1e-3 * np.max(np.abs(quotient)))
        assert np.max(np.abs(derivative - quotient) / scale) < 1e-5
    finally:
        fmu.free()


def small_steps(fmu: Instance, start: dict[str, float], rate: dict[str, float], t: float, h: float, n: int) -> None:
    """n steps over [t, t + h], each input set to its ramp's value at the step's midpoint."""
    dt = h / n
    for i in range(n):
        middle = (i + 0.5) * dt
        fmu.set_named({name: start[name] + rate[name] * middle for name in start})
        fmu.fmu.doStep(t + i * dt, dt)


def test_a_force_ramp_is_many_short_steps_of_the_ramp():
    """Forces and the torque ramped over one 20 ms doStep move the mechanics as 400 steps with each
    set to the ramp's value at its midpoint (within 1e-7 of the motion), and unlike held inputs."""
    names = ["boom.force", "arm.force", "swing.torque"]
    outputs = ["boom.length", "arm.length", "swing.angle", "boom.velocity", "arm.velocity", "swing.speed"]
    results = []
    for mode in ("ramp", "steps", "held"):
        fmu = mechanics()
        try:
            start = dict(zip(names, fmu.get(*names)))
            rate = {"boom.force": 4e6, "arm.force": -2e6, "swing.torque": 3e6}  # per second
            moved = np.array(fmu.get(*outputs))
            if mode == "ramp":
                fmu.fmu.setRealInputDerivatives(fmu.vr(*names), [1, 1, 1], list(rate.values()))
                fmu.fmu.doStep(0.0, 0.02)
            elif mode == "steps":
                small_steps(fmu, start, rate, 0.0, 0.02, 400)
            else:
                fmu.fmu.doStep(0.0, 0.02)
            results.append(np.array(fmu.get(*outputs)) - moved)
        finally:
            fmu.free()
    ramp, steps, held = results
    np.testing.assert_allclose(ramp, steps, rtol=1e-5, atol=1e-7 * np.max(np.abs(ramp)))
    assert np.max(np.abs(ramp - held)) > 1e3 * np.max(np.abs(ramp - steps))


def test_a_velocity_ramp_moves_the_stroke_as_many_short_steps():
    """The boom's velocity and the swing speed ramped over one 10 ms doStep build the pressures as
    200 steps with the velocity at each midpoint and the length moved along (1e-6 of the change)."""
    a, w = 2.0, -3.0  # m/s^2, rad/s^2
    outputs = ["boom.pA", "boom.pB", "swing.pA", "swing.pB"]
    results = []
    for mode in ("ramp", "steps"):
        fmu = hydraulics()
        try:
            fmu.fmu.doStep(0.0, 0.01)
            length, velocity, speed = fmu.get("boom.length", "boom.velocity", "swing.speed")
            before = np.array(fmu.get(*outputs))
            if mode == "ramp":
                fmu.fmu.setRealInputDerivatives(fmu.vr("boom.velocity", "swing.speed"), [1, 1], [a, w])
                fmu.fmu.doStep(0.01, 0.01)
            else:
                n, dt = 200, 0.01 / 200
                for i in range(n):
                    e = i * dt
                    fmu.set_named({"boom.length": length + velocity * e + 0.5 * a * e * e,
                                   "boom.velocity": velocity + a * (e + 0.5 * dt),
                                   "swing.speed": speed + w * (e + 0.5 * dt)})
                    fmu.fmu.doStep(0.01 + e, dt)
            results.append(np.array(fmu.get(*outputs)) - before)
        finally:
            fmu.free()
    ramp, steps = results
    assert np.max(np.abs(ramp)) > 1e5
    np.testing.assert_allclose(ramp, steps, rtol=0, atol=1e-6 * np.max(np.abs(ramp)))


def test_a_derivative_holds_until_the_input_is_set_again():
    """Two 10 ms doSteps on one ramp end where one 20 ms doStep does (the input moved on along the
    line, and reads so); setting the input's value again holds it (bitwise the run without a
    derivative)."""
    def run(plan: str) -> np.ndarray:
        fmu = mechanics()
        try:
            vr = fmu.vr("boom.force")
            force = fmu.get("boom.force")[0]
            fmu.fmu.setRealInputDerivatives(vr, [1], [5e6])
            if plan == "one step":
                fmu.fmu.doStep(0.0, 0.02)
            elif plan == "two steps":
                fmu.fmu.doStep(0.0, 0.01)
                assert fmu.get("boom.force")[0] == pytest.approx(force + 5e6 * 0.01, rel=1e-14)
                fmu.fmu.doStep(0.01, 0.01)
            else:  # the value set again after the derivative: held
                fmu.fmu.setReal(vr, [force])
                fmu.fmu.doStep(0.0, 0.02)
            return np.array(fmu.get("boom.length", "boom.velocity", "boom.force"))
        finally:
            fmu.free()

    one, two, reset = run("one step"), run("two steps"), run("reset")
    np.testing.assert_allclose(one, two, rtol=1e-9)
    held = mechanics()
    try:
        held.fmu.doStep(0.0, 0.02)
        np.testing.assert_array_equal(reset, held.get("boom.length", "boom.velocity", "boom.force"))
    finally:
        held.free()
    assert abs(one[0] - reset[0]) > 1e-6


def test_fmu_state_carries_the_input_derivatives():
    fmu = mechanics()
    try:
        fmu.fmu.setRealInputDerivatives(fmu.vr("arm.force"), [1], [-3e6])
        state = fmu.fmu.getFMUstate()
        fmu.fmu.doStep(0.0, 0.01)
        first = fmu.get("arm.length", "arm.force")
        fmu.fmu.setFMUstate(state)
        fmu.fmu.doStep(0.0, 0.01)
        assert fmu.get("arm.length", "arm.force") == first
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.free()


@pytest.mark.parametrize("call, names, order, value, message", [
    ("set", ["boom.command"], [1], [1.0], "boom.command has no time derivative"),
    ("set", ["boom.velocity"], [2], [1.0], "boom.velocity: derivative order 2 refused"),
    ("set", ["boom.velocity"], [1], [float("nan")], "der(boom.velocity) = nan refused"),
    ("get", ["pump.pressure"], [1], None, "pump.pressure has no time derivative"),
    ("get", ["boom.force"], [0], None, "boom.force: derivative order 0 refused"),
], ids=["undeclared input", "order 2", "NaN", "undeclared output", "order 0"])
def test_what_is_not_declared_is_refused_by_name(call, names, order, value, message):
    fmu = hydraulics()
    try:
        vr = fmu.vr(*names)
        if call == "set":
            assert fails(fmu.fmu.setRealInputDerivatives, vr, order, value) == 3
        else:
            assert fails(fmu.fmu.getRealOutputDerivatives, vr, order) == 3
        assert message in fmu.errors()
    finally:
        fmu.free()
