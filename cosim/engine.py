"""What a sweep's worker needs, shipped in one object, and one run of a parameter set on it.

The client builds a Bundle from a scenario file and the project's system: the scenario's and the
system file's text, each FMU's bytes with its sha256, and the plan (computed once on the client:
planning the leveling takes 0.4 s, IPOPT choosing the pitch; the pickled plan is 0.23 MB and
unpickles in milliseconds). A worker process writes and unpacks the FMUs once per bundle into a
temporary directory of its own and reuses them over its runs (Prepared); the plan component gets
one unpacked copy per sample period, each with its resources/plan.csv.

run_one never raises for a run that fails: it returns a RunRecord with status "failed" and the
error's text, as `excavator run` prints it.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import pickle
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .planning import Plan, plan_scenario
from .run import simulate, summary
from .scenario import Scenario, load_scenario
from .system import SYSTEM_FILE, Component, System, load_system

# summary() sections that are no KPIs: the run's inputs and identities (kept in the database as the
# run's parameters, and as the bundle's sha256 in the sweep's metadata)
NOT_KPIS = ("settings", "parameters", "fmu_sha256")
CACHED_BUNDLES = 2  # prepared bundles a worker process keeps


@dataclass(frozen=True)
class Bundle:
    """Everything a worker needs, without a shared file system."""
    scenario_name: str  # the scenario file's name
    scenario_text: str
    system_text: str
    fmus: dict[str, bytes]  # component name -> its FMU
    fmu_sha256: dict[str, str]  # component name -> sha256 of its FMU
    plan: Plan
    scenario_parameters: dict[str, float]  # the scenario's [parameters], which every run starts from
    digest: str  # sha256 of the texts and the FMUs: the worker cache's key


@dataclass(frozen=True)
class RunRecord:
    key: str
    parameters: dict[str, float]  # the run's own, as given (the scenario's [parameters] under them)
    kpis: dict[str, float]  # dotted names; {} when failed
    status: str  # "ok" or "failed"
    reason: str | None  # why it failed: the error as `excavator run` prints it; None when ok
    wall_time: float  # s, the whole of run_one
    worker: str  # host:pid


def make_bundle(scenario_path: str | Path, system_path: str | Path = SYSTEM_FILE) -> Bundle:
    """The bundle of a scenario file with the system (its FMUs as the system file names them)."""
    scenario_path, system_path = Path(scenario_path), Path(system_path)
    scenario = load_scenario(scenario_path)
    system = load_system(system_path)
    system_text = system_path.read_text(encoding="utf-8")
    fmus = {c.name: c.source.read_bytes() for c in system.components}
    sha = {name: hashlib.sha256(data).hexdigest() for name, data in fmus.items()}
    scenario_text = scenario_path.read_text(encoding="utf-8")
    digest = hashlib.sha256("\n".join([scenario_text, system_text, *(f"{s} {h}" for s, h in sorted(sha.items()))])
                            .encode()).hexdigest()
    return Bundle(scenario_path.name, scenario_text, system_text, fmus, sha, plan_scenario(scenario),
                  dict(scenario.parameters), digest)


def complete_parameters(bundle: Bundle, parameters: dict[str, float]) -> dict[str, float]:
    """The scenario's parameters overlaid with the run's."""
    return {**bundle.scenario_parameters, **{name: float(value) for name, value in parameters.items()}}


def run_key(bundle: Bundle, parameters: dict[str, float]) -> str:
    """sha256 of the complete parameter set (sorted, floats by repr), the scenario's and the system
    file's text and the FMUs' sha256: equal keys, equal runs."""
    complete = complete_parameters(bundle, parameters)
    lines = [f"{name}={float(value)!r}" for name, value in sorted(complete.items())]
    lines += ["--scenario--", bundle.scenario_text, "--system--", bundle.system_text, "--fmus--"]
    lines += [f"{source} {sha}" for source, sha in sorted(bundle.fmu_sha256.items())]
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


class Prepared:
    """One bundle on one worker process: its files written and its FMUs unpacked once (an
    UnpackedFMUs for cosim.master.CoSimulation), the scenario and the system loaded from them."""

    def __init__(self, bundle: Bundle):
        self.root = Path(tempfile.mkdtemp(prefix=f"cosim_sweep_{bundle.digest[:12]}_"))
        try:
            files = self.root / "files"
            files.mkdir()
            sources = {}
            for name, data in bundle.fmus.items():
                sources[name] = files / f"{name}.fmu"
                sources[name].write_bytes(data)
            (files / "system.toml").write_text(bundle.system_text, encoding="utf-8")
            (files / bundle.scenario_name).write_text(bundle.scenario_text, encoding="utf-8")
            self.scenario: Scenario = load_scenario(files / bundle.scenario_name)
            self.system: System = load_system(files / "system.toml", sources)
            self.plan = bundle.plan
            self._unpacked: dict[tuple[str, float | None], Path] = {}
        except BaseException:
            self.remove()
            raise

    def directory(self, component: Component, plan_period: float | None,
                  write_plan: Callable[[Path], None] | None) -> Path:
        key = (component.name, None if plan_period is None else round(plan_period, 12))
        if key not in self._unpacked:
            target = self.root / "unpacked" / (component.name if plan_period is None
                                                else f"{component.name}@{plan_period:.9g}")
            directory = component.unpack(target)
            if write_plan is not None:
                write_plan(directory)
            self._unpacked[key] = directory
        return self._unpacked[key]

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


_prepared: dict[str, Prepared] = {}  # this process's bundles, by digest, the newest last


def prepared(bundle: Bundle) -> Prepared:
    """This process's Prepared of the bundle, made on its first run here."""
    found = _prepared.pop(bundle.digest, None) or Prepared(bundle)
    _prepared[bundle.digest] = found
    while len(_prepared) > CACHED_BUNDLES:
        _prepared.pop(next(iter(_prepared))).remove()
    return found


@atexit.register
def _remove_prepared() -> None:
    for entry in _prepared.values():
        entry.remove()
    _prepared.clear()


def flatten_kpis(report: dict[str, Any]) -> dict[str, float]:
    """summary()'s numbers under dotted names (tip_error_mm.max_distance, relief_margin_bar.boom.pA,
    ...), the sections in NOT_KPIS and anything not a number (texts, flags, None) left out; NaN
    (a phase without samples outside the soil) kept as NaN."""
    flat: dict[str, float] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for name, item in value.items():
                walk(f"{prefix}.{name}" if prefix else str(name), item)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[prefix] = float(value)

    for name, value in report.items():
        if name not in NOT_KPIS:
            walk(name, value)
    return flat


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_one(bundle: Bundle, parameters: dict[str, float]) -> RunRecord:
    """One run of the bundle's scenario with these parameters over its own (system parameters such
    as boom.bore and instance.parameter names, as `excavator run --set`): its KPIs, or why it failed."""
    started = time.perf_counter()
    try:
        key = run_key(bundle, parameters)
        given = {name: float(value) for name, value in parameters.items()}
    except (TypeError, ValueError) as error:  # not numbers: no run, no key of the complete set
        return RunRecord(hashlib.sha256(repr(sorted(parameters.items())).encode()).hexdigest(), {}, {}, "failed",
                         f"parameters {parameters!r}: {error}", time.perf_counter() - started, worker_name())
    try:
        entry = prepared(bundle)
        complete = complete_parameters(bundle, given)
        result = simulate(entry.scenario, entry.plan, entry.system, complete, unpacked=entry)
        kpis = flatten_kpis(summary(entry.scenario, entry.plan, entry.system, result, complete))
        status, reason = "ok", None
    except Exception as error:  # noqa: BLE001 - a failing run is a result, never an exception
        kpis, status, reason = {}, "failed", failure_text(error)
    return RunRecord(key, given, kpis, status, reason, time.perf_counter() - started, worker_name())


def failure_text(error: BaseException) -> str:
    """The error as `excavator run` prints it after "excavator: error: " (the FMU, the function,
    the time and its log for a CoSimulationError; the resolver's message for a ParameterError);
    errors `excavator run` does not expect carry their type's name too."""
    if isinstance(error, (FileNotFoundError, ValueError, RuntimeError)):  # InputError, ParameterError, CoSimulationError
        return str(error)
    return f"{type(error).__name__}: {error}"


def bundle_size(bundle: Bundle) -> int:
    """Bytes of the pickled bundle (what a scheduler ships to each worker once)."""
    return len(pickle.dumps(bundle))
