"""The co-simulation master: the FMUs of a system file (cosim.system, docs/system.md) through the
project's own FMI 2.0 binding (cosim.fmi2). The system file says which components there are and
how each is stepped; this module names none of them.

Set-up: every parameter is set before initialization (a system parameter on each of its
bindings, the plan's first pose on the initial-pose parameters, the plan itself into the plan
component's resources/plan.csv); in Initialization Mode every connection is propagated until no
value changes (so the mechanics' holding forces start the hydraulics' chambers, whose pressures
reach the controller's first sample); then every FMU leaves it.

Run: at each sample instant t_k the sampled components take their inputs (the newest outputs, all
read before any of them steps) and step over the sample period, their outputs then held; the
coupled components step every macro step, by Gauss-Seidel (default) or Jacobi. With interpolation
= "derivatives" (FMI 2.0's higher-order coupling, first order) each coupled component's inputs
from another coupled component are lines over the step instead of held values: for Gauss-Seidel the
first to step gets the others' values and output derivatives at t (extrapolation), a later one the
line from the values at t to those at t + h (continuous, piecewise linear); for Jacobi every one the
extrapolation (fmus/common/coupling.h). The run's FMI calls (the records, the sampled and the
coupled components' exchanges and steps) are made in C (cosim.coupling), a stretch of macro steps
per call, on buffers allocated once: the records into a preallocated NumPy array at the output
interval.
"""
from __future__ import annotations

import collections
import ctypes
import dataclasses
import difflib
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np
from numpy.typing import NDArray

from .coupling import StepLoop
from .fmi2 import InstantiationError, Model, Slave
from .fmi3 import Slave3
from .planning import Plan
from .results import interrupts_held
from .system import INTEGER_TYPES, REAL_TYPES, Component, System
from .trajectory import PLAN_FILE, write_plan

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
ALGORITHMS = ("gauss-seidel", "jacobi")
INTERPOLATIONS = ("none", "derivatives")
EXTRAPOLATION_WEIGHTS = np.array([-0.5, 1.5])  # on the values at t - h and t: the value at t + h/2
STRETCH = 1000  # macro steps per call into the C step loop: a Ctrl-C or a progress redraw waits for one (~0.05 s)


class CoSimulationError(RuntimeError):
    """An FMU refused a call: which one, when, and what it logged."""

    def __init__(self, component: str, function: str, time_s: float, status: int, log: list[str],
                 what: str | None = None):
        self.component, self.function, self.time, self.status, self.log = component, function, time_s, status, log
        lines = "\n".join(f"  {line}" for line in log[-10:]) or "  (the FMU logged nothing)"
        what = what or f"{component}: {function} returned {STATUS[status]}"
        super().__init__(f"{what} at t = {time_s:.6g} s; its log:\n{lines}")


class NonFiniteError(CoSimulationError):
    """An FMU handed the master a value that is not finite (NaN or Inf) with fmi2OK or fmi2Warning:
    which instance of which model, the call, the variable, the value and when."""

    def __init__(self, component: str, model: str, function: str, variable: str, value: float, time_s: float,
                 log: list[str]):
        self.model, self.variable, self.value = model, variable, value
        super().__init__(component, function, time_s, 0, log,
                         f"{component} (model {model}): {function} gave {variable} = {value}, which is not finite,")


class ParameterError(ValueError):
    """A --set or scenario parameter that no FMU has, that the system sets itself, or whose value
    the FMU's model description does not allow; key and reason when it is about one parameter."""

    def __init__(self, message: str, key: str = "", reason: str = ""):
        super().__init__(message)
        self.key, self.reason = key, reason


def _refused(key: str, reason: str) -> ParameterError:
    return ParameterError(f"{key}: {reason}", key, reason)


def _checked(key: str, instance: str, name: str, variable, value: float) -> float:
    """The value, if the variable's type and declared range (its model description) allow it."""
    value = float(value)
    if not math.isfinite(value):
        raise _refused(key, f"{value} is not finite")
    if variable.type in INTEGER_TYPES and value != int(value):
        raise _refused(key, f"{value:g}: {instance}.{name} is an Integer")
    low = float(variable.min) if variable.min is not None else -math.inf
    high = float(variable.max) if variable.max is not None else math.inf
    if not low <= value <= high:
        raise _refused(key, f"{value:g} is outside the range {instance}.{name} declares, [{low:g}, {high:g}]"
                            + (f" ({variable.unit})" if getattr(variable, "unit", None) else ""))
    return value


@dataclass(frozen=True)
class Settings:
    macro_step: float = 1e-3  # s
    algorithm: str = "gauss-seidel"
    output_interval: float = 0.01  # s
    extrapolation: bool = False  # the lagging coupling inputs extrapolated half a step ahead (see _lagging)
    tolerance: float = 1e-8  # the monolithic reference's relative tolerance (cosim.monolithic)
    interpolation: str = "none"  # "derivatives": the coupled inputs ramp over the step (module docstring)


def ramped(system: System, settings: Settings, source: str) -> bool:
    """Whether a link's values ramp over the step (interpolation): its source is coupled too."""
    return settings.interpolation == "derivatives" and source in system.coupled


def lagging(system: System, source: str, target: str, jacobi: bool) -> bool:
    """Whether a link's values are older than its target's step, which is where extrapolation
    applies: a coupled component's outputs both ways for Jacobi; for Gauss-Seidel those of a
    component that steps after its target (the others' are new, and the sampled components'
    are held between samples)."""
    order = system.coupled
    return source in order and (jacobi or order.index(source) > order.index(target))


def check_interpolation(system: System, settings: Settings) -> None:
    """With interpolation, every coupled component that takes a ramped input must interpolate
    its inputs, and every one that gives one its output derivatives (their model descriptions:
    checked before anything is planned, unpacked or instantiated)."""
    if settings.interpolation == "none":
        return
    links = dict.fromkeys((c.start_component, c.end_component) for c in system.connections if not c.at_initialization)
    for name in system.coupled:
        for source_name, target_name in (link for link in links if link[1] == name):
            if not ramped(system, settings, source_name):
                continue
            source, target = system.component(source_name).description, system.component(target_name).description
            if target.fmiVersion.startswith("3"):
                raise ParameterError(f"interpolation = \"derivatives\": {target_name} is an FMI 3.0 FMU, "
                                     "and FMI 3.0 has no input derivatives: set [run] interpolation = \"none\" "
                                     "(held inputs) or extrapolation = \"linear\" in the scenario")
            if not target.coSimulation.canInterpolateInputs:
                raise ParameterError(f"interpolation = \"derivatives\": {target_name} cannot interpolate "
                                     "its inputs (canInterpolateInputs=\"false\")")
            if (settings.algorithm == "jacobi" or lagging(system, source_name, target_name, False)) and \
                    (source.coSimulation.maxOutputDerivativeOrder or 0) < 1:
                raise ParameterError(f"interpolation = \"derivatives\": {source_name} gives no output "
                                     "derivatives (maxOutputDerivativeOrder=\"0\")")


class UnpackedFMUs(Protocol):
    """Directories of FMUs unpacked ahead of a simulation and reused by it (cosim.engine keeps one
    set per worker process). The plan component's directory must hold resources/plan.csv written
    for this plan at this sample period: write_plan writes it into a directory given to it."""

    def directory(self, component: Component, plan_period: float | None,
                  write_plan: Callable[[Path], None] | None) -> Path:
        """The component's unpacked FMU; plan_period and write_plan are given for the plan
        component only (None for the others)."""
        ...


class Finite:
    """Whether the values of a ctypes buffer are all finite, through a NumPy view made once (a
    view made per call costs more than the check itself)."""

    def __init__(self, values: ctypes.Array):
        self.values = np.ctypeslib.as_array(values)

    def finite(self) -> bool:
        return bool(np.isfinite(self.values).all())

    def first_not_finite(self) -> int:
        return int(np.argmin(np.isfinite(self.values)))


class Instance:
    """One FMU in the loop: FMI calls on buffers made once, its log kept for error reports. A
    Co-Simulation instance, or with model_exchange a Model Exchange one (cosim.monolithic)."""

    def __init__(self, component: Component, unpacked: Path, model_exchange: bool = False):
        self.name = component.name
        self.description = component.description
        self.variables = component.variables
        self.model = component.description.modelName
        self._real_names = {v.valueReference: n for n, v in component.variables.items() if v.type in REAL_TYPES}
        self.unpacked = unpacked
        self.log: collections.deque[str] = collections.deque(maxlen=50)
        interface = component.description.modelExchange if model_exchange else component.description.coSimulation
        if interface is None:
            raise CoSimulationError(self.name, "fmi2Instantiate", 0.0, 3,
                                    [f"{component.source} has no {'Model Exchange' if model_exchange else 'Co-Simulation'}"
                                     " interface"])
        fmi3 = component.description.fmiVersion.startswith("3")
        if fmi3 and model_exchange:
            raise CoSimulationError(self.name, "fmi3InstantiateModelExchange", 0.0, 3,
                                    [f"{component.source} is an FMI 3.0 FMU: the monolithic reference runs "
                                     "FMI 2.0 FMUs only"])
        try:
            binding = Slave3 if fmi3 else Model if model_exchange else Slave
            self.slave = binding(unpacked, interface.modelIdentifier, component.description.guid, self.name,
                                 self._logged)
        except InstantiationError:
            raise CoSimulationError(self.name, "fmi2Instantiate", 0.0, 3, list(self.log)) from None
        except OSError as error:  # the binary is missing or cannot be loaded
            raise CoSimulationError(self.name, "loading its binary", 0.0, 3, [str(error)],
                                    f"{self.name} ({component.source}): its binary cannot be loaded") from None
        self.component, self.dll = self.slave.component, self.slave.dll

    def _logged(self, status: int, message: str) -> None:
        self.log.append(f"[{STATUS[status] if status < len(STATUS) else status}] {message}")

    def references(self, names: list[str]) -> ctypes.Array:
        missing = [n for n in names if n not in self.variables]
        if missing:
            raise ParameterError(f"{self.name} has no variable {missing[0]!r}")
        return (ctypes.c_uint * len(names))(*(self.variables[n].valueReference for n in names))

    def check(self, function: str, status: int, time_s: float) -> None:
        if status > 1:
            raise CoSimulationError(self.name, function, time_s, status, list(self.log))

    def not_finite(self, function: str, reference: int | None, value: float, time_s: float, what: str = "") -> None:
        """Raise the NonFiniteError of the Real variable of this value reference (what: e.g. "the
        derivative of " for an output derivative; reference None: what alone names the value)."""
        variable = "" if reference is None else self._real_names.get(reference, f"value reference {reference}")
        raise NonFiniteError(self.name, self.model, function, f"{what}{variable}", value, time_s, list(self.log))

    def get(self, refs: ctypes.Array, values: ctypes.Array, time_s: float, view: Finite | None = None) -> None:
        """fmi2GetReal into values, checked finite (view: a Finite of values, kept by a caller that
        reads often)."""
        self.check("fmi2GetReal", self.slave.get_real(refs, values), time_s)
        view = view or Finite(values)
        if not view.finite():
            index = view.first_not_finite()
            self.not_finite("fmi2GetReal", refs[index], float(view.values[index]), time_s)

    def set(self, refs: ctypes.Array, values: ctypes.Array, time_s: float) -> None:
        self.check("fmi2SetReal", self.slave.set_real(refs, values), time_s)

    def set_named(self, values: dict[str, float], time_s: float) -> None:
        """Parameters or inputs by name, Integer ones as integers."""
        integer = {n: v for n, v in values.items() if self.variables[n].type in INTEGER_TYPES}
        real = {n: v for n, v in values.items() if n not in integer}
        if real:
            self.set(self.references(list(real)), (ctypes.c_double * len(real))(*real.values()), time_s)
        if integer:
            status = self.slave.set_integer(self.references(list(integer)),
                                            (ctypes.c_int * len(integer))(*(int(v) for v in integer.values())))
            self.check("fmi2SetInteger", status, time_s)

    def step(self, time_s: float, step: float) -> None:
        self.check("fmi2DoStep", self.slave.do_step(time_s, step), time_s)

    def free(self) -> None:
        self.slave.terminate()  # an instance in the error state refuses; freeing still releases it
        self.slave.free()


class Link:
    """Values from one component's outputs into another's inputs, through one buffer."""

    def __init__(self, source: Instance, target: Instance, source_names: list[str], target_names: list[str]):
        self.source, self.target = source, target
        self.source_refs, self.target_refs = source.references(source_names), target.references(target_names)
        self.values = (ctypes.c_double * len(source_names))()
        self._finite = Finite(self.values)
        self.names = tuple(f"{target.name}.{n}" for n in target_names)
        self.offset = 0  # its first column in the run's coupling history

    def pull(self, time_s: float) -> None:
        self.source.get(self.source_refs, self.values, time_s, self._finite)
        self.target.set(self.target_refs, self.values, time_s)


@dataclass
class RunResult:
    time: NDArray[np.float64]
    columns: dict[str, NDArray[np.float64]]
    interface_energy_mismatch: float  # J, integral over the power ports of (given - received power)
    largest_jumps: dict[str, float]  # per coupled input, the largest change between macro steps
    wall_time: float
    settings: Settings
    parameters: dict[str, dict[str, float]]
    integrator: dict[str, float] = dataclasses.field(default_factory=dict)  # the monolithic solver's counts
    cpu_time: float = 0.0  # s, the process's CPU time over wall_time's span (other jobs change it less)


def parameter_bindings(system: System, key: str) -> tuple[tuple[str, str], ...]:
    """The (instance, variable) pairs a parameter name sets: a system parameter's bindings, or an
    'instance.parameter' alone. Refused: names no FMU has (with the near matches), a bound
    parameter set directly (the message names its system parameter), the initial pose (the plan's)."""
    shared = system.parameter(key)
    if shared is not None:
        return tuple(shared.bindings)
    names = {c.name: c.variables for c in system.components}
    name, _, variable = key.partition(".")
    if name not in names:
        near = difflib.get_close_matches(name, names, n=3) or difflib.get_close_matches(
            key, [p.name for p in system.parameters], n=3)
        raise _refused(key, f"no instance {name!r} and no system parameter of that name"
                       + (f"; did you mean {', '.join(near)}?" if near else f" (instances: {', '.join(names)})"))
    known = names[name]
    if variable not in known or known[variable].causality != "parameter":
        candidates = [n for n, v in known.items() if v.causality == "parameter"]
        near = difflib.get_close_matches(variable, candidates, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(f'{name}.{n}' for n in near)}?" if near else ""
        raise _refused(key, f"{name} has no parameter {variable!r}{hint}")
    bound = system.bound()
    if (name, variable) in bound:
        shared = system.parameter(bound[(name, variable)])
        raise _refused(key, f"bound to the system parameter {shared.name}: set {shared.name}, which sets "
                            f"{', '.join(f'{c}.{v}' for c, v in shared.bindings)}")
    if (name, variable) in set(system.initial_pose):
        raise _refused(key, "the plan's first pose: change the scenario's plan instead")
    return ((name, variable),)


def resolve_parameters(system: System, parameters: dict[str, float]) -> dict[str, dict[str, float]]:
    """Per component, its parameter values (parameter_bindings: where each goes, and the names
    refused). Refused besides: a value that is not finite, outside the range the FMU declares
    (min, max) or not whole for an Integer (which the FMU would refuse at fmi2SetReal, or truncate)."""
    resolved: dict[str, dict[str, float]] = {c.name: {} for c in system.components}
    for key, value in parameters.items():
        for component, variable in parameter_bindings(system, key):
            resolved[component][variable] = _checked(key, component, variable,
                                                      system.component(component).variables[variable], value)
    return resolved


def output_columns(outputs: dict[str, list[str]], table: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """A column per `<instance>.<variable>` of a table whose rows hold every component's Real
    outputs, the components in the order of outputs."""
    columns, offset = {}, 0
    for name, names in outputs.items():
        for i, variable in enumerate(names):
            columns[f"{name}.{variable}"] = table[:, offset + i]
        offset += len(names)
    return columns


class Records:
    """Every component's Real outputs at the record instants, into arrays allocated once for the run."""

    def __init__(self, instances: dict[str, Instance], components: list[Component], rows: int):
        self._instances = instances
        self._names = {c.name: c.real_outputs() for c in components}
        self._refs = {name: instances[name].references(names) for name, names in self._names.items()}
        self._values = {name: (ctypes.c_double * len(names))() for name, names in self._names.items()}
        self._finite = {name: Finite(values) for name, values in self._values.items()}
        self._table = np.empty((rows, sum(len(names) for names in self._names.values())))
        self._times = np.empty(rows)
        self._count = 0

    def take(self, t: float) -> None:
        offset = 0
        for name, names in self._names.items():
            self._instances[name].get(self._refs[name], self._values[name], t, self._finite[name])
            n = len(names)
            self._table[self._count, offset:offset + n] = np.frombuffer(self._values[name], dtype=np.float64, count=n)
            offset += n
        self._times[self._count] = t
        self._count += 1

    def result(self) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
        """The record times, and a column per `<instance>.<variable>`."""
        return self._times[:self._count], output_columns(self._names, self._table[:self._count])


class CoSimulation:
    """Set up once (the plan's first pose and the start the FMUs compute for it), then run()."""

    model_exchange = False  # the coupled components through Model Exchange (cosim.monolithic)
    algorithms = ALGORITHMS

    def __init__(self, system: System, plan: Plan, settings: Settings = Settings(),
                 parameters: dict[str, float] | None = None, unpacked: UnpackedFMUs | None = None):
        """unpacked: FMUs unpacked already, used as they are (default: each FMU extracted into a
        temporary directory of this simulation, removed by free())."""
        if settings.algorithm not in self.algorithms:
            raise ValueError(f"algorithm {settings.algorithm!r} is not one of {', '.join(self.algorithms)}")
        if settings.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation {settings.interpolation!r} is not one of {', '.join(INTERPOLATIONS)}")
        if settings.interpolation != "none" and settings.extrapolation:
            raise ValueError("interpolation = \"derivatives\" and extrapolation exclude each other: choose one")
        if not self.model_exchange:
            check_interpolation(system, settings)
        self.system, self.plan, self.settings = system, plan, settings
        self.parameters = resolve_parameters(system, parameters or {})  # per component, as set
        self.initial_pose: dict[str, dict[str, float]] = collections.defaultdict(dict)  # from the plan
        for (component, variable), value in zip(system.initial_pose, plan.actuators[0]):
            self.initial_pose[component][variable] = float(value)
        self.connected_start: dict[tuple[str, str], float] = {}  # (component, input) -> its value at the start
        self.sample_multiple = self._sample_multiple()
        # without unpacked FMUs given: unpacked for this simulation alone, removed by free() (or
        # when it is collected)
        self._unpacked: tempfile.TemporaryDirectory | None = None
        self.instances: dict[str, Instance] = {}
        try:
            if unpacked is None:
                with interrupts_held():  # a Ctrl-C while it is made comes once free() can remove it
                    self._unpacked = tempfile.TemporaryDirectory(prefix="cosim_")
            for c in system.components:
                self.instances[c.name] = Instance(c, self._directory(c, unpacked),
                                                  self.model_exchange and c.name in system.coupled)
            self._initialize()
            self._links = self._make_links()
        except BaseException:
            self.free()
            raise

    # -- set-up ---------------------------------------------------------------------------------------
    def _sample_multiple(self) -> int:
        component, variable = self.system.sample_time
        sample = self.parameters[component].get(variable,
                                                  float(self.system.component(component).variables[variable].start))
        multiple = int(round(sample / self.settings.macro_step))
        if multiple < 1 or abs(multiple * self.settings.macro_step - sample) > 1e-9 * sample:
            raise ParameterError(f"{component}.{variable} = {sample:g} s must be a whole multiple of the macro step "
                                 f"{self.settings.macro_step:g} s")
        return multiple

    def _directory(self, component: Component, unpacked: UnpackedFMUs | None) -> Path:
        """The component's unpacked FMU, the plan component's with this plan in it."""
        is_plan = component.name == self.system.plan
        if unpacked is not None:
            period = self.sample_multiple * self.settings.macro_step
            return unpacked.directory(component, period if is_plan else None,
                                      (lambda directory: self._write_plan(component, directory)) if is_plan else None)
        directory = component.unpack(Path(self._unpacked.name) / component.name)
        if is_plan:
            self._write_plan(component, directory)
        return directory

    def _write_plan(self, component: Component, unpacked: Path) -> None:
        """The plan at the sample instants, as the plan component plays it."""
        (unpacked / "resources").mkdir(exist_ok=True)
        write_plan(unpacked / "resources" / PLAN_FILE, self.plan, self.sample_multiple * self.settings.macro_step,
                   component.real_outputs())

    def _initialize(self) -> None:
        t0 = float(self.plan.time[0])
        for name, instance in self.instances.items():
            instance.check("fmi2SetupExperiment", instance.slave.setup_experiment(t0), t0)
            instance.set_named({**self.initial_pose.get(name, {}), **self.parameters[name]}, t0)
        for instance in self.instances.values():
            instance.check("fmi2EnterInitializationMode", instance.slave.enter_initialization(), t0)
        self._propagate(t0)
        for instance in self.instances.values():
            instance.check("fmi2ExitInitializationMode", instance.slave.exit_initialization(), t0)

    def _propagate(self, t0: float) -> None:
        """Every connection, again and again until no value changes: the start each FMU computes in
        Initialization Mode from what the others give it (no algebraic loop: it settles in as many
        passes as the longest chain of connections)."""
        given: dict[tuple[str, str], float] = {}
        value = (ctypes.c_double * 1)()
        for _ in range(len(self.instances) + 2):
            changed = False
            for c in self.system.connections:
                source, target = self.instances[c.start_component], self.instances[c.end_component]
                source.get(source.references([c.start_variable]), value, t0)
                if given.get((c.end_component, c.end_variable)) != value[0]:
                    target.set(target.references([c.end_variable]), value, t0)
                    given[(c.end_component, c.end_variable)] = value[0]
                    changed = True
            if not changed:
                self.connected_start = given
                return
        raise RuntimeError(f"{self.system.path}: the initialization does not settle: connections keep changing "
                           "values (an algebraic loop at initialization?)")

    def _ramped(self, link: Link) -> bool:
        return ramped(self.system, self.settings, link.source.name)

    def _make_links(self) -> dict[str, list[Link]]:
        """Per target component, its run-time inputs grouped by source component."""
        grouped: dict[tuple[str, str], list] = collections.defaultdict(list)
        for c in self.system.connections:
            if not c.at_initialization:
                grouped[(c.start_component, c.end_component)].append(c)
        links: dict[str, list[Link]] = collections.defaultdict(list)
        for (source, target), connections in grouped.items():
            links[target].append(Link(self.instances[source], self.instances[target],
                                      [c.start_variable for c in connections], [c.end_variable for c in connections]))
        return links

    # -- the run ------------------------------------------------------------------------------------
    def run(self, progress: Callable[[float], None] | None = None) -> RunResult:
        settings, plan, coupled_names = self.settings, self.plan, self.system.coupled
        h = settings.macro_step
        t0, t_end = float(plan.time[0]), float(plan.time[-1])
        steps = int(round((t_end - t0) / h))
        every = max(1, int(round(settings.output_interval / h)))
        multiple = self.sample_multiple
        outputs = {c.name: c.real_outputs() for c in self.system.components}
        records = [(self.instances[name], self.instances[name].references(names)) for name, names in outputs.items()]
        table = np.empty((steps // every + 1, sum(len(names) for names in outputs.values())))
        # every value given to a coupled component at every macro step: the coupling jumps and the
        # interface's energy follow from it after the run, at no cost per step
        coupled = [link for name in coupled_names for link in self._links[name]]
        width = 0
        for link in coupled:
            link.offset = width
            width += len(link.values)
        history = np.zeros((steps + 1, width))
        slopes = np.zeros((steps + 1, width)) if settings.interpolation == "derivatives" else None
        jacobi = settings.algorithm == "jacobi"
        extrapolate = settings.extrapolation
        loop = StepLoop([(self.instances[name], self._links[name]) for name in coupled_names],
                        lambda link: self._lagging(link, jacobi), jacobi, extrapolate, EXTRAPOLATION_WEIGHTS,
                        t0, h, history, slopes, self._ramped,
                        [(self.instances[name], self._links[name]) for name in self.system.sampled], multiple,
                        records, table, every)
        cpu_started, started = time.process_time(), time.perf_counter()
        for k in range(0, steps, STRETCH):
            if progress is not None:
                progress(k / steps)
            loop.run_steps(k, min(steps, k + STRETCH))
        loop.finish(steps)  # the last record, and the last values for the interface's energy
        if progress is not None:
            progress(1.0)
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
        times = t0 + np.arange(0, steps + 1, every) * h
        columns = output_columns(outputs, table)
        jumps = np.max(np.abs(np.diff(history[:steps], axis=0)), axis=0) if steps > 1 else np.zeros(width)
        names = [n for link in coupled for n in link.names]
        mismatch = self._interface_energy(history, slopes, names, jacobi, extrapolate, h) * h
        return RunResult(times, columns, mismatch, dict(zip(names, jumps.tolist())), wall, settings,
                         self.parameters, cpu_time=cpu)

    def _lagging(self, link: Link, jacobi: bool) -> bool:
        return lagging(self.system, link.source.name, link.target.name, jacobi)

    def _interface_energy(self, history: NDArray[np.float64], slopes: NDArray[np.float64] | None,
                          names: list[str], jacobi: bool, extrapolate: bool, h: float) -> float:
        """Sum over the macro steps of the power the effort's source gives (its effort at its step's
        end times the flow it was given) minus the power the flow's source receives (the effort it
        was given times its flow at its step's end), in W; times the step it is the energy mismatch.
        What was given is its mean over the step: a held value, or a ramp's value at the step's
        middle. Row k of the history holds what was given at step k: an output taken after its
        source's step k (Gauss-Seidel, the source stepping first) is that source's value at its
        step's end, otherwise row k + 1 is; with interpolation row k is every ramped input's value at
        the step's start (fmus/common/coupling.h), so row k + 1 is its source's at the step's end."""
        order = self.system.coupled

        def index(connection) -> int:
            return names.index(f"{connection.end_component}.{connection.end_variable}")

        def at_end(connection) -> NDArray[np.float64]:
            x = history[:, index(connection)]
            first = not jacobi and order.index(connection.start_component) < order.index(connection.end_component)
            return x[:-1] if first and slopes is None else x[1:]  # a port joins coupled components: ramped

        def given(connection) -> NDArray[np.float64]:
            x = history[:, index(connection)]
            lagging = jacobi or order.index(connection.start_component) > order.index(connection.end_component)
            if extrapolate and lagging:  # what the step loop gives from row 1 on
                x = np.concatenate([x[:1], EXTRAPOLATION_WEIGHTS[0] * x[:-1] + EXTRAPOLATION_WEIGHTS[1] * x[1:]])
            if slopes is not None:
                x = x + 0.5 * h * slopes[:, index(connection)]
            return x[:-1]

        ports = self.system.ports
        if not ports:
            return 0.0
        source_effort = np.column_stack([at_end(p.effort) for p in ports])
        source_flow = np.column_stack([given(p.flow) for p in ports])
        target_effort = np.column_stack([given(p.effort) for p in ports])
        target_flow = np.column_stack([at_end(p.flow) for p in ports])
        return float(np.sum(source_effort * source_flow) - np.sum(target_effort * target_flow))

    def free(self) -> None:
        for instance in self.instances.values():
            instance.free()
        self.instances = {}
        if self._unpacked is not None:
            self._unpacked.cleanup()


def console_progress(label: str) -> Callable[[float], None]:
    """A one-line progress bar on stderr, redrawn at each whole percent (nothing when not a terminal)."""
    state = {"last": -1}
    if not sys.stderr.isatty():
        return lambda fraction: None

    def show(fraction: float) -> None:
        percent = int(fraction * 100)
        if percent != state["last"]:
            state["last"] = percent
            bar = "#" * (percent // 4) + "." * (25 - percent // 4)
            sys.stderr.write(f"\r{label} [{bar}] {percent:3d} %")
            if percent >= 100:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return show
