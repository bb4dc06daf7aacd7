"""fmi2GetDirectionalDerivative (FMI 2.0, section 2.1.9) of the FMUs that provide it: the
framework's modes and refusals on its test model's closed form, and the Hydraulics' and
Mechanics' Jacobians in Model Exchange against central difference quotients through the FMI
API (cosim.fmu_jacobian), at states of the dig cycle (every phase, chambers cavitating, the
bucket in the soil, cylinders against their end stops) and at states made from them where the
cycle does not go (port, cross-port and main relief open, the pump at its cut-off).

The comparison is generic: it takes whatever the FMUs' equations are, so a change of them that
leaves the partials behind fails here.
"""
from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from cosim.fmu_jacobian import by_difference_quotients, by_directional_derivatives
from cosim.fmu_points import PHASE_MIDDLES, PointInstance, Run, dig_cycle, hydraulic_state, mechanical_state
from fmu_helpers import Instance, Memory, fails, model_description

TANK = 1e5  # Pa, the machine's tank pressure (machine.toml), checked below where it matters

# A partial is right when it agrees with the difference quotient to RELATIVE of itself, or to
# RELATIVE of its row's largest entry once both are expressed per typical change of the knowns
# (a wrong term is of the size of the terms it sits among; the quotients' own error measured
# here is below 1e-8 of that).
RELATIVE = 1e-5


def disagreement(exact: NDArray[np.float64], quotient: NDArray[np.float64],
                 scale: NDArray[np.float64]) -> NDArray[np.float64]:
    """|exact - quotient| over the allowance, per entry: above 1 fails. scale: a typical change
    of each known (its magnitude at the point, at least its nominal and 1)."""
    row_scale = np.max(np.abs(quotient) * scale, axis=1, keepdims=True) / scale
    return np.abs(exact - quotient) / (RELATIVE * (np.abs(quotient) + row_scale) + 1e-300)


def assert_agree(inst: PointInstance, where: str) -> None:
    """Every column of the directional derivatives against the central quotients, or, where the
    point sits on a kink of the equations (a check valve at its cracking pressure, a chamber at
    tank pressure, an empty bucket), against the one-sided quotient of the side the model takes."""
    lay = inst.layout
    scale = inst.typical_changes()
    exact = by_directional_derivatives(inst.fmu, lay)
    central = by_difference_quotients(inst.fmu, lay)
    ratio = np.minimum.reduce([disagreement(exact, by_difference_quotients(inst.fmu, lay, side=side), scale)
                               for side in ("forward", "backward")] + [disagreement(exact, central, scale)])
    bad = [f"d({lay.unknowns[i]})/d({lay.knowns[j].name}): {exact[i, j]:.9g} against {central[i, j]:.9g}"
           for i, j in zip(*np.nonzero(ratio > 1.0))]
    assert not bad, f"{where}: " + "; ".join(bad[:8])


# ---- the framework, on its test model's closed form -----------------------------------------------------

T = 0.5  # FmuFrameworkTest's default time constant: der(x) = (u - x)/T, y = x


def test_the_description_says_who_provides_them():
    for name, provides in (("Hydraulics", True), ("Mechanics", True), ("FmuFrameworkTest", True),
                           ("Controller", False), ("Trajectory", False)):
        md = model_description(name)
        assert md.modelExchange.providesDirectionalDerivative is provides, name
        assert md.coSimulation.providesDirectionalDerivative is provides, name


def test_model_exchange_gives_the_closed_form_and_sums_the_seeds():
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start()
    dx, y, x, u = inst.vr("der(x)", "y", "x", "u")
    inst.set(u=3.0)
    assert inst.fmu.getDirectionalDerivative([dx, y], [x], [1.0]) == pytest.approx([-1 / T, 1.0], rel=1e-15)
    assert inst.fmu.getDirectionalDerivative([dx, y], [u], [1.0]) == pytest.approx([1 / T, 0.0], rel=1e-15)
    assert inst.fmu.getDirectionalDerivative([dx, y], [x, u], [2.0, -0.5]) == pytest.approx(
        [-2 / T - 0.5 / T, 2.0], rel=1e-15)
    inst.fmu.enterEventMode()
    assert inst.fmu.getDirectionalDerivative([dx], [x], [1.0]) == pytest.approx([-1 / T], rel=1e-15)
    inst.free()


def test_initialization_mode_takes_the_inputs_not_the_calculated_states():
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    dx, x, u = inst.vr("der(x)", "x", "u")
    assert inst.fmu.getDirectionalDerivative([dx], [u], [1.0]) == pytest.approx([1 / T], rel=1e-15)
    assert fails(inst.fmu.getDirectionalDerivative, [dx], [x], [1.0]) == 3
    assert "x (value reference 1) is not a known" in inst.errors() and "initial=\"exact\"" in inst.errors()
    inst.free()


def test_co_simulation_takes_the_inputs_only():
    inst = Instance("FmuFrameworkTest", kind="CS")
    inst.start()
    dx, y, x, u = inst.vr("der(x)", "y", "x", "u")
    assert inst.fmu.getDirectionalDerivative([dx, y], [u], [1.0]) == pytest.approx([1 / T, 0.0], rel=1e-15)
    assert fails(inst.fmu.getDirectionalDerivative, [dx], [x], [1.0]) == 3
    assert "in Co-Simulation the states are the FMU's own" in inst.errors()
    inst.free()


@pytest.mark.parametrize("unknown, known, reason", [
    ("T", "u", "T (value reference 4) is not an unknown of FmuFrameworkTest in Continuous-Time Mode"),
    ("u", "x", "u (value reference 0) is not an unknown"),
    ("der(x)", "T", "T (value reference 4) is not a known of FmuFrameworkTest in Continuous-Time Mode: it is "
                    "neither a continuous state nor a continuous Real input"),
    ("der(x)", "der(x)", "der(x) (value reference 2) is not a known"),
])
def test_wrong_references_are_refused_by_name(unknown, known, reason):
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start()
    assert fails(inst.fmu.getDirectionalDerivative, inst.vr(unknown), inst.vr(known), [1.0]) == 3
    assert reason in inst.errors()
    inst.free()


def test_not_before_initialization_and_no_memory_in_the_call():
    memory = Memory()
    inst = Instance("FmuFrameworkTest", kind="ME", memory=memory)
    dx, x = inst.vr("der(x)", "x")
    assert fails(inst.fmu.getDirectionalDerivative, [dx], [x], [1.0]) == 3
    assert "not allowed in the instantiated state" in inst.errors()
    inst.fmu.reset()
    inst.start()
    before = memory.allocations
    for value in (0.0, 1.0, 2.0):
        inst.set(u=value)
        inst.fmu.getDirectionalDerivative([dx], [x], [1.0])
    assert memory.allocations == before
    inst.free()


# ---- the machine's FMUs at states of the dig cycle ---------------------------------------------------------

@pytest.fixture(scope="module")
def cycle() -> Run:
    return dig_cycle()


@pytest.fixture(scope="module")
def hydraulics(cycle):
    with PointInstance(cycle, "hydraulics") as inst:
        yield inst


def check_hydraulics(inst: PointInstance, cycle: Run, t: float, where: str, **changed: float) -> None:
    inst.put_at(t, hydraulic_state(cycle, t, **changed))
    assert_agree(inst, where)


@pytest.mark.parametrize("t", PHASE_MIDDLES)
def test_hydraulics_in_every_phase(hydraulics, cycle, t):
    check_hydraulics(hydraulics, cycle, t, f"t = {t} s")


@pytest.mark.parametrize("chamber", ["tele.pA", "arm.pA", "bucket.pA", "boom.pB"])
def test_hydraulics_with_a_chamber_cavitating(hydraulics, cycle, chamber):
    """Below tank pressure and still emptying: the chamber's stiffness falls with its pressure."""
    inst = hydraulics
    assert inst.get("tank.pressure") == [TANK]
    column = cycle.columns[f"hydraulics.{chamber}"]
    below = np.nonzero(column < 0.97 * TANK)[0]
    for i in below[np.argsort(np.gradient(column, cycle.time)[below])]:  # falling fastest first
        t = float(cycle.time[i])
        inst.put_at(t, hydraulic_state(cycle, t))
        if inst.get(f"der({chamber})")[0] < 0.0:
            break
    assert inst.get(chamber)[0] < TANK and inst.get(f"der({chamber})")[0] < 0.0
    check_hydraulics(inst, cycle, t, f"{chamber} cavitating at t = {t} s")


@pytest.mark.parametrize("changed, opened", [
    ({"boom__pA": 381e5}, "port relief"),
    ({"bucket__pB": 383e5}, "port relief"),
    ({"swing__pA": 2.9e7, "swing__pB": 0.5e6}, "cross-port relief"),
    ({"pump__pressure": 345e5}, "main relief"),
    ({"boom__pA": 335e5, "pump__pressure": 342e5}, "pump at its cut-off"),
])
def test_hydraulics_with_a_relief_open(hydraulics, cycle, changed, opened):
    """Where the cycle does not go: the dig's state (boom lifting against the soil) with a
    pressure raised past a relief setting (machine.toml: port 380, cross-port 280, main 343 bar,
    all opening over 5 bar) or near the cut-off."""
    check_hydraulics(hydraulics, cycle, 12.5, f"{opened}, {changed}", **changed)


@pytest.fixture(scope="module")
def mechanics(cycle):
    with PointInstance(cycle, "mechanics") as inst:
        yield inst


def check_mechanics(inst: PointInstance, cycle: Run, t: float, where: str) -> None:
    inst.put_at(t, mechanical_state(cycle, t))
    assert_agree(inst, where)


@pytest.mark.parametrize("t", PHASE_MIDDLES)
def test_mechanics_in_every_phase(mechanics, cycle, t):
    check_mechanics(mechanics, cycle, t, f"t = {t} s")


def test_mechanics_in_the_soil(mechanics, cycle):
    force = np.hypot(cycle.columns["mechanics.soil.force_x"], cycle.columns["mechanics.soil.force_z"])
    t = float(cycle.time[np.argmax(force)])
    check_mechanics(mechanics, cycle, t, f"largest soil force at t = {t} s")
    assert mechanics.get("soil.depth")[0] > 0.1 and np.hypot(*mechanics.get("soil.force_x", "soil.force_z")) > 1e4


@pytest.mark.parametrize("cylinder, end", [("tele", "max"), ("bucket", "min")])
def test_mechanics_at_an_end_stop(mechanics, cycle, cylinder, end):
    """The telescope and the bucket cylinder at the cycle's state nearest their stroke end, the
    joint turned so that the cylinder sits 0.5 mm inside its stop (the controller no longer pushes
    them in: controller.c (4))."""
    length = cycle.columns[f"mechanics.{cylinder}.length"]
    i = int(np.argmax(length) if end == "max" else np.argmin(length))
    t = float(cycle.time[i])
    inst = mechanics
    lmin = inst.get(f"geometry.cylinders.{cylinder}.Lmin")[0]
    stop = lmin + inst.get(f"geometry.cylinders.{cylinder}.stroke")[0] if end == "max" else lmin
    target = stop + (5e-4 if end == "max" else -5e-4)
    joint = {"tele": "a3", "bucket": "theta4"}[cylinder]
    angle = float(cycle.columns[f"mechanics.joint.{joint}"][i])
    state = mechanical_state(cycle, t)
    for _ in range(3):  # Newton on the joint for the cylinder's length
        inst.put_at(t, {**state, f"joint.{joint}": angle})
        at = inst.get(f"{cylinder}.length")[0]
        inst.put_at(t, {**state, f"joint.{joint}": angle + 1e-6})
        angle += (target - at) / ((inst.get(f"{cylinder}.length")[0] - at) / 1e-6)
    inst.put_at(t, {**state, f"joint.{joint}": angle})
    assert inst.get(f"{cylinder}.length")[0] == pytest.approx(target, abs=1e-6), "inside the stop"
    assert_agree(inst, f"{cylinder} 0.5 mm inside its {end} end at t = {t} s")


def test_mechanics_accelerations_are_linear_in_the_forces(mechanics, cycle):
    """d(qdd)/dF is exact: a force step of 1 kN moves the accelerations by exactly the partials."""
    inst = mechanics
    inst.put_at(17.5, mechanical_state(cycle, 17.5))
    rows = inst.references(*(f"der(joint_rate.{j})" for j in ("theta1", "theta2", "theta3", "a3", "theta4")))
    force = inst.references("arm.force")
    before = np.array(inst.fmu.getReal(rows))
    slope = np.array(inst.fmu.getDirectionalDerivative(rows, force, [1.0]))
    value = inst.fmu.getReal(force)[0]
    inst.fmu.setReal(force, [value + 1e3])
    after = np.array(inst.fmu.getReal(rows))
    inst.fmu.setReal(force, [value])
    assert np.max(np.abs(after - before - 1e3 * slope)) <= 1e-9 * np.max(np.abs(after - before))
