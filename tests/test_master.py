"""The co-simulation master: consistent initialisation, agreement of macro steps and algorithms,
the interface's energy, the system file's roles, `excavator run` and how it fails."""
from __future__ import annotations

import ctypes
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.master import EXTRAPOLATION_WEIGHTS, CoSimulation, CoSimulationError, ParameterError, Settings
from cosim.planning import plan_path
from cosim.project import ROOT
from cosim.scenario import KeyPoint, load_scenario
from cosim.system import SYSTEM_FILE, load_system
from cosim.results import read_csv
from cosim.trajectory import reference_table

LEVELING = ROOT / "scenarios" / "leveling.toml"
NO_SOIL = {"mechanics.soil.profile_z[0]": -5.0}


@pytest.fixture(scope="module")
def system():
    return load_system()


@pytest.fixture(scope="module")
def short_leveling():
    """The leveling line's first 0.6 m in 4 s: the same machine and motion, a shorter run."""
    scenario = load_scenario(LEVELING)
    start = scenario.plan.keypoints[0].tip
    points = (KeyPoint(0.0, start, None), KeyPoint(4.0, start + np.array([-0.6, 0.0, 0.0]), None))
    return plan_path(dataclasses.replace(scenario.plan, keypoints=points), str(LEVELING), kin.default())


@pytest.fixture(scope="module")
def still(short_leveling):
    """The plan's first pose held for 1 s (a line of 1 nm): planned once for the module, as the
    pitch optimisation costs more than a short run."""
    start = short_leveling.tip[0, :3]
    scenario = load_scenario(LEVELING)
    points = (KeyPoint(0.0, start, None), KeyPoint(1.0, start + 1e-9, None))
    return plan_path(dataclasses.replace(scenario.plan, keypoints=points), "still", kin.default())


@pytest.fixture(scope="module")
def first_steps(short_leveling):
    """The leveling line's first 45 mm in 0.3 s, planned once for the module."""
    start = short_leveling.tip[0, :3]
    scenario = load_scenario(LEVELING)
    points = (KeyPoint(0.0, start, None), KeyPoint(0.3, start + np.array([-0.045, 0.0, 0.0]), None))
    return plan_path(dataclasses.replace(scenario.plan, keypoints=points), "0.3 seconds", kin.default())


def run(system, plan, settings=Settings(), parameters=None):
    simulation = CoSimulation(system, plan, settings, {**NO_SOIL, **(parameters or {})})
    try:
        return simulation.run()
    finally:
        simulation.free()


def tip(result) -> np.ndarray:
    return np.column_stack([result.columns[f"mechanics.tip.{a}"] for a in ("x", "y", "z")])


@pytest.mark.parametrize("changes", [{}, {"mechanics.boom.mass": 2275.0}, {"boom.bore": 0.13},
                                     {"mechanics.initial.payload": 900.0}, {"tank.pressure": 3e5, "arm.rod": 0.08}],
                         ids=["defaults", "boom 30 % heavier", "boom bore 130 mm", "payload 900 kg", "tank 3 bar, arm rod"])
def test_initialisation_without_transient(system, short_leveling, still, changes):
    """Started at the plan's first pose with the start the FMUs compute for it (the mechanics' holding
    forces, the hydraulics' pressures that give them), and told to stay there, the tip moves by
    under 2 mm in the first second, also with the machine changed."""
    start = short_leveling.tip[0, :3]
    result = run(system, still, parameters=changes)
    assert result.time[-1] == pytest.approx(1.0)
    drift = np.linalg.norm(tip(result) - tip(result)[0], axis=1)
    assert np.max(drift) < 2e-3
    assert np.linalg.norm(tip(result)[0] - start) < 1e-9


def test_the_start_is_computed_by_the_fmus(system, short_leveling):
    """The hydraulics' chambers start at the pressures that give the mechanics' holding forces, the
    load side raised, the other at tank pressure; the controller's first sample sees them."""
    simulation = CoSimulation(system, short_leveling, Settings(), {**NO_SOIL, "mechanics.initial.payload": 500.0})
    try:
        mechanics, hydraulics = simulation.instances["mechanics"], simulation.instances["hydraulics"]

        def read(instance, names: list[str]) -> np.ndarray:
            values = (ctypes.c_double * len(names))()
            instance.get(instance.references(names), values, 0.0)
            return np.array(values)

        cylinders = ("boom", "arm", "tele", "bucket")
        holding = read(mechanics, [f"{c}.holding_force" for c in cylinders])
        force = read(hydraulics, [f"{c}.force" for c in cylinders])
        np.testing.assert_allclose(force, holding, rtol=1e-9)
        assert abs(holding[0]) > 1e5, "the boom carries the attachment"
        tank = float(system.parameter("tank.pressure").default)
        pressures = read(hydraulics, [f"{c}.{side}" for c in cylinders for side in ("pA", "pB")]).reshape(4, 2)
        assert np.all(np.min(pressures, axis=1) == tank) and np.all(np.max(pressures, axis=1) > tank)
        seen = read(simulation.instances["controller"], [f"{c}.{side}" for c in cylinders for side in ("pA", "pB")])
        np.testing.assert_array_equal(seen, pressures.ravel())
    finally:
        simulation.free()


def test_half_macro_step_and_jacobi_agree(system, short_leveling):
    """Halving the macro step (1 -> 0.5 ms) changes the tip path by under 1 mm, Jacobi agrees with
    Gauss-Seidel within 2 mm, and extrapolating the coupling inputs changes it by under 1 mm."""
    reference = run(system, short_leveling)
    half = run(system, short_leveling, Settings(macro_step=5e-4))
    jacobi = run(system, short_leveling, Settings(algorithm="jacobi"))
    extrapolated = run(system, short_leveling, Settings(extrapolation=True))
    assert np.array_equal(reference.time, half.time)
    assert np.max(np.linalg.norm(tip(reference) - tip(extrapolated), axis=1)) < 1e-3
    assert np.max(np.linalg.norm(tip(reference) - tip(half), axis=1)) < 1e-3
    assert np.max(np.linalg.norm(tip(reference) - tip(jacobi), axis=1)) < 2e-3
    moved = np.linalg.norm(tip(reference)[-1] - tip(reference)[0])
    assert moved > 0.5  # it did travel the line


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_interface_energy_mismatch_is_small(system, short_leveling, algorithm):
    """What the hydraulics deliver and what the mechanics receive at the cylinders differ by under
    1e-4 of the pump's energy over the run; extrapolating the lagging inputs half a step ahead (the
    mean over the step) at least halves that, counted with the values each side was given."""
    held = run(system, short_leveling, Settings(algorithm=algorithm))
    extrapolated = run(system, short_leveling, Settings(algorithm=algorithm, extrapolation=True))
    pump = held.columns["hydraulics.pump.energy"][-1]
    assert pump > 1e3
    assert 0.0 < abs(held.interface_energy_mismatch) < 1e-4 * pump
    assert abs(extrapolated.interface_energy_mismatch) < 0.6 * abs(held.interface_energy_mismatch)


def test_interpolation_by_derivatives_lessens_the_interface_energy_mismatch(system, short_leveling):
    """FMI 2.0's input and output derivatives (interpolation = "derivatives"), counted with the mean
    of each ramp over the step: the mismatch is under 0.6 of the held inputs' (measured 0.41 against
    0.88 J for Gauss-Seidel at 1 ms, as 0.22 J at 0.25 ms held)."""
    held = run(system, short_leveling)
    interpolated = run(system, short_leveling, Settings(interpolation="derivatives"))
    assert 0.0 < abs(interpolated.interface_energy_mismatch) < 0.6 * abs(held.interface_energy_mismatch)


def test_interpolation_and_extrapolation_exclude_each_other(system, short_leveling):
    with pytest.raises(ValueError, match="exclude each other"):
        CoSimulation(system, short_leveling, Settings(interpolation="derivatives", extrapolation=True), NO_SOIL)
    with pytest.raises(ValueError, match="interpolation 'cubic' is not one of none, derivatives"):
        CoSimulation(system, short_leveling, Settings(interpolation="cubic"), NO_SOIL)


def plain_loop(simulation: CoSimulation, algorithm: str, extrapolation: bool,
               interpolation: bool = False) -> dict[str, float]:
    """The master's scheme written out one value and one FMI call at a time, after the docstrings
    of cosim.master and the roles of the system file: the outputs of every FMU at the plan's end.
    interpolation: every input from a coupled component gets a rate, its source's output
    derivative when the source steps later (or Jacobi), else (u(t + h) - u(t)) / h."""
    system, instances = simulation.system, simulation.instances
    connections = [c for c in system.connections if not c.at_initialization]
    inputs = {name: [c for c in connections if c.end_component == name] for name in instances}
    order, jacobi = system.coupled, algorithm == "jacobi"

    def ref(component: str, variable: str) -> ctypes.Array:
        return (ctypes.c_uint * 1)(instances[component].variables[variable].valueReference)

    def value(c) -> float:
        x = (ctypes.c_double * 1)()
        assert instances[c.start_component].slave.get_real(ref(c.start_component, c.start_variable), x) == 0
        return x[0]

    def give(c, x: float) -> None:
        assert instances[c.end_component].slave.set_real(ref(c.end_component, c.end_variable),
                                                         (ctypes.c_double * 1)(x)) == 0

    def lagging(c) -> bool:  # older than the target's step
        return c.start_component in order and (jacobi or order.index(c.start_component) > order.index(c.end_component))

    def output_derivative(c) -> float:
        x, one = (ctypes.c_double * 1)(), (ctypes.c_int * 1)(1)
        source = instances[c.start_component]
        assert source.dll.fmi2GetRealOutputDerivatives(ctypes.c_void_p(source.component),
                                                       ref(c.start_component, c.start_variable),
                                                       ctypes.c_size_t(1), one, x) == 0
        return x[0]

    def give_rate(c, rate: float) -> None:
        target, one = instances[c.end_component], (ctypes.c_int * 1)(1)
        assert target.dll.fmi2SetRealInputDerivatives(ctypes.c_void_p(target.component),
                                                      ref(c.end_component, c.end_variable), ctypes.c_size_t(1),
                                                      one, (ctypes.c_double * 1)(rate)) == 0

    h, multiple = simulation.settings.macro_step, simulation.sample_multiple
    plan = simulation.plan
    t0, steps = float(plan.time[0]), int(round((plan.time[-1] - plan.time[0]) / h))
    previous: dict[tuple[str, str], float] = {}
    # the values at t of the ramped inputs whose sources step first: at the start, their outputs
    at_start = {(c.end_component, c.end_variable): value(c) for name in order for c in inputs[name]
                if interpolation and c.start_component in order and not lagging(c)}
    for k in range(steps):
        t = t0 + k * h
        if k % multiple == 0:
            sampled = [(c, value(c)) for name in system.sampled for c in inputs[name]]
            for c, x in sampled:
                give(c, x)
            for name in system.sampled:
                assert instances[name].slave.do_step(t, multiple * h) == 0
        both = [c for name in order for c in inputs[name]]
        ramped = [c for c in both if interpolation and c.start_component in order]
        read = {(c.end_component, c.end_variable): value(c) for c in both} if jacobi else {}
        rates = {(c.end_component, c.end_variable): output_derivative(c) for c in ramped} if jacobi else {}
        for name in order:
            if not jacobi:  # after the components before it have stepped
                read.update({(c.end_component, c.end_variable): value(c) for c in inputs[name]})
                rates.update({(c.end_component, c.end_variable): output_derivative(c) for c in inputs[name]
                              if c in ramped and lagging(c)})
            for c in inputs[name]:
                key = (c.end_component, c.end_variable)
                x = read[key]
                if extrapolation and lagging(c) and k >= 1:
                    x = EXTRAPOLATION_WEIGHTS[0] * previous[key] + EXTRAPOLATION_WEIGHTS[1] * x
                if interpolation and c.start_component in order and not lagging(c):
                    give(c, at_start[key])
                    give_rate(c, (x - at_start[key]) / h)
                    at_start[key] = x
                    continue
                give(c, x)
                if interpolation and c.start_component in order:
                    give_rate(c, rates[key])
            assert instances[name].slave.do_step(t, h) == 0
        previous = read
    out = (ctypes.c_double * 1)()
    final = {}
    for name, instance in instances.items():
        for variable in system.component(name).real_outputs():
            instance.slave.get_real(ref(name, variable), out)
            final[f"{name}.{variable}"] = out[0]
    return final


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("extrapolation, interpolation", [(False, False), (True, False), (False, True)],
                         ids=["held", "extrapolated", "derivatives"])
def test_step_loop_makes_the_plain_exchanges(system, first_steps, algorithm, extrapolation, interpolation):
    """The master's step loop (in C) ends 0.3 s of the leveling in exactly the state that the same
    scheme written out with FMPy's list calls reaches, to the last bit: 300 macro steps, 30 of
    them the controller's samples, each exchange made the same way in every step (the plain loop
    in Python is what costs: over a second of the leveling it took 2.6 times as long, and met no
    other exchange)."""
    plan = first_steps
    settings = Settings(algorithm=algorithm, extrapolation=extrapolation,
                        interpolation="derivatives" if interpolation else "none")
    master = run(system, plan, settings)
    simulation = CoSimulation(system, plan, settings, NO_SOIL)
    try:
        plain = plain_loop(simulation, algorithm, extrapolation, interpolation)
    finally:
        simulation.free()
    assert master.time[-1] == pytest.approx(0.3)
    assert plain["mechanics.tip.x"] != master.columns["mechanics.tip.x"][0]  # it moved
    different = {name: (plain[name], column[-1]) for name, column in master.columns.items() if plain[name] != column[-1]}
    assert not different


def test_renamed_instances_give_the_same_result(system, short_leveling, tmp_path: Path):
    """The master takes every name and role from the system file: the same system with other
    instance names runs to the same values, bit for bit."""
    import re

    names = {"trajectory": "plan_player", "controller": "pid", "hydraulics": "circuit", "mechanics": "attachment"}
    text = re.sub(r'"(trajectory|controller|hydraulics|mechanics)(?=[."])', lambda m: '"' + names[m.group(1)],
                  SYSTEM_FILE.read_text())
    renamed_file = tmp_path / "renamed.toml"
    renamed_file.write_text(text)
    renamed = load_system(renamed_file)
    assert [c.name for c in renamed.components] == list(names.values())
    settings = Settings(algorithm="jacobi", extrapolation=True)
    original = run(system, short_leveling, settings)
    simulation = CoSimulation(renamed, short_leveling, settings, {"attachment.soil.profile_z[0]": -5.0})
    try:
        result = simulation.run()
    finally:
        simulation.free()
    assert len(result.columns) == len(original.columns) > 80
    for column, values in original.columns.items():
        instance, _, variable = column.partition(".")
        np.testing.assert_array_equal(result.columns[f"{names[instance]}.{variable}"], values, err_msg=column)
    assert result.interface_energy_mismatch == original.interface_energy_mismatch


def test_system_parameters_reach_every_consumer(system, short_leveling):
    """Each system parameter, changed, is the value of every parameter it binds once the FMUs are
    initialized; the mechanics' end stops follow the new cylinders and relief setting."""
    changed = {}
    for parameter in system.parameters:
        quantity = parameter.name.rpartition(".")[2]
        changed[parameter.name] = {"count": parameter.default + 1, "min_length": parameter.default + 5e-4,
                                   "stroke": parameter.default - 1e-3, "rod": parameter.default * 0.98,
                                   "overlap": 0.12}.get(quantity.replace("spool_", ""), parameter.default * 1.02)
    simulation = CoSimulation(system, short_leveling, Settings(), {**NO_SOIL, **changed})
    try:
        for parameter in system.parameters:
            for component, variable in parameter.bindings:
                instance = simulation.instances[component]
                if parameter.type == "Integer":
                    value = (ctypes.c_int * 1)()
                    assert instance.slave.get_integer(instance.references([variable]), value) == 0
                else:
                    value = (ctypes.c_double * 1)()
                    instance.get(instance.references([variable]), value, 0.0)
                assert value[0] == changed[parameter.name], f"{component}.{variable} of {parameter.name}"
        mechanics = simulation.instances["mechanics"]
        stiffness = (ctypes.c_double * 1)()
        mechanics.get(mechanics.references(["boom.end_stop_stiffness"]), stiffness, 0.0)
        penetration = float(mechanics.variables["end_stop.penetration"].start)
        expected = changed["boom.count"] * changed["pump.relief_pressure"] * np.pi / 4 * changed["boom.bore"] ** 2 \
            / penetration
        assert stiffness[0] == pytest.approx(expected, rel=1e-12)
    finally:
        simulation.free()


@pytest.fixture(scope="module")
def one_second(short_leveling):
    """The short leveling's first second, with the load-pressure feedback on in every channel (so
    that the controller's area ratios act)."""
    keep = short_leveling.time <= 1.0
    plan = dataclasses.replace(short_leveling, **{f: getattr(short_leveling, f)[keep] for f in
                                                  ("time", "tip", "tip_rate", "joints", "joint_rates", "actuators",
                                                   "actuator_rates")}, keypoint_times=np.array([0.0, 1.0]))
    feedback = {f"controller.{a}.kpl": 5e-9 for a in ("swing", "boom", "arm", "tele", "bucket")}
    return plan, feedback


def reacting(system, plan, parameters) -> dict[str, np.ndarray]:
    """Every recorded output of one run, per component, and the mechanics' end-stop stiffnesses."""
    simulation = CoSimulation(system, plan, Settings(), {**NO_SOIL, **parameters})
    try:
        mechanics = simulation.instances["mechanics"]
        names = [f"{c}.end_stop_stiffness" for c in ("boom", "arm", "tele", "bucket")]
        stiffness = (ctypes.c_double * len(names))()
        mechanics.get(mechanics.references(names), stiffness, 0.0)
        result = simulation.run()
    finally:
        simulation.free()
    out = {name: np.column_stack([v for k, v in result.columns.items() if k.startswith(f"{name}.")])
           for name in simulation.system.coupled + simulation.system.sampled}
    out["mechanics"] = np.concatenate([out["mechanics"].ravel(), np.array(stiffness)])
    return out


CHANGE = {"count": lambda x: x + 1, "bore": lambda x: 1.05 * x, "rod": lambda x: 0.9 * x,
          "min_length": lambda x: x + 5e-4, "stroke": lambda x: x - 5e-3, "pressure": lambda x: 2e5,
          "spool_overlap": lambda x: 0.15, "relief_pressure": lambda x: 100e5}


@pytest.mark.parametrize("name", [p.name for p in load_system().parameters])
def test_every_consumer_uses_its_system_parameter(system, one_second, name):
    """A system parameter changed changes what every FMU it binds computes in one second of the
    leveling (its outputs, or the mechanics' end stops); the mechanics' cylinder lengths and
    strokes, which act only at the stroke ends, instead move the range of lengths it accepts: a
    pose 1 mm outside the new range, or a range its joints cannot follow, is refused."""
    plan, feedback = one_second
    parameter = system.parameter(name)
    change = {name: CHANGE[name.split(".", 1)[1]](parameter.default)}
    if name.endswith(".min_length"):  # the stroke's far end kept: the strokes map onto the joints' whole ranges
        stroke = system.parameter(name.replace("min_length", "stroke"))
        change[stroke.name] = stroke.default - (change[name] - parameter.default)
    baseline = reacting(system, plan, feedback)
    changed = reacting(system, plan, {**feedback, **change})
    for component, variable in parameter.bindings:
        if variable.startswith("geometry.cylinders."):
            cylinder = variable.split(".")[2]
            start = plan.actuators[0][("swing", "boom", "arm", "tele", "bucket").index(cylinder)]
            end_of_range = start + 1e-3 if variable.endswith("Lmin") else \
                start - 1e-3 - float(system.component("hydraulics").variables[f"{cylinder}.min_length"].start)
            # refused by the cross-parameter checks, or before the FMUs run by the declared range (README of the mechanics, "Ranges")
            with pytest.raises((CoSimulationError, ParameterError),
                               match="initial pose|do not make a working machine|is outside \\[|outside the range .* declares"):
                CoSimulation(system, plan, Settings(), {**NO_SOIL, name: end_of_range}).free()
        else:
            assert not np.array_equal(changed[component], baseline[component]), f"{component}.{variable}"


def test_the_trajectory_plays_the_planned_references(system, short_leveling):
    """The Trajectory FMU gives the controller, at every sample instant, the planned references
    of cosim.trajectory to the last bit (the plan written into its resources/plan.csv)."""
    result = run(system, short_leveling)
    period = float(system.component("controller").variables["sample_time"].start)
    times, table = reference_table(short_leveling, period)
    rows = np.round((result.time - result.time[0]) / period).astype(int)
    assert np.allclose(times[rows], result.time, rtol=0, atol=1e-12)
    for name, values in table.items():
        np.testing.assert_array_equal(result.columns[f"trajectory.{name}"], values[rows], err_msg=name)
    assert np.ptp(result.columns["trajectory.boom.reference"]) > 0.01, "the plan moves the boom"


# Every value in its declared range, yet the mechanics refuses its first step: 50 ms macro steps
# (the controller sampling at each) need 5000 integrator steps of at most 1e-5 s, beyond its
# budget of 3000 per fmi2DoStep (fmus/mechanics/README.md).
BEYOND_THE_STEP_BUDGET = (Settings(macro_step=0.05, output_interval=0.05),
                          {**NO_SOIL, "mechanics.solver.max_step": 1e-5, "controller.sample_time": 0.05})


def test_freed_simulation_leaves_no_unpacked_fmus(system, short_leveling, tmp_path, monkeypatch):
    """Each simulation unpacks the FMUs for itself and removes them when freed, after a run and
    after a failed one alike: a sweep of thousands of runs leaves nothing behind."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    simulation = CoSimulation(system, short_leveling, Settings(), NO_SOIL)
    unpacked = list(tmp_path.iterdir())
    assert len(unpacked) == 1 and {p.name for p in unpacked[0].iterdir()} == {"trajectory", "controller", "hydraulics",
                                                                             "mechanics"}
    simulation.free()
    failing = CoSimulation(system, short_leveling, *BEYOND_THE_STEP_BUDGET)
    try:
        with pytest.raises(CoSimulationError):
            failing.run()
    finally:
        failing.free()
    assert not list(tmp_path.iterdir())


def test_unknown_parameter_lists_near_matches(system, short_leveling):
    """A parameter no FMU has is refused before anything runs, with the near matches."""
    with pytest.raises(ParameterError, match=r"mechanics\.soil\.cohesion"):
        CoSimulation(system, short_leveling, Settings(), {"mechanics.soil.cohesin": 1.0})
    with pytest.raises(ParameterError, match="no instance 'mechanic' and no system parameter of that name; did you "
                                             "mean mechanics"):
        CoSimulation(system, short_leveling, Settings(), {"mechanic.soil.cohesion": 1.0})


def test_fmu_failure_names_fmu_time_and_log(system, short_leveling):
    """A macro step the mechanics' integrator cannot cover in its budget of steps is reported with
    the FMU, the time and the FMU's own log."""
    simulation = CoSimulation(system, short_leveling, *BEYOND_THE_STEP_BUDGET)
    try:
        with pytest.raises(CoSimulationError) as caught:
            simulation.run()
    finally:
        simulation.free()
    error = caught.value
    assert error.component == "mechanics" and error.function == "fmi2DoStep" and error.status in (2, 3)
    assert "more than" in str(error) and "integrator steps" in str(error)


def excavator(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT)


def short_scenario(tmp_path: Path, extra: str = "") -> Path:
    text = LEVELING.read_text().replace("time_s = 10.0", "time_s = 2.0").replace("[5500.0, 0.0, -1000.0]",
                                                                                 "[7200.0, 0.0, -1000.0]")
    path = tmp_path / "short.toml"
    path.write_text(text + extra)
    return path


def test_excavator_run_writes_the_contract(tmp_path: Path):
    """timeseries.csv (time, instance.variable, plan.tip.*), summary.json with tip_error_mm and the
    KPIs, and the figures."""
    out = tmp_path / "out"
    result = excavator("run", str(short_scenario(tmp_path)), "--out", str(out), "--set", "controller.boom.ap=7")
    assert result.returncode == 0, result.stderr
    columns = read_csv(out / "timeseries.csv")
    assert list(columns)[0] == "time"
    for name in ("mechanics.tip.x", "hydraulics.boom.pA", "controller.boom.command", "plan.tip.x", "plan.tip.z"):
        assert name in columns
    assert columns["time"][-1] == pytest.approx(2.0)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tip_error_mm"]) == {"max_x", "mean_x", "max_z", "mean_z", "rms", "max_distance"}
    assert set(summary["relief_margin_bar"]) == {"swing.cross_relief", "pump"} | {
        f"{c}.{side}" for c in ("boom", "arm", "tele", "bucket") for side in ("pA", "pB")}
    swing_difference = np.max(np.abs(columns["hydraulics.swing.pA"] - columns["hydraulics.swing.pB"])) / 1e5
    assert summary["relief_margin_bar"]["swing.cross_relief"] == pytest.approx(280.0 - swing_difference, rel=1e-9)
    assert summary["relief_margin_bar"]["boom.pA"] == pytest.approx(
        380.0 - np.max(columns["hydraulics.boom.pA"]) / 1e5, rel=1e-9)
    assert summary["parameters"]["controller.boom.ap"] == 7.0
    assert set(summary["fmu_sha256"]) == {"trajectory", "controller", "hydraulics", "mechanics"}
    assert summary["real_time_factor"] > 1.0
    errors = np.hypot(columns["mechanics.tip.x"] - columns["plan.tip.x"], columns["mechanics.tip.z"] - columns["plan.tip.z"])
    assert summary["tip_error_mm"]["max_x"] == pytest.approx(
        1000 * np.max(np.abs(columns["mechanics.tip.x"] - columns["plan.tip.x"])), rel=1e-6)
    assert np.max(errors) < 0.1  # it tracks the plan (tuning targets: README)
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "tip_path_xz.png" in figures and "pressures.png" in figures


def test_excavator_run_bad_set_and_failure_write_nothing(tmp_path: Path, capfd):
    """An unknown --set name is a one-line error with near matches; an FMU failure names the FMU,
    the time and its log; neither leaves an output directory. (The command in this process, what
    it writes to the file descriptors captured: its exit status as a process is
    test_excavator_run_writes_the_contract's.)"""
    from cosim import cli

    out = tmp_path / "out"
    scenario = short_scenario(tmp_path)
    capfd.readouterr()
    assert cli.main(["run", str(scenario), "--out", str(out), "--set", "controller.boom.app=7"]) == 2
    bad = capfd.readouterr().err
    assert len(bad.strip().splitlines()) == 1 and "did you mean controller.boom.ap" in bad
    failing = tmp_path / "failing.toml"
    failing.write_text(scenario.read_text().replace("macro_step_s = 0.001", "macro_step_s = 0.05")
                       .replace("output_interval_s = 0.01", "output_interval_s = 0.05"))
    assert cli.main(["run", str(failing), "--out", str(out), "--set", "mechanics.solver.max_step=1e-5",
                     "--set", "controller.sample_time=0.05"]) == 1
    failed = capfd.readouterr().err
    assert "mechanics: fmi2DoStep returned" in failed and "integrator steps" in failed
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["failing.toml", "short.toml"]


def test_controller_sample_time_follows_its_parameter(system, short_leveling):
    """The master steps the controller at the sample time it is given, which must be a whole
    multiple of the macro step."""
    simulation = CoSimulation(system, short_leveling, Settings(), {**NO_SOIL, "controller.sample_time": 0.01})
    try:
        assert simulation.sample_multiple == 10
    finally:
        simulation.free()
    with pytest.raises(ParameterError, match="whole multiple of the macro step"):
        CoSimulation(system, short_leveling, Settings(), {**NO_SOIL, "controller.sample_time": 0.0025})


def test_leveling_meets_its_targets(system):
    """The paper's leveling with the full hydraulic and multibody dynamics and the scenario's tuned
    controller: max tip error <= 8 mm in x and <= 6 mm in z (the paper's kinematic simulation: 17
    and 12 mm), the bucket skimming the ground."""
    from cosim.planning import plan_scenario
    from cosim.run import simulate, tip_errors

    scenario = load_scenario(LEVELING)
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, system, scenario.parameters)
    errors = tip_errors(result, plan)
    assert errors["max_x"] <= 8.0 and errors["max_z"] <= 6.0
    assert result.time[-1] == pytest.approx(10.0)
    assert np.max(result.columns["hydraulics.pump.pressure"]) < 343e5  # never at the relief


def test_dig_cycle_holds_what_it_reached(system):
    """The dig cycle with the scenario's tuned controller (README, "Measured"): the seven phases
    run, at least 800 kg is lifted, swung and dumped, no relief valve is reached, and the tip stays
    within 29.7 mm of the plan outside soil contact (29.0 mm when tuned, the issue's target 30 mm; the
    margin is for another libm's last digits, which moved the chaotic cycle of before by about 1 mm;
    the contractive one moves by less than 0.05 mm between macro steps of 1 and 0.5 ms)."""
    from cosim.planning import plan_scenario
    from cosim.run import relief_margins, simulate, tip_errors

    scenario = load_scenario(ROOT / "scenarios" / "dig_cycle.toml")
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, system, scenario.parameters)
    assert result.time[-1] == pytest.approx(35.0)
    payload = result.columns["mechanics.payload.mass"]
    at = {t: payload[np.searchsorted(result.time, t)] for t in (20.0, 25.0, 35.0)}
    assert at[20.0] >= 800.0 and at[25.0] >= 800.0, "carried through the lift and the swing"
    assert at[35.0] < 50.0, "dumped"
    assert min(relief_margins(system, result).values()) > 0.0
    assert tip_errors(result, plan)["max_distance"] < 29.7
