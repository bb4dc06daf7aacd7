"""The system description (scenarios/system.toml, format: docs/system.md): the components, how
they are stepped, the system parameters bound to their consumers, the connections and the power
ports, all checked against the FMUs' model descriptions before anything runs."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Mapping

from fmpy import extract, platform, platform_tuple, read_model_description

from .project import ROOT
from .schema import Checker, InputError, Table, TableList, Text, TextList

SYSTEM_FILE = ROOT / "scenarios" / "system.toml"

SCHEMA = Table({
    "system": Table({
        "name": Text(),
        "description": Text(required=False, default=""),
        "coupled": TextList(min_items=1),
        "sampled": TextList(min_items=0, required=False, default=[]),
        "sample_time": Text(),
        "plan": Text(),
        "initial_pose": TextList(length=5),
    }),
    "components": TableList(Table({"name": Text(), "source": Text()}), min_items=1),
    "parameters": TableList(Table({"name": Text(), "description": Text(), "bindings": TextList(min_items=1)}),
                            min_items=1, required=False),
    "connections": TableList(Table({"start": Text(), "end": Text()}), min_items=1),
    "ports": TableList(Table({"effort": Text(), "flow": Text()}), min_items=1, required=False),
})

# A Real (FMI 2.0) is a Float64 in FMI 3.0, an Integer an Int32.
REAL_TYPES = ("Real", "Float64")
INTEGER_TYPES = ("Integer", "Int32")

# The ends a connection may have: the run's signals, and parameters propagated at initialization.
SIGNAL = ("output", "input")
PROPAGATED = ("calculatedParameter", "parameter")


@dataclass(frozen=True)
class Component:
    name: str
    source: Path  # the .fmu
    description: object  # fmpy ModelDescription

    @cached_property
    def variables(self) -> dict:
        return {v.name: v for v in self.description.modelVariables}

    def real_outputs(self) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == "output" and v.type in REAL_TYPES]

    def unpack(self, directory: Path) -> Path:
        """The FMU unpacked into directory with what running it here takes: its model description,
        its binary for this platform and its resources (not its sources, documentation and other
        platforms' binaries: a third of the time to unpack all of them)."""
        binaries = f"binaries/{platform_tuple if self.description.fmiVersion.startswith('3') else platform}/"
        needed = ("modelDescription.xml", binaries, "resources/")
        return Path(extract(str(self.source), directory, include=lambda name: name.startswith(needed)))


@dataclass(frozen=True)
class Connection:
    start_component: str
    start_variable: str
    end_component: str
    end_variable: str
    at_initialization: bool = False  # a calculated parameter into a parameter, propagated before the run


@dataclass(frozen=True)
class SystemParameter:
    """One value bound to every consumer (SSP: a parameter connector of the system, connected to
    each consumer's parameter)."""
    name: str
    description: str
    unit: str | None
    type: str  # "Real" or "Integer"
    default: float  # the consumers' common start value
    bindings: tuple[tuple[str, str], ...]  # (component, parameter)


@dataclass(frozen=True)
class Port:
    """A power port between two coupled components: the effort (force, torque) one of them gives
    the other, and the flow (velocity, speed) it gets back; each named by the input it feeds."""
    effort: Connection
    flow: Connection


@dataclass(frozen=True)
class System:
    name: str
    description: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    coupled: tuple[str, ...]  # stepped every macro step, in their Gauss-Seidel order
    sampled: tuple[str, ...]  # stepped at the sample period
    sample_time: tuple[str, str]  # (component, parameter) holding the sample period
    plan: str  # the component that plays the plan (resources/plan.csv)
    initial_pose: tuple[tuple[str, str], ...]  # parameters started at the plan's first pose (swing, boom, ...)
    parameters: tuple[SystemParameter, ...] = ()
    ports: tuple[Port, ...] = ()
    path: Path = SYSTEM_FILE

    def component(self, name: str) -> Component:
        return next(c for c in self.components if c.name == name)

    def parameter(self, name: str) -> SystemParameter | None:
        return next((p for p in self.parameters if p.name == name), None)

    def instance_of(self, model_identifier: str) -> str:
        """The name of the one component built from that model (e.g. "Mechanics")."""
        names = [c.name for c in self.components if c.description.coSimulation.modelIdentifier == model_identifier]
        if len(names) != 1:
            raise ValueError(f"{self.path}: expected one component of model {model_identifier}, found {len(names)}")
        return names[0]

    def bound(self) -> dict[tuple[str, str], str]:
        """(component, parameter) -> the system parameter bound to it."""
        return {binding: p.name for p in self.parameters for binding in p.bindings}


class _Reader:
    def __init__(self, path: Path, components: dict[str, Component]):
        self.path, self.components = path, components

    def fail(self, key: str, message: str) -> None:
        raise InputError(self.path, key, message)

    def split(self, key: str, text: str) -> tuple[str, str]:
        name, _, variable = text.partition(".")
        if name not in self.components or not variable:
            self.fail(key, f"{text!r} must be component.variable with a component of {', '.join(self.components)}")
        return name, variable

    def variable(self, key: str, text: str, causalities: tuple[str, ...]):
        component, name = self.split(key, text)
        found = self.components[component].variables.get(name)
        if found is None or found.causality not in causalities:
            self.fail(key, f"{text} is not {' or '.join(f'an {c}' if c[0] in 'aeiou' else f'a {c}' for c in causalities)}"
                           f" of {component}")
        return component, name, found


def _component_names(reader: _Reader, key: str, names: list[str]) -> tuple[str, ...]:
    for index, name in enumerate(names):
        if name not in reader.components:
            reader.fail(f"{key}[{index}]", f"{name!r} is not a component (components: {', '.join(reader.components)})")
    if len(set(names)) != len(names):
        reader.fail(key, "names a component twice")
    return tuple(names)


def _system_parameters(reader: _Reader, entries: list[dict]) -> tuple[SystemParameter, ...]:
    parameters, bound = [], {}
    for index, entry in enumerate(entries):
        where = f"parameters[{index}]"
        name = entry["name"]
        if name.partition(".")[0] in reader.components:
            reader.fail(f"{where}.name", f"{name!r} starts with a component's name: it would read as that component's own")
        if any(p.name == name for p in parameters):
            reader.fail(f"{where}.name", f"{name!r} is declared twice")
        targets = []
        for k, text in enumerate(entry["bindings"]):
            component, variable, found = reader.variable(f"{where}.bindings[{k}]", text, ("parameter",))
            if found.initial not in (None, "exact", "approx") or found.variability == "constant":
                reader.fail(f"{where}.bindings[{k}]", f"{text} cannot be set (initial {found.initial})")
            if (component, variable) in bound:
                reader.fail(f"{where}.bindings[{k}]", f"{text} is bound to {bound[(component, variable)]} already")
            bound[(component, variable)] = name
            targets.append((component, variable, found))
        first = targets[0][2]
        for component, variable, found in targets[1:]:
            if (found.type, found.unit) != (first.type, first.unit):
                reader.fail(f"{where}.bindings", f"{component}.{variable} is {found.type} in {found.unit}, "
                                                 f"{targets[0][0]}.{targets[0][1]} {first.type} in {first.unit}")
            if float(found.start) != float(first.start):
                reader.fail(f"{where}.bindings", f"the consumers' defaults differ: {targets[0][0]}.{targets[0][1]} = "
                                                 f"{first.start}, {component}.{variable} = {found.start}")
        parameters.append(SystemParameter(name, entry["description"], first.unit,
                                          "Integer" if first.type in INTEGER_TYPES else "Real", float(first.start),
                                          tuple((c, v) for c, v, _ in targets)))
    return tuple(parameters)


def _connections(reader: _Reader, entries: list[dict]) -> tuple[Connection, ...]:
    connections, fed = [], {}
    for index, entry in enumerate(entries):
        where = f"connections[{index}]"
        start_component, start_variable, start = reader.variable(f"{where}.start", entry["start"],
                                                                 (SIGNAL[0], PROPAGATED[0]))
        ends = SIGNAL[1:] if start.causality == SIGNAL[0] else PROPAGATED[1:]
        end_component, end_variable, end = reader.variable(f"{where}.end", entry["end"], ends)
        if start.unit != end.unit:
            reader.fail(where, f"units differ: {start.unit} -> {end.unit}")
        if start.type not in REAL_TYPES or end.type not in REAL_TYPES:
            reader.fail(where, f"only Real variables are connected, not {start.type} -> {end.type}")
        if (end_component, end_variable) in fed:
            reader.fail(f"{where}.end", f"{entry['end']} is fed by {fed[(end_component, end_variable)]} already")
        fed[(end_component, end_variable)] = entry["start"]
        connections.append(Connection(start_component, start_variable, end_component, end_variable,
                                      start.causality == PROPAGATED[0]))
    return tuple(connections)


def _ports(reader: _Reader, entries: list[dict], connections: tuple[Connection, ...],
           coupled: tuple[str, ...]) -> tuple[Port, ...]:
    into = {(c.end_component, c.end_variable): c for c in connections if not c.at_initialization}
    ports = []
    for index, entry in enumerate(entries):
        found = {}
        for key in ("effort", "flow"):
            target = reader.split(f"ports[{index}].{key}", entry[key])
            if target not in into:
                reader.fail(f"ports[{index}].{key}", f"{entry[key]} is not a connected input")
            found[key] = into[target]
        effort, flow = found["effort"], found["flow"]
        if (effort.start_component, effort.end_component) != (flow.end_component, flow.start_component) \
                or not {effort.start_component, effort.end_component} <= set(coupled):
            reader.fail(f"ports[{index}]", "the effort and the flow must pass between two coupled components, "
                                           "in opposite directions")
        ports.append(Port(effort, flow))
    return tuple(ports)


def fmi3_sources(system: System) -> dict[str, Path]:
    """Per component, its FMU's FMI 3.0 variant (fmi3/<name>.fmu beside it, as the build makes
    them), for load_system's sources."""
    sources = {component.name: component.source.parent / "fmi3" / component.source.name
               for component in system.components}
    for name, source in sources.items():
        if not source.is_file():
            raise InputError(system.path, "components", f"{name}: {source} is missing: build the FMUs first "
                                                        "(`make build` or `excavator build`)")
    return sources


def load_system(path: Path = SYSTEM_FILE, sources: Mapping[str, Path] | None = None) -> System:
    """The system, every name checked against the FMUs it names. sources: per component name, the
    FMU to take instead of the file's source (where a sweep worker wrote the FMUs it was sent)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise InputError(path, "", str(error)) from None
    data = Checker(path).check(SCHEMA, raw)
    components: dict[str, Component] = {}
    for index, entry in enumerate(data["components"]):
        source = Path(entry["source"]) if Path(entry["source"]).is_absolute() else ROOT / entry["source"]
        if sources is not None and entry["name"] in sources:
            source = Path(sources[entry["name"]])
        if not source.is_file():
            raise InputError(path, f"components[{index}].source",
                             f"{source} is missing: build the FMUs first (`make build` or `excavator build`)")
        if entry["name"] in components or "." in entry["name"]:
            raise InputError(path, f"components[{index}].name", f"{entry['name']!r} is taken or has a dot")
        try:
            description = read_model_description(str(source))
        except Exception as error:  # noqa: BLE001 - whatever FMPy finds wrong with the file (zip, XML, schema)
            raise InputError(path, f"components[{index}].source",
                             f"{source} is not an FMU that can be read: {type(error).__name__}: {error}") from None
        components[entry["name"]] = Component(entry["name"], source, description)
    reader = _Reader(path, components)
    spec = data["system"]
    coupled = _component_names(reader, "system.coupled", spec["coupled"])
    sampled = _component_names(reader, "system.sampled", spec["sampled"])
    unplaced = set(components) - set(coupled) - set(sampled)
    if unplaced or set(coupled) & set(sampled):
        reader.fail("system", "every component must be either coupled or sampled, once: "
                              + ", ".join(sorted(unplaced or set(coupled) & set(sampled))))
    sample_time = reader.variable("system.sample_time", spec["sample_time"], ("parameter",))[:2]
    if spec["plan"] not in sampled:
        reader.fail("system.plan", f"{spec['plan']!r} must be one of the sampled components")
    initial_pose = tuple(reader.variable(f"system.initial_pose[{i}]", text, ("parameter",))[:2]
                         for i, text in enumerate(spec["initial_pose"]))
    parameters = _system_parameters(reader, data["parameters"] or [])
    connections = _connections(reader, data["connections"])
    ports = _ports(reader, data["ports"] or [], connections, coupled)
    return System(spec["name"], spec["description"], tuple(components.values()), connections, coupled, sampled,
                  sample_time, spec["plan"], initial_pose, parameters, ports, path)
