"""Sweep files (scenarios/sweeps/*.toml, format: docs/sweeps.md): a scenario, the FMU or system
parameters to vary with their ranges, the design of experiments, the KPIs kept, the constraints
and the ranking. Everything is checked on load, against the FMUs' model descriptions too (names,
types, declared min/max of every binding), before anything runs."""
from __future__ import annotations

import difflib
import fnmatch
import math
import os
import re
import shlex
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .designs import KINDS, Axis, SobolLayout, grid, latin_hypercube, one_at_a_time, sobol
from .engine import flatten_kpis
from .machine import ACTUATORS
from .master import ParameterError, parameter_bindings
from .project import ROOT
from .scenario import SAFE_NAME, load_scenario
from .schema import Checker, InputError, Number, NumberList, Table, TableList, Text, TextList
from .system import System, load_system

SCALES = ("linear", "log")
# summary.json's numeric figures (cosim.run.summary) as dotted names; phase_tip_error_mm has one
# table per phase of the scenario, named here {phase}
TIP_ERRORS = ("max_x", "mean_x", "max_z", "mean_z", "rms", "max_distance")
PORTS = tuple(f"{a}.{side}" for a in ACTUATORS for side in ("pA", "pB"))
KNOWN_KPIS = (tuple(f"tip_error_mm.{e}" for e in TIP_ERRORS)
              + tuple(f"phase_tip_error_mm.{{phase}}.{e}" for e in TIP_ERRORS)
              + tuple(f"peak_pressure_bar.{p}" for p in PORTS + ("pump",))
              + tuple(f"relief_margin_bar.{p}" for p in ("swing.cross_relief",) + PORTS[2:] + ("pump",))
              + ("pump_energy_kJ", "payload_max_kg", "interface_energy_mismatch_J", "wall_time_s", "real_time_factor"))
KPI_UNIT = re.compile(r"_(mm|bar|kJ|kg|J|s)$")

PARAMETER = Table({
    "name": Text(),
    "low": Number("the parameter's unit", required=False),
    "high": Number("the parameter's unit", required=False),
    "scale": Text(choices=SCALES, required=False, default="linear"),
    "values": NumberList(min_items=1, required=False),
    "count": Number("1", lo=2, hi=10_000, integer=True, required=False),
})

CONSTRAINT = Table({
    "kpi": Text(),
    "at_least": Number("the KPI's unit", required=False),
    "at_most": Number("the KPI's unit", required=False),
})

SCHEMA = Table({
    "sweep": Table({
        "name": Text(),
        "scenario": Text(),
        "description": Text(required=False, default=""),
        # another scenario whose [parameters] every run takes first (the scenario's own override them)
        "parameters_from": Text(required=False),
    }),
    "design": Table({
        "kind": Text(choices=KINDS),
        "samples": Number("runs", lo=1, hi=1_000_000, integer=True, required=False),
        "seed": Number("1", lo=0, integer=True, required=False, default=0),
    }),
    "parameters": TableList(PARAMETER, min_items=1),
    "kpis": Table({
        "keep": TextList(min_items=1),
        "rank_by": Text(),
    }),
    "constraints": TableList(CONSTRAINT, min_items=1, required=False),
})


@dataclass(frozen=True)
class Parameter:
    name: str
    low: float
    high: float
    log: bool
    integer: bool
    unit: str | None  # the FMU's unit (None: dimensionless or unknown)
    values: tuple[float, ...] | None
    count: int | None
    nominal: float | None  # the scenario's value or the FMU default (None when the FMUs are not read)

    def axis(self) -> Axis:
        return Axis(self.name, self.low, self.high, self.log, self.integer, self.values, self.count, self.nominal)


@dataclass(frozen=True)
class Constraint:
    kpi: str  # a pattern of dotted KPI names; every match must hold
    at_least: float | None
    at_most: float | None

    def holds(self, kpis: dict[str, float]) -> bool:
        """Every matching KPI within its limits; no match, or a NaN, does not hold."""
        values = [v for k, v in kpis.items() if fnmatch.fnmatchcase(k, self.kpi)]
        return bool(values) and all(
            math.isfinite(v) and (self.at_least is None or v >= self.at_least)
            and (self.at_most is None or v <= self.at_most) for v in values)

    def __str__(self) -> str:
        limits = [f">= {self.at_least:g}" if self.at_least is not None else "",
                  f"<= {self.at_most:g}" if self.at_most is not None else ""]
        return f"{self.kpi} {' and '.join(t for t in limits if t)}"


@dataclass(frozen=True)
class Sweep:
    name: str
    path: Path
    text: str
    description: str
    scenario_path: Path
    kind: str
    samples: int | None
    seed: int
    parameters: tuple[Parameter, ...]
    keep: tuple[str, ...]
    rank_by: str
    constraints: tuple[Constraint, ...]
    base_parameters: dict[str, float] = field(default_factory=dict)  # every run's, before its point

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def matrix(self) -> np.ndarray:
        """The design, (runs, parameters), rows in design-index order."""
        axes = tuple(p.axis() for p in self.parameters)
        if self.kind == "grid":
            return grid(axes)
        if self.kind == "latin-hypercube":
            return latin_hypercube(axes, self.samples, self.seed)
        if self.kind == "sobol":
            return sobol(axes, self.samples, self.seed)[0]
        if any(a.nominal is None for a in axes):
            raise ValueError(f"{self.path}: a one-at-a-time design needs the nominal values, read from the FMUs")
        return one_at_a_time(axes)[0]

    def points(self) -> list[dict[str, float]]:
        """Each run's varied parameters, by design index (ints for Integer parameters)."""
        rows = self.matrix()
        return [{p.name: (int(v) if p.integer else float(v)) for p, v in zip(self.parameters, row)} for row in rows]

    @property
    def runs(self) -> int:
        """How many runs the design has (known without the FMUs)."""
        levels = [len(p.axis().levels()) for p in self.parameters]
        if self.kind == "grid":
            return int(np.prod(levels))
        if self.kind == "one-at-a-time":
            return 1 + sum(levels)
        if self.kind == "sobol":
            return self.samples * (len(self.parameters) + 2)
        return self.samples

    def run_parameters(self, point: dict[str, float]) -> dict[str, float]:
        """Everything a run sets: the base parameters (parameters_from, then the scenario's), then the point."""
        return {**self.base_parameters, **point}

    def sobol_layout(self) -> SobolLayout | None:
        return SobolLayout(self.samples, len(self.parameters)) if self.kind == "sobol" else None

    def one_at_a_time_blocks(self) -> tuple[slice, ...] | None:
        """For one-at-a-time: the design indices of each parameter's block (index 0 is the nominal)."""
        if self.kind != "one-at-a-time":
            return None
        blocks, start = [], 1
        for p in self.parameters:
            size = len(p.axis().levels())
            blocks.append(slice(start, start + size))
            start += size
        return tuple(blocks)

    def command(self, point: dict[str, float]) -> str:
        """The `excavator run` that reproduces the run of this point (its varied parameters, or all a
        run set), from the project's root."""
        point = {name: point[name] for name in self.names}
        inherited = {k: v for k, v in self.base_parameters.items() if k not in point}
        scenario_own = load_scenario(self.scenario_path).parameters if self.scenario_path.is_file() else {}
        extra = {k: v for k, v in inherited.items() if scenario_own.get(k) != v}
        sets = " ".join(f"--set {shlex.quote(f'{k}={_number(v)}')}" for k, v in {**extra, **point}.items())
        scenario = self.scenario_path.resolve()
        shown = scenario.relative_to(ROOT) if scenario.is_relative_to(ROOT) else scenario
        return f"excavator run {shlex.quote(str(shown))} {sets}".rstrip()

    def kpis(self, summary: dict[str, Any]) -> dict[str, float]:
        """summary.json's numeric figures as dotted names, those the sweep keeps."""
        flat = flatten_kpis(summary)
        return {k: v for k, v in flat.items() if any(fnmatch.fnmatchcase(k, p) for p in self.keep)}


def kpi_unit(name: str) -> str:
    """The unit a KPI's name carries (tip_error_mm.max_x: mm), '1' when none."""
    for part in name.split("."):
        found = KPI_UNIT.search(part)
        if found:
            return found.group(1)
    return "1"


def load_sweep(path: str | Path, system: System | None = None) -> Sweep:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "", "no such file") from None
    return loads_sweep(text, path, system)


def loads_sweep(text: str, path: str | Path, system: System | None = None, check_fmus: bool = True) -> Sweep:
    """A sweep from its text; path names it in errors and anchors sweep.scenario. With
    check_fmus=False (the report, on a database whose FMUs may be gone) the parameters are not
    checked against the FMUs and carry no unit, type or nominal from them."""
    path = Path(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(path, "", f"not valid TOML: {error}") from None
    data = Checker(path).check(SCHEMA, raw)
    head, design = data["sweep"], data["design"]
    if not SAFE_NAME.fullmatch(head["name"]):
        raise InputError(path, "sweep.name", f"{head['name']!r} must be letters, digits, '_', '-' or '.' (it names "
                         "the output directory)")
    scenario_path = _relative(path, head["scenario"])
    base = _base_parameters(path, scenario_path, head["parameters_from"], check_fmus)
    if check_fmus and system is None:
        system = load_system()
    _check_design(path, design, len(data["parameters"]))
    parameters = tuple(_parameter(path, i, entry, design["kind"], system, base)
                       for i, entry in enumerate(data["parameters"]))
    names = [p.name for p in parameters]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise InputError(path, f"parameters[{i}].name", f"{name!r} is varied twice")
    keep, rank_by = tuple(data["kpis"]["keep"]), data["kpis"]["rank_by"]
    for i, pattern in enumerate(keep):
        _check_kpi(path, f"kpis.keep[{i}]", pattern)
    _check_kpi(path, "kpis.rank_by", rank_by)
    if "*" in rank_by or not any(fnmatch.fnmatchcase(rank_by, p) for p in keep):
        raise InputError(path, "kpis.rank_by", f"{rank_by!r} must be one KPI (no '*') among kpis.keep")
    constraints = []
    for i, entry in enumerate(data["constraints"] or []):
        _check_kpi(path, f"constraints[{i}].kpi", entry["kpi"])
        outside = [k for k in _known(entry["kpi"]) if fnmatch.fnmatchcase(k, entry["kpi"])
                   and not any(fnmatch.fnmatchcase(k, p) for p in keep)]
        if outside:
            raise InputError(path, f"constraints[{i}].kpi", f"{outside[0]} is not kept: add it to kpis.keep (the "
                             "sweep stores the kept KPIs only)")
        if entry["at_least"] is None and entry["at_most"] is None:
            raise InputError(path, f"constraints[{i}]", "give at_least, at_most or both")
        if entry["at_least"] is not None and entry["at_most"] is not None and entry["at_least"] > entry["at_most"]:
            raise InputError(path, f"constraints[{i}]", f"at_least = {entry['at_least']} is above at_most = "
                             f"{entry['at_most']}")
        constraints.append(Constraint(entry["kpi"], entry["at_least"], entry["at_most"]))
    return Sweep(head["name"], path, text, head["description"], scenario_path, design["kind"], design["samples"],
                 design["seed"], parameters, keep, rank_by, tuple(constraints), base)


def _relative(path: Path, text: str) -> Path:
    target = Path(text)
    return target if target.is_absolute() else Path(os.path.normpath(path.parent / target))


def _base_parameters(path: Path, scenario_path: Path, parameters_from: str | None, check: bool) -> dict[str, float]:
    """The parameters of parameters_from, then the scenario's; a missing file is an error when
    checking, else (the report of an old sweep) left out."""
    base: dict[str, float] = {}
    for key, target in (("sweep.parameters_from", parameters_from), ("sweep.scenario", scenario_path)):
        if target is None:
            continue
        target = _relative(path, target) if isinstance(target, str) else target
        if not target.is_file():
            if check:
                raise InputError(path, key, f"{target} is not a file")
            continue
        base.update(load_scenario(target).parameters)
    return base


def _parameter(path: Path, index: int, entry: dict, kind: str, system: System | None,
               base: dict[str, float]) -> Parameter:
    where = f"parameters[{index}]"
    name, log = entry["name"], entry["scale"] == "log"
    values = tuple(entry["values"]) if entry["values"] is not None else None
    if values is not None:
        if kind not in ("grid", "one-at-a-time"):
            raise InputError(path, f"{where}.values", f"values are for grid and one-at-a-time designs, not {kind}")
        if entry["low"] is not None or entry["high"] is not None or entry["count"] is not None:
            raise InputError(path, f"{where}.values", "give values or low/high, not both")
        low, high = min(values), max(values)
    else:
        for key in ("low", "high"):
            if entry[key] is None:
                raise InputError(path, f"{where}.{key}", "missing (or give values, for a grid or one-at-a-time)")
        low, high = entry["low"], entry["high"]
        if low >= high:
            raise InputError(path, f"{where}.high", f"{high} is not above low = {low}")
        if kind in ("grid", "one-at-a-time") and entry["count"] is None:
            raise InputError(path, f"{where}.count", f"missing (a {kind} design takes count values from low to high)")
    if entry["count"] is not None and kind not in ("grid", "one-at-a-time"):
        raise InputError(path, f"{where}.count", f"count is for grid and one-at-a-time designs, not {kind}")
    if log and low <= 0.0:
        raise InputError(path, f"{where}.low", f"{low} must be above 0 for scale = 'log'")
    integer, unit, nominal = False, None, None
    if system is not None:
        integer, unit, nominal, lo, hi = _declared(path, f"{where}.name", name, system, base)
        if integer and not all(float(v).is_integer() for v in (values or (low, high))):
            raise InputError(path, f"{where}", f"{name} is an Integer: its bounds and values must be whole numbers")
        for key, value in (("low", low), ("high", high)):
            if not lo <= value <= hi:
                key = f"{where}.{key}" if values is None else f"{where}.values"
                shown = f"{value:g} {unit}" if unit else f"{value:g}"
                raise InputError(path, key, f"{shown} is outside {name}'s declared range [{lo:g}, {hi:g}]")
    return Parameter(name, float(low), float(high), log, integer, unit, values, entry["count"], nominal)


def _declared(path: Path, key: str, name: str, system: System, base: dict[str, float]
              ) -> tuple[bool, str | None, float, float, float]:
    """Integer or not, the unit, the nominal value and the declared range [min, max] (for a system
    parameter, the intersection of its bindings'); an unknown name fails with its near matches."""
    try:
        bindings = parameter_bindings(system, name)
    except ParameterError as error:
        text = str(error)
        if "did you mean" not in text:
            near = difflib.get_close_matches(name, _settable(system), n=3, cutoff=0.6)
            text += f"; did you mean {', '.join(near)}?" if near else ""
        raise InputError(path, key, text) from None
    variables = [system.component(c).variables[v] for c, v in bindings]
    lo = max((float(v.min) for v in variables if v.min is not None), default=-math.inf)
    hi = min((float(v.max) for v in variables if v.max is not None), default=math.inf)
    first = variables[0]
    nominal = float(base.get(name, first.start if first.start is not None else math.nan))
    return first.type == "Integer", first.unit, nominal, lo, hi


def _settable(system: System) -> list[str]:
    names = [p.name for p in system.parameters]
    return names + [f"{c.name}.{n}" for c in system.components for n, v in c.variables.items()
                    if v.causality == "parameter"]


def _check_design(path: Path, design: dict, count: int) -> None:
    kind, samples = design["kind"], design["samples"]
    if kind in ("latin-hypercube", "sobol") and samples is None:
        raise InputError(path, "design.samples", f"missing (a {kind} design needs the number of samples)")
    if kind in ("grid", "one-at-a-time") and samples is not None:
        raise InputError(path, "design.samples", f"a {kind} design takes no samples: its parameters' count or values "
                         "give its runs")
    if kind == "sobol" and (samples < 2 or samples & (samples - 1)):
        near = 1 << max(1, round(math.log2(samples)))
        raise InputError(path, "design.samples", f"{samples} is not a power of 2 (the Sobol' base n; e.g. {near}, "
                         f"which gives {near * (count + 2)} runs)")


def _known(pattern: str) -> tuple[str, ...]:
    """The KPI names a pattern may match, {phase} taken as the pattern's phase."""
    head, _, rest = pattern.partition(".")
    if head == "phase_tip_error_mm" and "." in rest:
        return tuple(k.replace("{phase}", rest.rsplit(".", 1)[0]) for k in KNOWN_KPIS)
    return KNOWN_KPIS


def _check_kpi(path: Path, key: str, pattern: str) -> None:
    """The pattern matches some figure of summary.json (a phase's name matches {phase})."""
    if not any(fnmatch.fnmatchcase(k, pattern) for k in _known(pattern)):
        near = difflib.get_close_matches(pattern, KNOWN_KPIS, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(near)}?" if near else " (docs/sweeps.md lists them)"
        raise InputError(path, key, f"{pattern!r} is no figure of summary.json{hint}")


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(float(value))
