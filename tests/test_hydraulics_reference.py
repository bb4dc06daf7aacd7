"""Hydraulics FMU against a tight-tolerance reference of the same equations: the FMU's own
Co-Simulation integrator (TR-BDF2 inside fmi2DoStep) against SUNDIALS CVODE (scikits.odes, BDF,
rtol 1e-9 in the test, 1e-10 in bench/hydraulics.py) integrating the FMU's Model Exchange interface.

Also the harness bench/hydraulics.py uses: valve-command profiles, a load model (one equivalent
mass, outside force and damper per cylinder, an inertia on the swing) closing the loop through the
FMU's forces, and the replay of the recorded inputs through ME.

Both sides see the same inputs: held over each macro step [t_k, t_k+1] as the master holds them,
the cylinder lengths moving on with the held velocity (L_k + v_k (t - t_k)), which is what the
FMU does inside a Co-Simulation step.
"""
from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import platform, sharedLibraryExtension

from fmu_helpers import Instance

SECTIONS = ("swing", "boom", "arm", "tele", "bucket")
CYLINDERS = SECTIONS[1:]
COMPARED = (
    [f"{s}.{side}" for s in SECTIONS for side in ("pA", "pB")]
    + ["pump.pressure", "pump.flow"]
    + [f"{c}.force" for c in CYLINDERS]
    + ["swing.torque", "pump.energy"]
)


# ------------------------------------------------------------------------------------------------
# Loads and command profiles


@dataclass
class Loads:
    """What the cylinders and the swing drive, as a stand-in for the Mechanics FMU: per cylinder
    an equivalent mass (kg), a constant outside force (N, + pulls the cylinder out) and a damper
    (N s/m), stopped at the stroke ends; an inertia (kg m^2) and a damper on the swing."""

    mass: dict = field(default_factory=lambda: {"boom": 30000.0, "arm": 8000.0, "tele": 2000.0, "bucket": 3000.0})
    outside_force: dict = field(default_factory=lambda: {"boom": -150e3, "arm": -30e3, "tele": -5e3, "bucket": -20e3})
    damping: dict = field(default_factory=lambda: {"boom": 2e5, "arm": 8e4, "tele": 2e4, "bucket": 3e4})
    swing_inertia: float = 1.5e5
    swing_damping: float = 2e4
    start_fraction: dict = field(default_factory=lambda: {"boom": 0.5, "arm": 0.5, "tele": 0.5, "bucket": 0.5})


class Plant:
    """The load model integrated by semi-implicit Euler at the macro step: v += dt (F - F_out -
    c v) / m, L += v dt, velocity zeroed at a stroke end."""

    def __init__(self, fmu: Instance, loads: Loads):
        p = {v.name: float(v.start) for v in fmu.md.modelVariables if v.causality == "parameter"}
        self.loads = loads
        self.lmin = np.array([p[f"{c}.min_length"] for c in CYLINDERS])
        self.lmax = self.lmin + np.array([p[f"{c}.stroke"] for c in CYLINDERS])
        fraction = np.array([loads.start_fraction[c] for c in CYLINDERS])
        self.length = self.lmin + fraction * (self.lmax - self.lmin)
        self.velocity = np.zeros(4)
        self.swing_speed = 0.0
        self.mass = np.array([loads.mass[c] for c in CYLINDERS])
        self.force_out = np.array([loads.outside_force[c] for c in CYLINDERS])
        self.damping = np.array([loads.damping[c] for c in CYLINDERS])

    def step(self, forces: np.ndarray, torque: float, dt: float) -> None:
        self.velocity += dt * (forces + self.force_out - self.damping * self.velocity) / self.mass
        self.length += dt * self.velocity
        low, high = self.length <= self.lmin, self.length >= self.lmax
        self.length = np.clip(self.length, self.lmin, self.lmax)
        self.velocity[(low & (self.velocity < 0)) | (high & (self.velocity > 0))] = 0.0
        self.swing_speed += dt * (torque - self.loads.swing_damping * self.swing_speed) / self.loads.swing_inertia


def holding_pressures(fmu: Instance, loads: Loads) -> dict[str, float]:
    """Start pressures that hold each outside force with the valves shut (the other side at tank)."""
    p = {v.name: float(v.start) for v in fmu.md.modelVariables if v.causality == "parameter"}
    tank = p["tank.pressure"]
    start = {}
    for c in CYLINDERS:
        n, bore, rod = p[f"{c}.count"], p[f"{c}.bore"], p[f"{c}.rod"]
        cap, annulus = n * np.pi / 4 * bore**2, n * np.pi / 4 * (bore**2 - rod**2)
        force = loads.outside_force[c]
        start[f"{c}.pA"] = tank + max(-force, 0.0) / cap
        start[f"{c}.pB"] = tank + max(force, 0.0) / annulus
    return start


def smooth_step(t: float, start: float, rise: float = 0.2) -> float:
    """0 before start, 1 after start + rise, a cosine in between."""
    s = np.clip((t - start) / rise, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def pulse(t: float, start: float, end: float, level: float, rise: float = 0.2) -> float:
    return level * (smooth_step(t, start, rise) - smooth_step(t, end - rise, rise))


DIG_CYCLE_START = {"boom": 0.5, "arm": 0.5, "tele": 0.05, "bucket": 0.5}


def dig_cycle_commands(t: float) -> np.ndarray:
    """A 35 s valve-command profile in the seven 5 s phases of the paper's dig cycle (swing, boom,
    arm, tele, bucket), sized from the sections' rated flows so that no cylinder reaches its end
    stop from DIG_CYCLE_START: tele out; position (boom down, arm out, bucket open); dig (arm in,
    bucket curl); lift (boom up with arm in and some bucket: more than the pump gives); swing out
    and brake; dump; swing back with boom down and arm out."""
    c = np.zeros(5)
    c[3] += pulse(t, 0.3, 4.7, 0.45)                                     # 1 tele out
    c[1] += pulse(t, 5.3, 9.0, -0.4)                                     # 2 position
    c[2] += pulse(t, 5.3, 9.5, -0.3)
    c[4] += pulse(t, 5.5, 8.5, -0.3)
    c[2] += pulse(t, 10.2, 14.5, 0.7)                                    # 3 dig
    c[4] += pulse(t, 10.2, 14.5, 0.7)
    c[1] += pulse(t, 15.2, 19.5, 1.0)                                    # 4 lift
    c[2] += pulse(t, 15.5, 17.5, 1.0)
    c[4] += pulse(t, 15.5, 16.5, 0.5)
    c[0] += pulse(t, 20.2, 22.4, 0.9) + pulse(t, 22.6, 24.6, -0.5)      # 5 swing out and brake
    c[4] += pulse(t, 25.3, 27.8, -0.8)                                   # 6 dump
    c[0] += pulse(t, 30.2, 32.4, -0.9) + pulse(t, 32.6, 34.6, 0.5)      # 7 swing back
    c[1] += pulse(t, 30.5, 34.0, -0.5)
    c[2] += pulse(t, 30.5, 34.0, -0.5)
    return np.clip(c, -1.0, 1.0)


def valve_step_commands(t: float) -> np.ndarray:
    """2 s of valve steps: boom up from 0.1 s, arm in from 0.4 s, bucket curl from 0.7 s
    (together more than the pump gives), swing from 1.0 s, all shut at 1.5 s."""
    c = np.zeros(5)
    c[1] = smooth_step(t, 0.1, 0.02) - smooth_step(t, 1.5, 0.02)
    c[2] = 0.8 * (smooth_step(t, 0.4, 0.02) - smooth_step(t, 1.5, 0.02))
    c[4] = smooth_step(t, 0.7, 0.02) - smooth_step(t, 1.5, 0.02)
    c[0] = 0.7 * (smooth_step(t, 1.0, 0.02) - smooth_step(t, 1.5, 0.02))
    return c


# ------------------------------------------------------------------------------------------------
# Co-Simulation run with the loads in the loop, and its replay through Model Exchange


@dataclass
class Run:
    times: np.ndarray        # (K + 1,) communication points
    commands: np.ndarray     # (K, 5) held over [t_k, t_k+1]
    lengths: np.ndarray      # (K, 4)
    velocities: np.ndarray   # (K, 4)
    swing_speeds: np.ndarray # (K,)
    outputs: np.ndarray      # (K + 1, len(names)) at t_k
    step_seconds: np.ndarray # (K,) wall time of each fmi2DoStep
    start: dict
    names: tuple = tuple(COMPARED)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[:, self.names.index(name)]


def run_cs(commands, duration: float, dt: float = 1e-3, loads: Loads | None = None,
           tolerance: float | None = None, replay: Run | None = None, extra: tuple = ()) -> Run:
    """Co-Simulation over [0, duration] at macro step dt: with `replay`, its recorded inputs;
    else commands(t) and the loads in the loop. Records COMPARED and the `extra` outputs."""
    names = tuple(COMPARED) + tuple(extra)
    loads = loads or Loads()
    fmu = Instance("Hydraulics", "CS")
    start = replay.start if replay is not None else holding_pressures(fmu, loads)
    fmu.set_named(start)  # approx port pressures: before initialization
    fmu.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    plant = Plant(fmu, loads)
    k_steps = int(round(duration / dt))
    times = np.arange(k_steps + 1) * dt
    cmd = np.zeros((k_steps, 5)); length = np.zeros((k_steps, 4)); velocity = np.zeros((k_steps, 4))
    swing = np.zeros(k_steps); outputs = np.zeros((k_steps + 1, len(names))); seconds = np.zeros(k_steps)
    input_vr = fmu.vr(*[f"{s}.command" for s in SECTIONS], *[f"{c}.length" for c in CYLINDERS],
                      *[f"{c}.velocity" for c in CYLINDERS], "swing.speed")
    output_vr = fmu.vr(*names)
    force_index = [names.index(f"{c}.force") for c in CYLINDERS]
    torque_index = names.index("swing.torque")
    do_step, get_real, set_real = fmu.fmu.doStep, fmu.fmu.getReal, fmu.fmu.setReal
    outputs[0] = get_real(output_vr)
    for k in range(k_steps):
        if replay is not None:
            cmd[k], length[k], velocity[k], swing[k] = (replay.commands[k], replay.lengths[k],
                                                        replay.velocities[k], replay.swing_speeds[k])
        else:
            cmd[k], length[k], velocity[k] = commands(times[k]), plant.length, plant.velocity
            swing[k] = plant.swing_speed
        set_real(input_vr, [*cmd[k], *length[k], *velocity[k], swing[k]])
        begin = time.perf_counter()
        do_step(times[k], dt)
        seconds[k] = time.perf_counter() - begin
        outputs[k + 1] = get_real(output_vr)
        if replay is None:
            plant.step(outputs[k + 1, force_index], outputs[k + 1, torque_index], dt)
    errors = fmu.errors()
    fmu.free()
    assert not errors, errors
    return Run(times, cmd, length, velocity, swing, outputs, seconds, start, names)


def run_me_reference(run: Run, rtol: float = 1e-10) -> np.ndarray:
    """The recorded inputs of `run` replayed through ME, each macro step integrated by CVODE
    (BDF, dense Newton, restarted at every step since the inputs jump there). Returns the outputs
    at the communication points, like Run.outputs."""
    from scikits.odes import ode
    from scikits.odes.sundials.cvode import StatusEnum

    fmu = Instance("Hydraulics", "ME")
    fmu.set_named(run.start)  # approx port pressures: before initialization
    fmu.start()
    model = fmu.fmu
    n = len(fmu.md.derivatives)
    state = np.zeros(n)
    model.getContinuousStates(state.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n)
    nominal = np.zeros(n)
    model.getNominalsOfContinuousStates(nominal.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n)
    atol = rtol * nominal
    input_vr = fmu.vr(*[f"{s}.command" for s in SECTIONS], *[f"{c}.length" for c in CYLINDERS],
                      *[f"{c}.velocity" for c in CYLINDERS], "swing.speed")
    length_vr = fmu.vr(*[f"{c}.length" for c in CYLINDERS])
    output_vr = fmu.vr(*COMPARED)
    held = {"t": 0.0, "dt": 1.0, "length": run.lengths[0], "velocity": run.velocities[0]}
    c_double_p = ctypes.POINTER(ctypes.c_double)
    derivatives = np.empty(n)
    lengths = np.empty(len(length_vr))
    # the right-hand side calls the FMU's functions themselves with addresses as plain integers
    # (prototypes of its own on the loaded binary): FMPy's wrappers (a list and a ctypes array per
    # call) were two thirds of a run's time, and a ctypes pointer made per call half the rest
    component = model.component
    binaries = Path(model.unzipDirectory) / "binaries" / platform
    binary = ctypes.CDLL(str(binaries / f"{model.modelIdentifier}{sharedLibraryExtension}"))
    address, size = ctypes.c_void_p, ctypes.c_size_t
    prototypes = {"fmi2SetTime": [address, ctypes.c_double], "fmi2SetContinuousStates": [address, address, size],
                  "fmi2SetReal": [address, address, size, address], "fmi2GetDerivatives": [address, address, size]}
    for name, arguments in prototypes.items():
        getattr(binary, name).argtypes, getattr(binary, name).restype = arguments, ctypes.c_int
    set_time, set_states, set_real, get_derivatives = (binary.fmi2SetTime, binary.fmi2SetContinuousStates,
                                                       binary.fmi2SetReal, binary.fmi2GetDerivatives)
    length_refs = np.array(length_vr, dtype=np.uint32)
    refs, lengths_p, derivatives_p = length_refs.ctypes.data, lengths.ctypes.data, derivatives.ctypes.data

    # Each macro step in its own time tau = (t - t_k) / (t_k+1 - t_k) in [0, 1]: scikits.odes
    # 2.7.0 keeps tstop in single precision, which near t = 1 s would end a step up to 6e-8 s
    # early or late (16 Pa on a pressure rising at 250 bar/s); tstop = 1.0 is exact.
    def rhs(tau, y, ydot):
        t = held["t"] + tau * held["dt"]
        np.add(held["length"], held["velocity"] * (t - held["t"]), out=lengths)
        status = (set_time(component, t), set_states(component, np.ascontiguousarray(y).ctypes.data, n),
                  set_real(component, refs, len(length_refs), lengths_p),
                  get_derivatives(component, derivatives_p, n))
        assert max(status) <= 1, status  # fmi2OK or fmi2Warning from every call, as FMPy checks
        np.multiply(derivatives, held["dt"], out=ydot)

    solver = ode("cvode", rhs, old_api=False, rtol=rtol, atol=atol, max_steps=500000)
    solver.set_options(tstop=1.0)
    outputs = np.zeros((len(run.times), len(COMPARED)))
    outputs[0] = model.getReal(output_vr)
    for k in range(len(run.times) - 1):
        t0, t1 = run.times[k], run.times[k + 1]
        held.update(t=t0, dt=t1 - t0, length=run.lengths[k], velocity=run.velocities[k])
        model.setReal(input_vr, [*run.commands[k], *run.lengths[k], *run.velocities[k], run.swing_speeds[k]])
        solver.init_step(0.0, state)
        result = solver.step(1.0)
        if result.flag == StatusEnum.TSTOP_RETURN:
            landed = result.tstop
        else:
            assert result.flag == StatusEnum.SUCCESS, f"CVODE failed at t = {t0}: {result.message}"
            landed = result.values
        assert float(np.ravel(landed.t)[-1]) == 1.0, landed.t
        state = np.array(landed.y, dtype=float).reshape(-1, n)[-1]
        model.setTime(t1)
        model.setContinuousStates(state.ctypes.data_as(c_double_p), n)
        outputs[k + 1] = model.getReal(output_vr)
    fmu.free()
    return outputs


def relative_errors(run: Run, reference: np.ndarray) -> dict[str, float]:
    """max_t |CS - reference| / max_t |reference| for each compared output."""
    scale = np.max(np.abs(reference), axis=0)
    error = np.max(np.abs(run.outputs[:, : len(COMPARED)] - reference), axis=0)
    return {name: error[i] / scale[i] if scale[i] > 0 else error[i] for i, name in enumerate(COMPARED)}


# ------------------------------------------------------------------------------------------------


# The test's reference tolerance: at rtol 1e-9 the valve steps' reference lies within 4.2e-7 (of
# each output's largest magnitude) of rtol 1e-10's, a seven-hundredth of the largest CS error it
# measures (3.0e-4, bucket.pB, either way), in 0.7-0.9 of the time.
REFERENCE_RTOL = 1e-9


@pytest.fixture(scope="module")
def valve_steps():
    run = run_cs(valve_step_commands, 2.0)
    return run, run_me_reference(run, REFERENCE_RTOL)


def test_cs_at_1ms_within_half_a_percent_of_the_cvode_reference(valve_steps):
    """2 s of valve steps (boom, arm, bucket together beyond the pump's flow, then the swing,
    then all shut) with the loads in the loop: every pressure, force, the pump flow and the energy
    of the CS run at 1 ms macro steps lie within 0.5 % (of the output's largest magnitude) of CVODE
    at rtol 1e-9 on the same equations through ME."""
    run, reference = valve_steps
    errors = relative_errors(run, reference)
    worst = max(errors, key=errors.get)
    assert errors[worst] < 5e-3, {k: f"{v:.2e}" for k, v in errors.items()}
