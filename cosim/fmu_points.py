"""Model Exchange instances of the project's FMUs at states of a co-simulated run: the run's time
series, parameters and connections (Run), an FMU of the run's system in Continuous-Time Mode with
the run's parameters (PointInstance), put at the run's states and inputs at a time, with the
locals the time series does not hold rebuilt from it (hydraulic_state, mechanical_state).

Through FMPy's public API (read_model_description, extract, FMU2Model) and cosim.fmu_jacobian's
state access, so that the FMUs are seen as any Model Exchange importer sees them: the
directional-derivative tests and bench compare Jacobians on these instances.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model
from numpy.typing import NDArray

from cosim.fmu_jacobian import Layout, layout, set_states, states
from cosim.fmu_log import LogRoute
from cosim.master import resolve_parameters
from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.run import simulate
from cosim.scenario import load_scenario
from cosim.system import load_system

DIG_CYCLE = ROOT / "scenarios" / "dig_cycle.toml"
PHASE_MIDDLES = [2.5 + 5.0 * k for k in range(7)]  # the dig cycle's seven phases of 5 s


@dataclass(frozen=True)
class Run:
    time: NDArray[np.float64]
    columns: dict[str, NDArray[np.float64]]
    parameters: dict[str, dict[str, float]]  # per component, as the run set them
    sources: dict[tuple[str, str], str]  # (component, input) -> the timeseries column that feeds it
    fmus: dict[str, Path]  # per component, the .fmu the run co-simulated

    def index(self, t: float) -> int:
        """The first sample at or after t."""
        return int(np.searchsorted(self.time, t))

    def rate_of(self, column: str, t: float) -> float:
        return float(np.interp(t, self.time, np.gradient(self.columns[column], self.time)))


def co_simulated(scenario_path: Path) -> Run:
    """The scenario co-simulated as it says, on the project's system."""
    system = load_system()
    scenario = load_scenario(scenario_path)
    result = simulate(scenario, plan_scenario(scenario), system, scenario.parameters)
    sources = {(c.end_component, c.end_variable): f"{c.start_component}.{c.start_variable}"
               for c in system.connections if not c.at_initialization}
    return Run(result.time, result.columns, resolve_parameters(system, scenario.parameters), sources,
               {c.name: c.source for c in system.components})


def dig_cycle() -> Run:
    """The dig cycle co-simulated as its scenario says (about a second)."""
    return co_simulated(DIG_CYCLE)


class PointInstance:
    """One Model Exchange instance of a component of the run, in Continuous-Time Mode with the
    run's parameters; its log messages kept in `log` as (status, category, message). Free it
    (free(), or use it as a context manager): that also removes its unpacked copy."""

    def __init__(self, run: Run, component: str):
        self.run = run
        self.component = component
        self.description = read_model_description(str(run.fmus[component]))
        self.layout: Layout = layout(self.description)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.log: list[tuple[int, str, str]] = []
        self._unpacked = Path(extract(str(run.fmus[component])))
        self._log = LogRoute(lambda status, category, message: self.log.append((status, category, message)))
        try:
            self.fmu = FMU2Model(guid=self.description.guid, unzipDirectory=str(self._unpacked),
                                 modelIdentifier=self.description.modelExchange.modelIdentifier,
                                 instanceName=component)
        except BaseException:
            self._log.close()
            shutil.rmtree(self._unpacked, ignore_errors=True)
            raise
        try:
            self.fmu.instantiate(callbacks=self._log.callbacks)
        except BaseException:
            self._log.close()
            self.fmu.freeLibrary()
            shutil.rmtree(self._unpacked, ignore_errors=True)
            raise
        self._freed = False
        try:
            self._initialize(run.parameters.get(component, {}))
        except BaseException:
            self.free()
            raise

    def _initialize(self, parameters: dict[str, float]) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        integers = {n: v for n, v in parameters.items() if self.variables[n].type == "Integer"}
        reals = {n: v for n, v in parameters.items() if n not in integers}
        if integers:
            self.fmu.setInteger(self.references(*integers), [int(v) for v in integers.values()])
        if reals:
            self.fmu.setReal(self.references(*reals), list(reals.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def references(self, *names: str) -> list[int]:
        return [self.variables[n].valueReference for n in names]

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal(self.references(*names))

    def put_at(self, t: float, given: dict[str, float]) -> None:
        """The run's values at t: the states recorded (or given by name) and the inputs their
        sources had."""
        lay = self.layout
        i = self.run.index(t)
        x = states(self.fmu, lay)
        for k in lay.knowns[:lay.state_count]:
            x[k.state_index] = given[k.name] if k.name in given else self.run.columns[f"{self.component}.{k.name}"][i]
        set_states(self.fmu, x)
        inputs = {k.name: float(self.run.columns[self.run.sources[(self.component, k.name)]][i])
                  for k in lay.knowns[lay.state_count:] if (self.component, k.name) in self.run.sources}
        if inputs:
            self.fmu.setReal(self.references(*inputs), list(inputs.values()))
        self.fmu.setTime(float(self.run.time[i]))

    def typical_changes(self) -> NDArray[np.float64]:
        """Per known: its magnitude at the point, at least its nominal and 1."""
        lay = self.layout
        values = np.concatenate([states(self.fmu, lay),
                                 self.fmu.getReal([k.value_reference for k in lay.knowns[lay.state_count:]])])
        return np.maximum(np.abs(values), [max(k.scale, 1.0) for k in lay.knowns])

    def free(self) -> None:
        """fmi2FreeInstance (FMPy then unloads the library) and the unpacked copy removed; once."""
        if not self._freed:
            self._freed = True
            self.fmu.freeInstance()
            self._log.close()
            shutil.rmtree(self._unpacked, ignore_errors=True)

    def __enter__(self) -> PointInstance:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.free()


def hydraulic_state(run: Run, t: float, **changed: float) -> dict[str, float]:
    """What the timeseries does not hold: the spools' rates (locals), from the spool positions;
    changed: states set instead of the run's (boom__pA=381e5 sets boom.pA)."""
    spool_rates = {f"{a}.spool_rate": run.rate_of(f"hydraulics.{a}.spool", t)
                   for a in ("swing", "boom", "arm", "tele", "bucket")}
    return {**spool_rates, **{k.replace("__", "."): v for k, v in changed.items()}}


def mechanical_state(run: Run, t: float) -> dict[str, float]:
    """The joint rates (locals), from the joint angles."""
    return {f"joint_rate.{j}": run.rate_of(f"mechanics.joint.{j}", t)
            for j in ("theta1", "theta2", "theta3", "a3", "theta4")}
