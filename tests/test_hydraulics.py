"""Hydraulics FMU against closed-form cases, each within the tolerance the issue names, run through
FMPy as any importer would: rated flow at a given opening and its independence of the load (LUDV),
pressure build-up in a blocked cylinder and the relief setting it ends at, flow sharing when the
pump saturates, the hydraulic natural frequency with a mass, the energy balance, and what the FMU
refuses (bad parameters, NaN inputs, a solver that cannot meet its tolerance)."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.optimize import brentq

from fmu_helpers import ROOT, Instance, Memory, fails, fmu_path, model_description
from test_hydraulics_reference import CYLINDERS, SECTIONS, run_cs, valve_step_commands

DT = 1e-3
BAR = 1e5


@pytest.fixture(scope="module")
def machine() -> dict:
    with open(ROOT / "scenarios" / "machine.toml", "rb") as handle:
        return tomllib.load(handle)


@pytest.fixture(scope="module")
def p() -> dict[str, float]:
    """Every parameter's default (start value) from the FMU's modelDescription.xml."""
    return {v.name: float(v.start) for v in model_description("Hydraulics").modelVariables
            if v.causality == "parameter"}


def cap_area(p, c):
    return p[f"{c}.count"] * math.pi / 4 * p[f"{c}.bore"] ** 2


def rod_side_area(p, c):
    return p[f"{c}.count"] * math.pi / 4 * (p[f"{c}.bore"] ** 2 - p[f"{c}.rod"] ** 2)


def cap_volume(p, c, length):
    return p[f"{c}.count"] * p[f"{c}.dead_volume"] + cap_area(p, c) * (length - p[f"{c}.min_length"])


def rod_side_volume(p, c, length):
    stroke_left = p[f"{c}.min_length"] + p[f"{c}.stroke"] - length
    return p[f"{c}.count"] * p[f"{c}.dead_volume"] + rod_side_area(p, c) * stroke_left


def mid_length(p, c):
    return p[f"{c}.min_length"] + 0.5 * p[f"{c}.stroke"]


def command_for(p, opening):
    """The command that opens the metering edges by `opening` once the spool has settled."""
    overlap = p["valves.spool_overlap"]
    return math.copysign(overlap + (1.0 - overlap) * abs(opening), opening)


def motor_displacement(p):
    """m^3 per radian of the upper frame."""
    return p["swing.gear_ratio"] * p["swing.motor_displacement"]


def cs(**start) -> Instance:
    """Initialized with the given start values, set before initialization: the port pressures are
    approx (the FMU raises them by the initial loads), settable only then."""
    fmu = Instance("Hydraulics", "CS")
    fmu.set_named(start)
    fmu.start()
    return fmu


def free_run(fmu: Instance, p, commands: dict[str, float], duration: float):
    """Valves held at `commands`, every cylinder and the motor moving freely: each follows the
    flow its section delivered in the last step (the steady speed once the flow has settled)."""
    flow_vr = fmu.vr(*[f"{s}.flow" for s in SECTIONS])
    length = {c: mid_length(p, c) for c in CYLINDERS}
    fmu.set_named({f"{s}.command": commands.get(s, 0.0) for s in SECTIONS})
    t = 0.0
    for _ in range(int(round(duration / DT))):
        flow = dict(zip(SECTIONS, fmu.fmu.getReal(flow_vr)))
        inputs = {"swing.speed": flow["swing"] / motor_displacement(p)}
        for c in CYLINDERS:
            # a positive command feeds the cap side, a negative one the rod side
            extending = commands.get(c, 0.0) >= 0.0
            velocity = flow[c] / cap_area(p, c) if extending else -flow[c] / rod_side_area(p, c)
            inputs[f"{c}.velocity"] = velocity
            inputs[f"{c}.length"] = length[c]
            length[c] += velocity * DT
        fmu.set_named(inputs)
        fmu.fmu.doStep(t, DT)
        t += DT
    return dict(zip(SECTIONS, fmu.fmu.getReal(flow_vr)))


# ------------------------------------------------------------------------------------------------
# Parameters


def test_parameters_default_to_the_machine_file(machine, p):
    """Each parameter's start value is the machine file's number in SI units (bar, L/min, Hz and
    per-revolution converted), 1e-12 relative."""
    h, cyl = machine["hydraulics"], machine["cylinders"]
    expected = {
        "tank.pressure": h["tank_pressure_bar"] * BAR,
        "oil.density": h["oil_density"],
        "oil.bulk_modulus": h["bulk_modulus"],
        "oil.air_fraction": h["air_fraction"],
        "pump.max_flow": h["pump_max_flow_Lmin"] / 60000.0,
        "pump.relief_pressure": h["relief_pressure_bar"] * BAR,
        "pump.ls_margin": h["ls_margin_bar"] * BAR,
        "pump.displacement_time_constant": h["pump_displacement_time_constant"],
        "pump.line_volume": h["pump_line_volume"],
        "valves.discharge_coefficient": h["discharge_coefficient"],
        "valves.laminar_transition": h["laminar_transition_bar"] * BAR,
        "valves.meter_out_area_ratio": h["meter_out_area_ratio"],
        "valves.spool_natural_frequency": 2 * math.pi * h["spool_natural_frequency_hz"],
        "valves.spool_damping": h["spool_damping"],
        "valves.spool_overlap": h["spool_overlap"],
        "swing.motor_displacement": h["swing_motor"]["displacement"] / (2 * math.pi),
        "swing.gear_ratio": h["swing_motor"]["gear_ratio"],
        "swing.cross_relief_pressure": h["swing_motor"]["cross_relief_bar"] * BAR,
        "swing.line_volume": h["swing_motor"]["line_volume"],
    }
    # requested machine-file keys (README.md of fmus/hydraulics): checked once the file has them
    for name, key, scale in (("valves.port_relief_pressure", "port_relief_bar", BAR),
                             ("valves.relief_override", "relief_override_bar", BAR),
                             ("valves.anti_cavitation_area", "anti_cavitation_area", 1.0)):
        if key in h:
            expected[name] = h[key] * scale
    for s in SECTIONS:
        expected[f"{s}.metering_area"] = h["sections"][s]["metering_area"]
    for c in CYLINDERS:
        for name, key in (("count", "count"), ("bore", "bore"), ("rod", "rod"), ("min_length", "Lmin"),
                          ("stroke", "stroke"), ("dead_volume", "dead_volume_per_side")):
            expected[f"{c}.{name}"] = cyl[c][key]
    wrong = {k: (p[k], v) for k, v in expected.items() if not math.isclose(p[k], v, rel_tol=1e-12)}
    assert not wrong, wrong


def test_metering_areas_give_the_rated_flows_at_the_margin(machine, p):
    """Cd A sqrt(2 ls_margin / rho) of each section equals its rated flow in the machine file
    (0.5 %): the two numbers the file gives per section agree."""
    for s in SECTIONS:
        flow = p["valves.discharge_coefficient"] * p[f"{s}.metering_area"] * math.sqrt(
            2 * p["pump.ls_margin"] / p["oil.density"])
        rated = machine["hydraulics"]["sections"][s]["rated_flow_Lmin"] / 60000.0
        assert flow == pytest.approx(rated, rel=5e-3), s


def test_no_output_depends_on_an_input():
    """The outputs depend on states only, so the loop hydraulics -> mechanics -> hydraulics has no
    algebraic loop (docs/system.md, section 1)."""
    md = model_description("Hydraulics")
    states = {v.derivative.name for v in md.modelVariables if v.derivative is not None}
    for unknown in md.outputs:
        assert unknown.dependencies is not None, unknown.variable.name
        names = {d.name for d in unknown.dependencies}
        assert names <= states, (unknown.variable.name, names - states)


# ------------------------------------------------------------------------------------------------
# Closed-form cases


def test_forces_and_torque_are_the_pressure_forces(p):
    """force = count ((pA - tank) A_cap - (pB - tank) A_rod), torque = ratio D (pA - pB), 1e-12."""
    start = {"boom.pA": 180 * BAR, "boom.pB": 40 * BAR, "arm.pA": 20 * BAR, "arm.pB": 90 * BAR,
             "tele.pA": 1 * BAR, "tele.pB": 1 * BAR, "bucket.pA": 300 * BAR, "bucket.pB": 2 * BAR,
             "swing.pA": 210 * BAR, "swing.pB": 15 * BAR}
    fmu = cs(**start)
    tank = p["tank.pressure"]
    for c in CYLINDERS:
        expected = (start[f"{c}.pA"] - tank) * cap_area(p, c) - (start[f"{c}.pB"] - tank) * rod_side_area(p, c)
        assert fmu.get(f"{c}.force")[0] == pytest.approx(expected, rel=1e-12), c
    torque = motor_displacement(p) * (start["swing.pA"] - start["swing.pB"])
    assert fmu.get("swing.torque")[0] == pytest.approx(torque, rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_initial_loads_raise_the_load_side_to_carry_them(p, sign):
    """initial.<c>.force F and initial.swing.torque T set in Initialization Mode, with another
    count, bore and tank and start pressures of their own: after initialization each force output
    is the start pressures' own force plus F (1e-9 relative), the torque likewise, the side that
    does not carry the load keeps its start value exactly (raised to the tank pressure where it was
    below: its make-up valve would fill it), and the loaded side rises by |F| / (count A)
    (independently of the tank); also when read in Initialization Mode."""
    loads = {"boom": 2.2e5, "arm": -1.2e4, "tele": -3.0e4, "bucket": 5.0e3}
    torque = -4.0e4 * sign
    changed = {**p, "boom.count": 3.0, "arm.bore": 0.16, "tele.rod": 0.05, "tank.pressure": 2 * BAR}
    start = {"boom.pA": 20 * BAR, "boom.pB": 5 * BAR, "arm.pA": 3 * BAR, "arm.pB": 3 * BAR,
             "tele.pA": 1 * BAR, "tele.pB": 12 * BAR, "bucket.pA": 2 * BAR, "bucket.pB": 1 * BAR,
             "swing.pA": 30 * BAR, "swing.pB": 10 * BAR}
    fmu = Instance("Hydraulics", "CS")
    fmu.set_named(start)
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.fmu.setInteger(fmu.vr("boom.count"), [3])
    fmu.set_named({"arm.bore": 0.16, "tele.rod": 0.05, "tank.pressure": 2 * BAR, "initial.swing.torque": torque,
                   **{f"initial.{c}.force": sign * f for c, f in loads.items()}})
    tank = changed["tank.pressure"]
    start = {name: max(value, tank) for name, value in start.items()}  # tele.pA and bucket.pB start below it
    names = [f"{c}.force" for c in CYLINDERS] + ["swing.torque"] + [f"{s}.{x}" for s in SECTIONS for x in ("pA", "pB")]
    during = fmu.get(*names)
    fmu.fmu.exitInitializationMode()
    after = dict(zip(names, fmu.get(*names)))
    assert during == list(after.values())
    for c in CYLINDERS:
        force = sign * loads[c]
        own = (start[f"{c}.pA"] - tank) * cap_area(changed, c) - (start[f"{c}.pB"] - tank) * rod_side_area(changed, c)
        assert after[f"{c}.force"] == pytest.approx(own + force, rel=1e-9), c
        loaded, unloaded, area = (("pA", "pB", cap_area(changed, c)) if force > 0
                                  else ("pB", "pA", rod_side_area(changed, c)))
        assert after[f"{c}.{unloaded}"] == start[f"{c}.{unloaded}"], c
        assert after[f"{c}.{loaded}"] - start[f"{c}.{loaded}"] == pytest.approx(abs(force) / area, rel=1e-9), c
    own = motor_displacement(p) * (start["swing.pA"] - start["swing.pB"])
    assert after["swing.torque"] == pytest.approx(own + torque, rel=1e-9)
    loaded, unloaded = ("swing.pA", "swing.pB") if torque > 0 else ("swing.pB", "swing.pA")
    assert after[unloaded] == start[unloaded]
    assert after[loaded] - start[loaded] == pytest.approx(abs(torque) / motor_displacement(p), rel=1e-9)
    fmu.free()


def test_without_initial_loads_the_ports_start_at_their_start_values_and_are_approx():
    """All initial loads 0 (the default): every port pressure is exactly its start value; they are
    approx, so not settable in Initialization Mode."""
    start = {f"{s}.{x}": (7 + i) * BAR for i, (s, x) in enumerate((s, x) for s in SECTIONS for x in ("pA", "pB"))}
    fmu = cs(**start)
    assert fmu.get(*start) == list(start.values())
    assert all(model_description("Hydraulics").modelVariables[fmu.vr(n)[0]].initial == "approx" for n in start)
    fmu.free()
    fmu = Instance("Hydraulics", "CS")
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    assert fails(fmu.fmu.setReal, fmu.vr("boom.pA"), [50 * BAR]) == 3
    fmu.free()


@pytest.mark.parametrize("cylinder", CYLINDERS)
def test_steady_extension_flow_is_rated_flow_times_opening_whatever_the_load(machine, p, cylinder):
    """Cylinder moving freely at half and full opening, with 50 bar and 250 bar on the cap side:
    the flow into the cap side is the section's rated flow (machine file) times the opening (2 %),
    and the same at both loads (5 %): post-compensated flow is load independent."""
    rated = machine["hydraulics"]["sections"][cylinder]["rated_flow_Lmin"] / 60000.0
    for opening in (0.5, 1.0):
        flows = []
        for load in (50 * BAR, 250 * BAR):
            fmu = cs(**{f"{cylinder}.pA": load})
            flow = free_run(fmu, p, {cylinder: command_for(p, opening)}, 0.8)[cylinder]
            pressure = fmu.get(f"{cylinder}.pA")[0]
            fmu.free()
            # the follower lags one step, so the load drifts a little while the flow builds up
            assert pressure == pytest.approx(load, rel=0.15), "the cap side did not keep its load"
            assert flow == pytest.approx(rated * opening, rel=0.02), (opening, load)
            flows.append(flow)
        assert flows[0] == pytest.approx(flows[1], rel=0.05), opening


def test_blocked_cylinder_builds_pressure_at_beta_q_over_v_then_settles_at_the_relief(p):
    """Boom (two cylinders) held at mid stroke, valve fully open: while the cap pressure rises
    through 50-150 bar, dpA/dt = beta Q / V_cap (2 %) with Q the section's flow; then the cap
    pressure settles at the main relief setting (1 %)."""
    fmu = cs()
    length = mid_length(p, "boom")
    fmu.set_named({"boom.command": 1.0, "boom.length": length, "boom.velocity": 0.0})
    times, pressure, flow = [0.0], [fmu.get("boom.pA")[0]], [0.0]
    for k in range(1500):
        fmu.fmu.doStep(k * DT, DT)
        a, q = fmu.get("boom.pA", "boom.flow")
        times.append((k + 1) * DT); pressure.append(a); flow.append(q)
    pressure, flow = np.array(pressure), np.array(flow)
    rate = (pressure[2:] - pressure[:-2]) / (2 * DT)          # central difference at t_1 .. t_n-1
    expected = p["oil.bulk_modulus"] * flow[1:-1] / cap_volume(p, "boom", length)
    rising = (pressure[1:-1] > 50 * BAR) & (pressure[1:-1] < 150 * BAR)
    assert rising.sum() > 20
    np.testing.assert_allclose(rate[rising], expected[rising], rtol=0.02)
    assert pressure[-1] == pytest.approx(p["pump.relief_pressure"], rel=0.01)
    assert np.all(pressure[-100:] < p["pump.relief_pressure"] * 1.01)


@pytest.mark.parametrize("openings", [
    {"swing": 1.0, "boom": 1.0, "arm": 1.0, "tele": 1.0, "bucket": 1.0},
    {"swing": 0.5, "boom": 1.0, "arm": -0.8, "tele": 0.3, "bucket": -1.0},
])
def test_flow_sharing_caps_the_total_at_the_pump_maximum_in_the_ratio_of_the_openings(p, openings):
    """More demand than the pump gives (all five sections open, loads from 30 to 200 bar): the
    pump runs at its maximum flow (1 %), the section flows add up to it less the pump's own
    leakage at its pressure (1 %) and stand in the ratio of metering area times opening (2 %),
    whatever their loads."""
    start = {"swing.pA": 120 * BAR, "swing.pB": 120 * BAR, "boom.pA": 150 * BAR, "boom.pB": 30 * BAR,
             "arm.pA": 80 * BAR, "arm.pB": 200 * BAR, "tele.pA": 30 * BAR, "bucket.pA": 60 * BAR,
             "bucket.pB": 110 * BAR}
    fmu = cs(**start)
    flows = free_run(fmu, p, {s: command_for(p, o) for s, o in openings.items()}, 1.0)
    pump_flow, pump_pressure = fmu.get("pump.flow", "pump.pressure")
    demand = {s: p[f"{s}.metering_area"] * abs(o) for s, o in openings.items()}
    assert pump_flow == pytest.approx(p["pump.max_flow"], rel=0.01)
    leakage = p["pump.leakage"] * (pump_pressure - p["tank.pressure"])
    assert sum(flows.values()) == pytest.approx(p["pump.max_flow"] - leakage, rel=0.01)
    for s in SECTIONS:
        share = demand[s] / sum(demand.values())
        assert flows[s] / sum(flows.values()) == pytest.approx(share, rel=0.02), s


def test_hydraulic_natural_frequency_with_a_mass(p):
    """Boom valve shut, a 20 t mass on the two cylinders (integrated here at the macro step),
    nudged at 1 cm/s: it oscillates at sqrt(beta (A_cap^2 / V_cap + A_rod^2 / V_rod) / m) (5 %)."""
    mass, c = 20000.0, "boom"
    length, velocity = mid_length(p, c), 0.01
    tank, cap_pressure = p["tank.pressure"], 100 * BAR
    # no net force at the start: the rod side balances the cap side
    rod_pressure = tank + (cap_pressure - tank) * cap_area(p, c) / rod_side_area(p, c)
    fmu = cs(**{"boom.pA": cap_pressure, "boom.pB": rod_pressure})
    beta = p["oil.bulk_modulus"]
    stiffness = beta * (cap_area(p, c) ** 2 / cap_volume(p, c, length)
                        + rod_side_area(p, c) ** 2 / rod_side_volume(p, c, length))
    expected = math.sqrt(stiffness / mass) / (2 * math.pi)
    crossings, previous = [], velocity
    for k in range(1000):
        fmu.set_named({"boom.length": length, "boom.velocity": velocity})
        fmu.fmu.doStep(k * DT, DT)
        force = fmu.get("boom.force")[0]
        velocity += DT * force / mass
        length += DT * velocity
        if previous * velocity < 0.0:  # between t_k and t_k+1, interpolated
            crossings.append((k + previous / (previous - velocity)) * DT)
        previous = velocity
    assert len(crossings) >= 6
    frequency = (len(crossings) - 1) / (2 * (crossings[-1] - crossings[0]))
    assert frequency == pytest.approx(expected, rel=0.05)


def compression_energy(p, run, k):
    """Energy stored by compressing the oil of every volume at communication point k."""
    tank, beta = p["tank.pressure"], p["oil.bulk_modulus"]
    stored = 0.0
    for i, c in enumerate(CYLINDERS):
        length = run.lengths[min(k, len(run.lengths) - 1) if k >= 0 else -1, i]
        stored += cap_volume(p, c, length) * (run[f"{c}.pA"][k] - tank) ** 2
        stored += rod_side_volume(p, c, length) * (run[f"{c}.pB"][k] - tank) ** 2
    stored += p["swing.line_volume"] * ((run["swing.pA"][k] - tank) ** 2 + (run["swing.pB"][k] - tank) ** 2)
    stored += p["pump.line_volume"] * (run["pump.pressure"][k] - tank) ** 2
    return stored / (2 * beta)


def test_energy_drawn_is_the_integral_of_pump_power_and_covers_work_and_losses():
    """2 s of valve steps with the loads in the loop, from pressures that hold the loads: the
    pump energy equals the integral of pump pressure x pump flow (1 %), and is at least the
    mechanical work delivered plus the throttling losses; what is left is the compression energy
    the oil stores (within 1 % of the energy drawn)."""
    run = run_cs(valve_step_commands, 2.0, extra=("pump.power", "throttling.energy", "pump.pressure"))
    tank = Instance("Hydraulics", "CS").variables["tank.pressure"].start
    power = (run["pump.pressure"] - float(tank)) * run["pump.flow"]
    np.testing.assert_allclose(run["pump.power"], power, rtol=1e-12)
    integral = np.trapezoid(run["pump.power"], run.times)
    drawn = run["pump.energy"][-1]
    assert drawn == pytest.approx(integral, rel=0.01)
    forces = np.column_stack([run[f"{c}.force"] for c in CYLINDERS])
    mean_forces = 0.5 * (forces[1:] + forces[:-1])
    mean_torque = 0.5 * (run["swing.torque"][1:] + run["swing.torque"][:-1])
    work = np.sum(mean_forces * run.velocities * DT) + np.sum(mean_torque * run.swing_speeds * DT)
    losses = run["throttling.energy"][-1]
    assert work > 0.1 * drawn and losses > 0.1 * drawn, (drawn, work, losses)
    assert drawn >= work + losses, (drawn, work, losses)
    # what is left is the compression energy stored in the oil, sum V (p - tank)^2 / (2 beta)
    p = {v.name: float(v.start) for v in model_description("Hydraulics").modelVariables if v.causality == "parameter"}
    stored = [compression_energy(p, run, k) for k in (0, -1)]
    assert drawn - work - losses == pytest.approx(stored[1] - stored[0], abs=0.01 * drawn)


def expanded_chamber_pressure(volume_ratio: float, start: float, beta: float, air_at_tank: float) -> float:
    """Pressure of a closed volume of oil with free air after its volume grew by volume_ratio, from
    `start`. Per volume of oil the air takes a / p (Boyle, isothermal; a = air fraction x tank
    pressure), so the mixture's compressibility is -dV/(V dp) = (1/beta + a/p^2) / (1 + a/p),
    which integrates in closed form: ln(V / V0) = G(p0) - G(p), G(p) = p/beta + ln(p / (p + a))
    - (a / beta) ln(p + a)."""
    def g(p: float) -> float:
        return p / beta + math.log(p / (p + air_at_tank)) - air_at_tank / beta * math.log(p + air_at_tank)

    target = g(start) - math.log(volume_ratio)
    return brentq(lambda p: g(p) - target, 1e-9 * start, start, xtol=1e-12 * start, rtol=1e-13)


@pytest.mark.parametrize("air_fraction", [1e-3, 1e-2])
def test_closed_chamber_expanded_at_constant_rate_follows_the_air_oil_mixture(p, air_fraction):
    """Arm valve shut, no leakage and no make-up valve, the cap side (from 50 bar) pulled open at
    5 cm/s: its pressure follows the closed-form expansion of oil with free air, 1 % (through the
    stiff oil down to a few bar, then the soft air below 1 bar), and stays positive below a tenth
    of a bar."""
    c, speed, start = "arm", 0.05, 50 * BAR
    fmu = cs(**{"oil.air_fraction": air_fraction, f"{c}.leakage": 0.0, "valves.anti_cavitation_area": 0.0,
                f"{c}.pA": start})
    length = p[f"{c}.min_length"] + 0.2 * p[f"{c}.stroke"]
    v0 = cap_volume(p, c, length)
    air_at_tank = air_fraction * p["tank.pressure"]
    measured, expected = [], []
    for k in range(1000):
        fmu.set_named({f"{c}.length": length, f"{c}.velocity": speed})
        fmu.fmu.doStep(k * DT, DT)
        length += speed * DT
        measured.append(fmu.get(f"{c}.pA")[0])
        expected.append(expanded_chamber_pressure(cap_volume(p, c, length) / v0, start, p["oil.bulk_modulus"],
                                                  air_at_tank))
    measured, expected = np.array(measured), np.array(expected)
    assert expected[-1] < 0.1 * BAR and np.any((expected > 2 * BAR) & (expected < 40 * BAR))
    np.testing.assert_allclose(measured, expected, rtol=0.01)
    assert np.all(measured > 0.0)


def test_pulled_cylinder_cavitates_no_lower_than_vapour_and_the_port_relief_holds_the_other_side(p):
    """Arm valve shut, the cylinder pulled out at 0.3 m/s by an outside load: the cap side is
    refilled from the tank through the make-up valve and never drops below the vapour level (0 Pa
    absolute) nor rises above tank pressure; the rod side is pressed until its port relief opens
    and then stays at the relief setting plus the valve's override at that flow (1 %)."""
    fmu, c, speed = cs(), "arm", 0.3
    length = p[f"{c}.min_length"] + 0.2 * p[f"{c}.stroke"]
    cap, rod = [], []
    for k in range(400):
        fmu.set_named({f"{c}.length": length, f"{c}.velocity": speed})
        fmu.fmu.doStep(k * DT, DT)
        a, b = fmu.get(f"{c}.pA", f"{c}.pB")
        cap.append(a); rod.append(b)
        length += speed * DT
    assert min(cap) >= 0.0 and max(cap) <= p["tank.pressure"] * (1 + 1e-9)
    relief_flow = rod_side_area(p, c) * speed
    gradient = p["pump.max_flow"] / p["valves.relief_override"]
    # the relief valve's characteristic above its rounded onset: Q = G (p - setting - width / 2)
    expected = p["valves.port_relief_pressure"] + relief_flow / gradient + 0.5 * p["valves.laminar_transition"]
    assert rod[-1] == pytest.approx(expected, rel=0.01)


def test_swing_motor_driven_by_the_frame_pumps_until_its_cross_port_relief_opens(p):
    """Swing valve shut, the upper frame turning at 0.1 rad/s: the motor pumps port A into port
    B until the cross-port relief opens, then pB - pA stays at its setting plus the override at the
    motor's flow ratio * D * speed (1 %), and the torque brakes the frame: ratio * D * (pA - pB)."""
    fmu, speed = cs(), 0.1
    fmu.set_named({"swing.speed": speed})
    for k in range(600):
        fmu.fmu.doStep(k * DT, DT)
    a, b, torque = fmu.get("swing.pA", "swing.pB", "swing.torque")
    gradient = p["pump.max_flow"] / p["valves.relief_override"]
    flow = motor_displacement(p) * speed
    expected = p["swing.cross_relief_pressure"] + flow / gradient + 0.5 * p["valves.laminar_transition"]
    assert b - a == pytest.approx(expected, rel=0.01)
    assert torque == pytest.approx(motor_displacement(p) * (a - b), rel=1e-12)
    assert a >= 0.0


# ------------------------------------------------------------------------------------------------
# What the FMU refuses


@pytest.mark.parametrize("name, value", [
    ("boom.bore", 0.0),
    ("oil.bulk_modulus", -1e9),
    ("arm.rod", 0.135),      # = arm.bore
    ("bucket.rod", 0.2),     # > bucket.bore
    ("pump.relief_pressure", 15e5),  # below its range (and tank + margin)
])
def test_bad_parameters_are_refused_at_initialization_by_name(name, value):
    fmu = Instance("Hydraulics", "CS")
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set_named({name: value})
    assert fails(fmu.fmu.exitInitializationMode) == 3
    assert name in fmu.errors(), fmu.errors()


def test_a_nan_input_is_refused_by_name():
    fmu = cs()
    assert fails(fmu.fmu.setReal, fmu.vr("boom.velocity"), [float("nan")]) == 3
    assert "boom.velocity" in fmu.errors()


def test_a_solver_that_cannot_meet_its_tolerance_discards_the_step_with_a_reason():
    """At a relative tolerance of 1e-15 the integrator's step budget runs out before the end of a
    0.5 s step: fmi2Discard with the reason in the log, the state left at the step's start, no
    abort."""
    fmu = Instance("Hydraulics", "CS")
    fmu.fmu.setupExperiment(tolerance=1e-15, startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    fmu.set_named({"boom.command": 1.0})
    before = fmu.get("boom.pA", "boom.spool")
    assert fails(fmu.fmu.doStep, 0.0, 0.5) == 2
    assert "TR-BDF2" in fmu.errors(), fmu.errors()
    assert fmu.get("boom.pA", "boom.spool") == before


# ------------------------------------------------------------------------------------------------
# As any importer uses it


def test_fmu_state_round_trip_replays_bit_for_bit():
    fmu = cs()
    fmu.set_named({"boom.command": 0.7, "arm.command": -0.5, "boom.velocity": 0.02})
    for k in range(50):
        fmu.fmu.doStep(k * DT, DT)
    state = fmu.fmu.getFMUstate()
    names = [f"{s}.{x}" for s in SECTIONS for x in ("pA", "pB", "spool", "flow")] + ["pump.energy"]
    first = []
    for k in range(50, 100):
        fmu.fmu.doStep(k * DT, DT)
        first.append(fmu.get(*names))
    fmu.fmu.setFMUstate(state)
    second = []
    for k in range(50, 100):
        fmu.fmu.doStep(k * DT, DT)
        second.append(fmu.get(*names))
    assert first == second


def test_steps_allocate_nothing_and_instances_are_independent():
    """No allocation inside fmi2DoStep, and two instances stepped in turn in one process give
    what each gives alone (no global mutable state)."""
    memory = Memory()
    fmus = [Instance("Hydraulics", "CS", instance_name=f"h{i}", memory=memory) for i in range(2)]
    for fmu, command in zip(fmus, (0.8, -0.6)):
        fmu.start()
        fmu.set_named({"boom.command": command, "arm.command": -command})
    allocated = memory.allocations
    for k in range(200):
        for fmu in fmus:
            fmu.fmu.doStep(k * DT, DT)
    assert memory.allocations == allocated
    together = [fmu.get("boom.pA", "arm.pB", "pump.pressure") for fmu in fmus]
    for fmu, command, expected in zip(fmus, (0.8, -0.6), together):
        alone = cs()
        alone.set_named({"boom.command": command, "arm.command": -command})
        for k in range(200):
            alone.fmu.doStep(k * DT, DT)
        assert alone.get("boom.pA", "arm.pB", "pump.pressure") == expected


def test_runs_alone_in_simulate_fmu_with_an_input_file_as_me_and_cs(tmp_path):
    """FMPy's simulate_fmu with a CSV input (boom valve opened against a blocked cylinder): both
    interfaces end at the relief setting and agree within 1 %."""
    csv = tmp_path / "input.csv"
    csv.write_text("time,boom.command,boom.velocity\n0,0,0\n0.1,0,0\n0.1,1,0\n1.5,1,0\n")
    table = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
    finals = {}
    for kind in ("ModelExchange", "CoSimulation"):
        result = simulate_fmu(str(fmu_path("Hydraulics")), fmi_type=kind, input=table, stop_time=1.5,
                              output_interval=DT, output=["boom.pA", "pump.pressure"])
        assert np.all(np.isfinite(result["boom.pA"]))
        finals[kind] = result["boom.pA"][-1]
    assert finals["ModelExchange"] == pytest.approx(finals["CoSimulation"], rel=0.01)
    relief = model_description("Hydraulics")
    relief = float(next(v.start for v in relief.modelVariables if v.name == "pump.relief_pressure"))
    assert finals["CoSimulation"] == pytest.approx(relief, rel=0.01)
