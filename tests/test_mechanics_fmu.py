"""Mechanics FMU, run as an importer would (FMPy), against independent computations: energy
conservation, static holding by virtual work, the swing's inertia, the Fundamental Earthmoving
Equation, end stops, and refusing bad input."""
from __future__ import annotations

import ctypes
import math
import tomllib

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim import kinematics as kin
from cosim.dynamics_twin import DynamicsTwin
from cosim.twin import Twin
from fmu_helpers import ROOT, Instance, fails, fmu_path

MACHINE = tomllib.loads((ROOT / "scenarios" / "machine.toml").read_text(encoding="utf-8"))
CYLINDERS = ("boom", "arm", "tele", "bucket")
JOINT_OF = {"boom": 1, "arm": 2, "tele": 3, "bucket": 4}
NO_FRICTION = {"friction.coulomb_preload": 0.0, "friction.coulomb_pressure_coeff": 0.0, "friction.viscous": 0.0}
NO_SOIL = {"soil.profile_z[0]": -10.0}  # below the deepest reach, 6.7 m
KEEP_PAYLOAD = {"payload.dump_angle": math.pi}  # an open bucket would otherwise empty itself
STEP = 1e-3


@pytest.fixture(scope="module")
def twins():
    return Twin.from_machine(MACHINE), DynamicsTwin.from_machine(MACHINE)


def initial_pose(lengths) -> dict[str, float]:
    return {"initial.swing_angle": float(lengths[0]),
            **{f"initial.{c}.length": float(lengths[i + 1]) for i, c in enumerate(CYLINDERS)}}


def holding_forces(twins, lengths, payload: float) -> dict[str, float]:
    """Cylinder forces that hold the pose, by virtual work from the CasADi twins (independent of
    the FMU's C code): F_c = g_j(q) / (d length_c / d q_j)."""
    twin, dynamics = twins
    q = kin.cylinders_to_joints(lengths)
    gravity = np.asarray(dynamics.gravity(q, payload)).ravel()
    dlength = np.diag(np.asarray(twin.actuators_jacobian(q)))
    return {f"{c}.force": float(gravity[j] / dlength[j]) for c, j in JOINT_OF.items()}


def run(instance: Instance, seconds: float, record: tuple[str, ...] = ()) -> np.ndarray:
    """doStep for `seconds` from where the instance is, recording the named outputs each step."""
    rows, t = [], getattr(instance, "time", 0.0)
    for _ in range(int(round(seconds / STEP))):
        instance.fmu.doStep(t, STEP)
        t += STEP
        if record:
            rows.append(instance.get(*record))
    instance.time = t
    return np.array(rows)


def derivatives(instance: Instance, count: int = 15) -> np.ndarray:
    values = (ctypes.c_double * count)()
    instance.fmu.getDerivatives(values, count)
    return np.array(values)


def random_lengths(rng, margin: float = 0.1) -> np.ndarray:
    lo, hi = kin.default().actuator_limits()
    lengths = rng.uniform(lo + margin * (hi - lo), hi - margin * (hi - lo))
    lengths[0] = rng.uniform(-1.0, 1.0)
    return lengths


def test_free_fall_conserves_energy():
    """Without friction, soil, damping or forces the attachment falls under gravity for 5 s (into
    its elastic end stops and back) with T + V - (work of the stops) constant to 1e-6 of the
    kinetic energy it reaches."""
    m = Instance("Mechanics")
    m.start(**NO_FRICTION, **NO_SOIL, **{f"{c}.end_stop_damping_ratio": 0.0 for c in CYLINDERS},
            **{"solver.relative_tolerance": 1e-10})
    e0 = sum(m.get("energy.kinetic", "energy.potential"))
    trace = run(m, 5.0, ("energy.kinetic", "energy.potential", "energy.end_stop_work", "energy.input_work"))
    balance = trace[:, 0] + trace[:, 1] - trace[:, 2] - e0
    assert trace[:, 0].max() > 1e4
    assert np.all(trace[:, 3] == 0.0)
    assert np.max(np.abs(balance)) < 1e-6 * trace[:, 0].max()
    m.free()


@pytest.mark.parametrize("seed", range(8))
def test_holding_forces_leave_no_acceleration(twins, seed):
    """Forces computed independently by virtual work against gravity leave random poses with random
    payloads without acceleration (Model Exchange derivatives, 1e-9 rad/s^2 or m/s^2)."""
    rng = np.random.default_rng(seed)
    lengths = random_lengths(rng)
    payload = float(rng.uniform(0.0, 1800.0))
    q = kin.cylinders_to_joints(lengths)
    m = Instance("Mechanics", kind="ME")
    m.start(**initial_pose(lengths), **{"initial.payload": payload}, **NO_SOIL, **KEEP_PAYLOAD)
    m.set_named(holding_forces(twins, lengths, payload))
    rates = derivatives(m)
    assert rates[:5] == pytest.approx(np.zeros(5), abs=1e-15)
    assert np.max(np.abs(rates[5:10])) < 1e-9
    assert m.get("joint.theta2")[0] == pytest.approx(q[1], abs=1e-12)
    m.free()


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_static_holding_by_virtual_work(twins, seed):
    """The same forces hold the machine still over 1 s in Co-Simulation: drift under 1e-6 m."""
    rng = np.random.default_rng(seed)
    lengths = random_lengths(rng)
    payload = float(rng.uniform(0.0, 1800.0))
    m = Instance("Mechanics")
    m.start(**initial_pose(lengths), **{"initial.payload": payload}, **NO_FRICTION, **NO_SOIL, **KEEP_PAYLOAD)
    m.set_named(holding_forces(twins, lengths, payload))
    trace = run(m, 1.0, tuple(f"{c}.length" for c in CYLINDERS))
    assert np.max(np.abs(trace - lengths[1:])) < 1e-6
    m.free()


def test_swing_accelerates_with_torque_over_inertia(twins):
    """With the attachment held, a constant swing torque gives the angular acceleration
    torque / I_total (1e-6 relative), I_total from the bodies by the CasADi twin."""
    lengths = np.array([0.3, 2.6, 2.8, 2.2, 2.1])
    payload, torque, seconds = 900.0, 2.0e4, 0.05
    m = Instance("Mechanics")
    m.start(**initial_pose(lengths), **{"initial.payload": payload}, **NO_FRICTION, **NO_SOIL, **KEEP_PAYLOAD)
    m.set_named({**holding_forces(twins, lengths, payload), "swing.torque": torque})
    run(m, seconds)
    speed, angle = m.get("swing.speed", "swing.angle")
    inertia = float(twins[1].swing_inertia(kin.cylinders_to_joints(lengths), payload))
    assert speed / seconds == pytest.approx(torque / inertia, rel=1e-6)
    assert (angle - lengths[0]) == pytest.approx(0.5 * torque / inertia * seconds ** 2, rel=1e-6)
    m.free()


# ---- soil ---------------------------------------------------------------------------------------

def fee_force(depth: float, rake: float, phi: float | None = None, delta: float | None = None) -> float:
    """McKyes' FEE for the machine file's soil (or the friction angles phi, delta) and bucket, least
    force over the failure angle."""
    soil = MACHINE["soil"]
    phi = math.radians(soil["friction_angle_deg"]) if phi is None else phi
    delta = math.radians(soil["soil_metal_friction_deg"]) if delta is None else delta
    beta = np.radians(np.linspace(0.01, 89.0, 200001))
    denominator = np.cos(rake + delta) + np.sin(rake + delta) / np.tan(beta + phi)
    cot_a, cot_b, cot_bp = 1 / math.tan(rake), 1 / np.tan(beta), 1 / np.tan(beta + phi)
    n_gamma = (cot_a + cot_b) / (2 * denominator)
    n_c = (1 + cot_b * cot_bp) / denominator
    n_q = (cot_a + cot_b) / denominator
    n_a = (1 - cot_a * cot_bp) / denominator
    g = MACHINE["environment"]["gravity"]
    per_width = (soil["density"] * g * depth ** 2 * n_gamma + soil["cohesion"] * depth * n_c
                 + soil["surcharge"] * depth * n_q + soil["adhesion"] * depth * n_a)
    per_width = np.where(denominator > 1e-6, per_width, np.inf)
    return float(per_width.min() * MACHINE["bodies"]["bucket"]["width"])


def cutting_state(depth: float, rake_deg: float, speed: float):
    """States (q, qd) with the tip `depth` below flat ground at z = 0, the blade (tip -> G) at the
    rake angle, moving horizontally towards the machine at `speed` with constant pitch."""
    pitch = math.radians(-180.0 + rake_deg)  # G -> tip points down and forward of the blade
    k = kin.default()
    for a3 in np.linspace(2.3, 3.0, 15):
        q, _, ok = k.inverse_feasible(6.2, 0.0, -depth, pitch, a3)
        if ok:
            break
    jacobian = k.forward_jacobian(q)[:, [0, 1, 2, 4]]
    qd = np.zeros(5)
    qd[[0, 1, 2, 4]] = np.linalg.solve(jacobian, [-speed, 0.0, 0.0, 0.0])
    return q, qd


def model_exchange_at(q, qd, payload: float = 0.0) -> Instance:
    m = Instance("Mechanics", kind="ME")
    m.start()
    states = np.concatenate([q, qd, [payload, 0.0, 0.0, 0.0, 0.0]])
    m.fmu.setContinuousStates((ctypes.c_double * len(states))(*states), len(states))
    return m


@pytest.mark.parametrize("depth,rake_deg,speed", [(0.2, 60.0, 0.5), (0.35, 45.0, 0.3), (0.3, 75.0, 1.0),
                                                   *((d, r, 0.4) for d in (0.1, 0.5) for r in (20.0, 35.0, 50.0, 80.0))])
def test_soil_force_is_the_fundamental_earthmoving_equation(depth, rake_deg, speed):
    """A horizontal drag at constant depth meets the FEE force of an independent calculation (1 %),
    against the motion; the payload grows at the swept-volume rate rho w d v."""
    q, qd = cutting_state(depth, rake_deg, speed)
    m = model_exchange_at(q, qd)
    fx, fy, fz, d = m.get("soil.force_x", "soil.force_y", "soil.force_z", "soil.depth")
    assert d == pytest.approx(depth, abs=1e-9)
    full = fee_force(depth, math.radians(rake_deg))
    # the force fades in over the smoothing speed, widened so the soil is never stiffer than max_damping
    smoothing = max(MACHINE["mechanics"]["soil_smoothing_velocity"], full / MACHINE["mechanics"]["soil_max_damping"])
    expected = full * speed / math.hypot(speed, smoothing)
    assert fx == pytest.approx(expected, rel=0.01)  # the tip moves to -x: the soil pushes to +x
    assert abs(fy) < 1e-9 and abs(fz) < 1e-6 * abs(fx)
    rates = derivatives(m)
    swept = MACHINE["soil"]["density"] * MACHINE["bodies"]["bucket"]["width"] * depth * speed
    assert rates[10] == pytest.approx(swept, rel=1e-9)
    m.free()


@pytest.mark.parametrize("rake_deg", [80.0, 90.0])
def test_soil_force_is_the_fee_with_the_largest_friction_angles(rake_deg):
    """At the largest declared friction angles (phi 0.8, delta 0.7 rad) and a steep blade, the wedge
    is in equilibrium only on failure planes below pi - rake - delta - phi (4.1 deg at a vertical
    blade): the search finds the least force there (1 % of an independent calculation), where a
    scan of fixed planes from 12.75 deg found none and gave NaN."""
    phi, delta, depth, speed = 0.8, 0.7, 0.3, 0.4
    q, qd = cutting_state(depth, rake_deg, speed)
    m = Instance("Mechanics", kind="ME")
    m.start(**{"soil.friction_angle": phi, "soil.metal_friction_angle": delta})
    states = np.concatenate([q, qd, [0.0, 0.0, 0.0, 0.0, 0.0]])
    m.fmu.setContinuousStates((ctypes.c_double * len(states))(*states), len(states))
    fx, fz = m.get("soil.force_x", "soil.force_z")
    full = fee_force(depth, math.radians(rake_deg), phi, delta)
    smoothing = max(MACHINE["mechanics"]["soil_smoothing_velocity"], full / MACHINE["mechanics"]["soil_max_damping"])
    assert fx == pytest.approx(full * speed / math.hypot(speed, smoothing), rel=0.01)
    assert abs(fz) < 1e-6 * abs(fx)
    assert np.all(np.isfinite(derivatives(m)))
    m.free()


def test_a_tip_at_rest_in_the_soil_at_the_largest_friction_angles_is_finite():
    """The initial pose has the tip 1.6 m deep, at rest (rake 90 deg): at the largest declared
    friction angles the soil force is 0 and the accelerations finite (it was 0 times an infinite
    force, NaN, from phi = 0.95 or delta = 0.75 rad on)."""
    m = Instance("Mechanics")
    m.start(**{"soil.friction_angle": 0.8, "soil.metal_friction_angle": 0.7})
    force = m.get("soil.force_x", "soil.force_y", "soil.force_z", "soil.depth")
    assert force[3] > 1.0 and force[:3] == [0.0, 0.0, 0.0]
    assert np.all(np.isfinite(m.get(*(f"der(joint_rate.theta{i})" for i in (1, 2, 3, 4)), "der(joint_rate.a3)")))
    m.free()


def test_soil_force_is_continuous_where_the_horizontal_motion_reverses():
    """Sinking at 0.1 m/s while the horizontal motion reverses (+-1 um/s), the soil force changes by
    under 0.1 %: a rake that jumped there (from the blade's 60 deg to 90 deg) made the dig cycle's
    explicit steps chatter about zero horizontal speed."""
    q, _ = cutting_state(0.4, 60.0, 0.3)
    jacobian = kin.default().forward_jacobian(q)[:, [0, 1, 2, 4]]
    forces = []
    for vx in (-1e-6, 1e-6):
        qd = np.zeros(5)
        qd[[0, 1, 2, 4]] = np.linalg.solve(jacobian, [vx, 0.0, -0.1, 0.0])
        m = model_exchange_at(q, qd)
        forces.append(np.array(m.get("soil.force_x", "soil.force_y", "soil.force_z")))
        m.free()
    assert np.linalg.norm(forces[0]) > 1e4  # a deep cut: the force is there
    assert np.linalg.norm(forces[1] - forces[0]) < 1e-3 * np.linalg.norm(forces[0])


def test_payload_stops_at_capacity_and_no_force_above_ground():
    """A full bucket takes no more soil; above the surface there is no soil force."""
    q, qd = cutting_state(0.3, 60.0, 0.5)
    full = model_exchange_at(q, qd, payload=MACHINE["bodies"]["payload"]["max_mass"])
    assert derivatives(full)[10] == pytest.approx(0.0, abs=1e-12)
    full.free()
    q_above, qd_above = cutting_state(-0.05, 60.0, 0.5)  # 5 cm above the ground
    above = model_exchange_at(q_above, qd_above)
    assert above.get("soil.force_x", "soil.force_y", "soil.force_z", "soil.depth") == [0.0, 0.0, 0.0, 0.0]
    above.free()


# ---- end stops ----------------------------------------------------------------------------------

def largest_force(cylinder: str) -> float:
    c = MACHINE["cylinders"][cylinder]
    return c["count"] * MACHINE["hydraulics"]["relief_pressure_bar"] * 1e5 * math.pi / 4 * c["bore"] ** 2


@pytest.mark.parametrize("cylinder", CYLINDERS)
def test_end_stop_holds_the_largest_force(twins, cylinder):
    """Driven by its largest hydraulic force (relief pressure on the cap side) from 2 mm before its
    stroke end, a cylinder penetrates the stop by under 5 mm, and the stops take energy out of the
    motion, never in."""
    lo, hi = kin.default().actuator_limits()
    index = CYLINDERS.index(cylinder) + 1
    lengths = 0.5 * (lo + hi)
    lengths[0] = 0.0
    lengths[index] = hi[index] - 0.002
    m = Instance("Mechanics")
    m.start(**initial_pose(lengths), **NO_SOIL)
    forces = holding_forces(twins, lengths, 0.0)
    forces[f"{cylinder}.force"] = largest_force(cylinder)
    m.set_named(forces)
    e0 = sum(m.get("energy.kinetic", "energy.potential"))
    trace = run(m, 1.0, (f"{cylinder}.length", "energy.end_stop_work"))
    assert trace[:, 0].max() > hi[index]  # it did reach the stop
    assert trace[:, 0].max() - hi[index] < 5e-3
    kinetic, potential, work, friction, stops = m.get("energy.kinetic", "energy.potential", "energy.input_work",
                                                       "energy.friction_loss", "energy.end_stop_work")
    assert stops <= 0.0
    stop_spring = 0.5 * m.get(f"{cylinder}.end_stop_stiffness")[0] * (trace[-1, 0] - hi[index]) ** 2
    assert kinetic + potential + stop_spring <= e0 + work - friction + 1e-6 * abs(work)
    m.free()


HOLDING = ("swing.holding_torque",) + tuple(f"{c}.holding_force" for c in CYLINDERS)
SEAL = {"friction.coulomb_preload": 3e3, "friction.coulomb_pressure_coeff": 2e-4, "friction.breakaway_ratio": 1.5,
        "friction.stribeck_velocity": 0.02, "friction.viscous": 1e4, "friction.smoothing_velocity": 1e-3,
        "friction.max_damping": 1e7}


@pytest.mark.parametrize("count, bore, relief, penetration", [(3, 0.2, 250e5, 4e-3), (1, 0.09, 400e5, 1e-3)])
def test_end_stop_stiffness_is_calculated_from_count_bore_relief_and_penetration(count, bore, relief, penetration):
    """k = count * relief * (pi/4) bore^2 / penetration, readable in Initialization Mode and after (1e-15)."""
    m = Instance("Mechanics")
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.fmu.setInteger(m.vr("arm.count"), [count])
    m.set_named({"arm.bore": bore, "pump.relief_pressure": relief, "end_stop.penetration": penetration})
    expected = count * relief * math.pi / 4 * bore ** 2 / penetration
    assert m.get("arm.end_stop_stiffness")[0] == pytest.approx(expected, rel=1e-15)
    assert m.get("boom.end_stop_stiffness")[0] == pytest.approx(
        MACHINE["cylinders"]["boom"]["count"] * relief * math.pi / 4 * MACHINE["cylinders"]["boom"]["bore"] ** 2
        / penetration, rel=1e-15)
    m.fmu.exitInitializationMode()
    assert m.get("arm.end_stop_stiffness")[0] == pytest.approx(expected, rel=1e-15)
    m.free()


@pytest.mark.parametrize("count", [1, 3])
def test_seal_friction_is_that_of_count_cylinders(count):
    """The arm moving at a set joint rate with set chamber pressures loses count times one seal's
    friction power: count (level tanh(v/s) + viscous v) v, level the Stribeck curve (1e-12)."""
    m = Instance("Mechanics", kind="ME")
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.fmu.setInteger(m.vr("arm.count"), [count])
    m.set_named({**SEAL, **NO_SOIL, "arm.pA": 150e5, "arm.pB": 40e5})
    m.fmu.exitInitializationMode()
    m.fmu.newDiscreteStates()
    m.fmu.enterContinuousTimeMode()
    values = (ctypes.c_double * 15)()
    m.fmu.getContinuousStates(values, 15)
    states = np.array(values)
    states[5 + JOINT_OF["arm"]] = 0.01  # rad/s
    m.fmu.setContinuousStates((ctypes.c_double * 15)(*states), 15)
    v = m.get("arm.velocity")[0]
    tank = MACHINE["hydraulics"]["tank_pressure_bar"] * 1e5
    coulomb = SEAL["friction.coulomb_preload"] + SEAL["friction.coulomb_pressure_coeff"] * (150e5 + 40e5 - 2 * tank)
    breakaway = SEAL["friction.breakaway_ratio"] * coulomb
    level = coulomb + (breakaway - coulomb) * math.exp(-(v / SEAL["friction.stribeck_velocity"]) ** 2)
    smoothing = max(SEAL["friction.smoothing_velocity"], breakaway / SEAL["friction.max_damping"])
    one_seal = (level * math.tanh(v / smoothing) + SEAL["friction.viscous"] * v) * v
    assert abs(v) > 0.005
    assert derivatives(m)[12] == pytest.approx(count * one_seal, rel=1e-12)
    m.free()


def test_cylinder_mass_is_per_cylinder_times_count():
    """The cylinders weigh count times <c>.cylinder_mass: three boom cylinders of m hold and weigh as
    two of 1.5 m, to the last bit, and more than two of m."""
    def weighed(count: int, mass: float) -> list[float]:
        m = Instance("Mechanics")
        m.fmu.setupExperiment(startTime=0.0)
        m.fmu.enterInitializationMode()
        m.fmu.setInteger(m.vr("boom.count"), [count])
        m.set_named({**NO_SOIL, "boom.cylinder_mass": mass})
        values = m.get("energy.potential", *HOLDING)
        m.free()
        return values

    mass = MACHINE["cylinders"]["boom"]["mass"]
    assert weighed(3, mass) == weighed(2, 1.5 * mass)
    assert weighed(3, mass)[0] > weighed(2, mass)[0] and weighed(3, mass)[2] > weighed(2, mass)[2]


@pytest.mark.parametrize("seed", range(4))
def test_its_own_holding_forces_hold_the_pose(seed):
    """The holding forces and torque read in Initialization Mode, fed back as the inputs, leave the
    pose without acceleration (1e-9 rad/s^2 or m/s^2) with a payload and another boom mass; changing
    the payload in Initialization Mode recalculates them."""
    rng = np.random.default_rng(seed)
    lengths = random_lengths(rng)
    payload = float(rng.uniform(200.0, 1800.0))
    m = Instance("Mechanics", kind="ME")
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.set_named({**initial_pose(lengths), **NO_SOIL, **KEEP_PAYLOAD, "boom.mass": 2500.0, "initial.payload": 0.0})
    empty = m.get(*HOLDING)
    m.set_named({"initial.payload": payload})
    held = m.get(*HOLDING)
    assert held[1] != empty[1], "the payload must change the boom's holding force"
    m.set_named({"swing.torque": held[0], **{f"{c}.force": f for c, f in zip(CYLINDERS, held[1:])}})
    m.fmu.exitInitializationMode()
    m.fmu.newDiscreteStates()
    m.fmu.enterContinuousTimeMode()
    rates = derivatives(m)
    assert np.max(np.abs(rates[5:10])) < 1e-9
    assert m.get(*HOLDING) == held
    m.free()


def test_holding_forces_agree_with_cosim_dynamics_at_the_defaults(twins):
    """At the machine's defaults and a payload the FMU's holding forces are cosim.dynamics' (1e-12
    relative) and the CasADi twins' (1e-9 relative)."""
    from cosim.dynamics import default as default_dynamics
    lengths = np.array([0.4, 2.5, 2.9, 2.1, 2.2])
    payload = 700.0
    m = Instance("Mechanics")
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.set_named({**initial_pose(lengths), "initial.payload": payload})
    held = np.array(m.get(*HOLDING))
    expected = default_dynamics().holding_forces(kin.cylinders_to_joints(lengths), payload)
    np.testing.assert_allclose(held, expected, rtol=1e-12, atol=1e-9)
    twin = holding_forces(twins, lengths, payload)
    np.testing.assert_allclose(held[1:], [twin[f"{c}.force"] for c in CYLINDERS], rtol=1e-9)
    assert abs(held[1]) > 1e5
    m.free()


# ---- robustness ---------------------------------------------------------------------------------

def test_initial_length_outside_stroke_is_refused():
    """An initial cylinder length inside its declared range (the design stroke) but outside the
    stroke as set is refused at initialization, naming it and the stroke."""
    m = Instance("Mechanics", logging_on=True)
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.set_named({"geometry.cylinders.tele.stroke": 0.8, "initial.tele.length": 2.6})
    assert fails(m.fmu.exitInitializationMode) == 3
    assert "initial.tele.length = 2.6 m is outside [1.7569, 2.5569] m" in m.errors()
    m.free()


def test_initial_payload_above_the_capacity_is_refused():
    """initial.payload may not exceed payload.capacity (each declared alone): refused, naming both."""
    m = Instance("Mechanics", logging_on=True)
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.set_named({"payload.capacity": 1000.0, "initial.payload": 1200.0})
    assert fails(m.fmu.exitInitializationMode) == 3
    assert "initial.payload = 1200 kg is outside [0, 1000] kg" in m.errors()
    m.free()


def test_negative_mass_is_refused():
    """A negative body mass is refused with the parameter named."""
    m = Instance("Mechanics", logging_on=True)
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    status = None
    try:
        m.set_named({"bucket.mass": -10.0})
        m.fmu.exitInitializationMode()
    except Exception as error:  # refused either when set or at exit of initialization
        status = getattr(error, "status", None)
    assert status == 3
    assert "bucket.mass" in m.errors()
    m.free()


def test_nan_force_is_refused():
    """A NaN input force is refused (fmi2Error) with the variable named in the log."""
    m = Instance("Mechanics", logging_on=True)
    m.start(**NO_SOIL)
    assert fails(m.fmu.setReal, m.vr("boom.force"), [float("nan")]) == 3
    assert "boom.force" in m.errors()
    m.free()


def test_full_speed_into_the_soil_and_stroke_ends_does_not_crash(twins):
    """Full force down into hard clay from high up, then every cylinder driven to an end: the FMU
    keeps stepping or says why it cannot, and never crashes."""
    lo, hi = kin.default().actuator_limits()
    lengths = 0.5 * (lo + hi)
    m = Instance("Mechanics", logging_on=True)
    m.start(**initial_pose(lengths), **{"soil.cohesion": 68.95e3, "soil.friction_angle": math.radians(34.0)})
    forces = {f"{c}.force": -largest_force(c) for c in CYLINDERS}
    m.set_named(forces)
    run(m, 1.0)
    m.set_named({f"{c}.force": largest_force(c) for c in CYLINDERS})
    run(m, 1.0)
    values = m.get(*(f"{c}.length" for c in CYLINDERS), "tip.z", "soil.depth")
    assert all(math.isfinite(v) for v in values)
    assert all(lo[i + 1] - 5e-3 < values[i] < hi[i + 1] + 5e-3 for i in range(4))
    m.free()


def test_runs_alone_in_simulate_fmu_with_an_input_file(tmp_path):
    """FMPy's simulate_fmu runs the FMU from a table of input forces, no project code involved."""
    time = np.linspace(0.0, 1.0, 11)
    signals = np.zeros(len(time), dtype=[("time", float), ("boom.force", float), ("bucket.force", float)])
    signals["time"] = time
    signals["boom.force"] = 4.0e5
    signals["bucket.force"] = np.linspace(0.0, 5e4, len(time))
    result = simulate_fmu(str(fmu_path("Mechanics")), stop_time=1.0, step_size=1e-3, input=signals,
                          output=["boom.length", "bucket.length", "tip.z"], output_interval=0.01)
    assert len(result) > 90 and np.all(np.isfinite(result["boom.length"]))
    assert result["boom.length"][-1] != result["boom.length"][0]


def test_frictionless_clay_cuts_finitely():
    """Undrained clay (internal friction angle 0) gives a finite cutting force with the cohesion term."""
    q, qd = cutting_state(0.3, 60.0, 0.5)
    m = Instance("Mechanics", kind="ME")
    m.start(**{"soil.friction_angle": 0.0, "soil.cohesion": 50e3})
    states = np.concatenate([q, qd, [0.0, 0.0, 0.0, 0.0, 0.0]])
    m.fmu.setContinuousStates((ctypes.c_double * len(states))(*states), len(states))
    force = m.get("soil.force_x")[0]
    assert math.isfinite(force) and force > 1.2 * 50e3 * 0.3  # at least the cohesion on the cut face
    m.free()
