"""The system description (scenarios/system.toml): components and connections, checked against the
FMUs' model descriptions before anything runs."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from .project import ROOT
from .schema import Checker, InputError, Table, TableList, Text

SYSTEM_FILE = ROOT / "scenarios" / "system.toml"

SCHEMA = Table({
    "system": Table({"name": Text()}),
    "components": TableList(Table({"name": Text(), "source": Text()}), min_items=1),
    "connections": TableList(Table({"start": Text(), "end": Text()}), min_items=1),
})


@dataclass(frozen=True)
class Component:
    name: str
    source: Path  # the .fmu
    description: object  # fmpy ModelDescription


@dataclass(frozen=True)
class Connection:
    start_component: str
    start_variable: str
    end_component: str
    end_variable: str


@dataclass(frozen=True)
class System:
    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]

    def component(self, name: str) -> Component:
        return next(c for c in self.components if c.name == name)


def _split(path: Path, key: str, text: str, components: dict[str, Component]) -> tuple[str, str]:
    name, _, variable = text.partition(".")
    if name not in components or not variable:
        raise InputError(path, key, f"{text!r} must be component.variable with a component of "
                         f"{', '.join(components)}")
    return name, variable


def load_system(path: Path = SYSTEM_FILE) -> System:
    """The system, with every connection from an output to an input of the same unit."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise InputError(path, "", str(error)) from None
    data = Checker(path).check(SCHEMA, raw)
    components: dict[str, Component] = {}
    for index, entry in enumerate(data["components"]):
        source = (ROOT / entry["source"]) if not Path(entry["source"]).is_absolute() else Path(entry["source"])
        if not source.is_file():
            raise InputError(path, f"components[{index}].source",
                             f"{source} is missing: build the FMUs first (`make build` or `excavator build`)")
        components[entry["name"]] = Component(entry["name"], source, read_model_description(str(source)))
    connections = []
    for index, entry in enumerate(data["connections"]):
        where = f"connections[{index}]"
        start = _split(path, f"{where}.start", entry["start"], components)
        end = _split(path, f"{where}.end", entry["end"], components)
        variables = [{v.name: v for v in components[c].description.modelVariables} for c, _ in (start, end)]
        for (component, variable), known, causality, key in ((start, variables[0], "output", "start"),
                                                             (end, variables[1], "input", "end")):
            if variable not in known or known[variable].causality != causality:
                raise InputError(path, f"{where}.{key}", f"{component}.{variable} is not an {causality} of {component}")
        if variables[0][start[1]].unit != variables[1][end[1]].unit:
            raise InputError(path, where, f"units differ: {variables[0][start[1]].unit} -> {variables[1][end[1]].unit}")
        connections.append(Connection(*start, *end))
    return System(data["system"]["name"], tuple(components.values()), tuple(connections))
