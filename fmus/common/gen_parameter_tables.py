"""Write each FMU's table of parameters (name, unit, declared min and max, default, description)
into its README, from the built FMU's modelDescription.xml, between the marker lines

    <!-- parameters: generated from build/fmus/<FMU>.fmu by fmus/common/gen_parameter_tables.py -->
    <!-- end of parameters -->

so that the ranges an importer sees are the ones the README lists (tests/test_parameter_tables.py
checks that they agree).

    python fmus/common/gen_parameter_tables.py [FMU ...]     # default: every FMU of README_OF

Standard library only, like gen_machine.py: it reads the FMUs as any importer would.
"""
from __future__ import annotations

import sys
import xml.etree.ElementTree as ElementTree
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = ROOT / "build" / "fmus"
README_OF = {name: ROOT / "fmus" / name.lower() / "README.md"
             for name in ("Controller", "Hydraulics", "Mechanics", "Trajectory")}
END = "<!-- end of parameters -->"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


def begin(name: str) -> str:
    return f"<!-- parameters: generated from build/fmus/{name}.fmu by fmus/common/gen_parameter_tables.py -->"


def number(text: str | None) -> str:
    """The XML's number to 6 significant digits, as 5e4 or 7.33333e-3 outside [0.001, 10000) ('-':
    none; a Boolean's start as the XML has it)."""
    if text is None:
        return "-"
    try:
        value = float(text)
    except ValueError:
        return text
    if value == 0.0 or 1e-3 <= abs(value) < 1e4:
        return f"{value:.6g}"
    mantissa, _, exponent = f"{value:.5e}".partition("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def cell(text: str) -> str:
    return text.replace("|", "\\|")


def table(fmu: Path) -> str:
    """The Markdown table of the FMU's parameters in value-reference order."""
    with zipfile.ZipFile(fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    rows = []
    for variable in root.iter("ScalarVariable"):
        if variable.get("causality") != "parameter":
            continue
        typed = next(child for child in variable if child.tag in TYPES)
        rows.append((int(variable.get("valueReference")), "| " + " | ".join([
            f"`{variable.get('name')}`", cell(typed.get("unit") or ""), number(typed.get("min")),
            number(typed.get("max")), number(typed.get("start")), cell(variable.get("description") or ""),
        ]) + " |"))
    if not rows:
        return "This FMU has no parameters."
    return "\n".join(["| name | unit | min | max | default | description |", "|---|---|---|---|---|---|"]
                     + [row for _, row in sorted(rows)])


def between_markers(text: str, name: str, readme: Path) -> tuple[int, int]:
    """Where the generated part of the README lies: after the begin marker's line, up to the end marker."""
    start, stop = text.find(begin(name)), text.find(END)
    if start < 0 or stop < start:
        raise SystemExit(f"{readme}: no '{begin(name)}' ... '{END}' lines to write the table between")
    return text.index("\n", start) + 1, stop


def generated(readme: Path, name: str) -> str:
    """The README's generated part as it stands."""
    text = readme.read_text(encoding="utf-8")
    start, stop = between_markers(text, name, readme)
    return text[start:stop]


def write(name: str) -> None:
    readme = README_OF[name]
    text = readme.read_text(encoding="utf-8")
    start, stop = between_markers(text, name, readme)
    readme.write_text(text[:start] + table(FMU_DIR / f"{name}.fmu") + "\n" + text[stop:], encoding="utf-8")


def main(names: list[str]) -> None:
    unknown = [n for n in names if n not in README_OF]
    if unknown:
        raise SystemExit(f"no README for {', '.join(unknown)}: one of {', '.join(README_OF)}")
    for name in names or list(README_OF):
        write(name)


if __name__ == "__main__":
    main(sys.argv[1:])
