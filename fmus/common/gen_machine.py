"""Generate the C defaults of the machine from the project's machine file.

Every numeric value of the TOML file becomes a macro named after its dotted key, e.g.
``dh.a2`` -> ``EXC_MACHINE_DH_A2`` and ``points.B_in_boom[1]`` -> ``EXC_MACHINE_POINTS_B_IN_BOOM_1``.
The values keep the file's units; the C code converts the ``_deg``/``_bar``/``_Lmin`` keys itself.

Standard library only: CMake runs it at build time before any package is installed.
"""
from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path
from typing import Iterator


def numeric_leaves(table: dict, prefix: str = "") -> Iterator[tuple[str, float]]:
    """Yield (dotted key, value) for every number in the table, arrays as key[i]."""
    for key, value in table.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            yield from numeric_leaves(value, name)
        elif isinstance(value, list):
            for index, item in enumerate(value):
                if isinstance(item, (int, float)) and not isinstance(item, bool):
                    yield f"{name}[{index}]", float(item)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield name, float(value)


def macro_name(dotted: str) -> str:
    return "EXC_MACHINE_" + re.sub(r"[^A-Za-z0-9]+", "_", dotted).strip("_").upper()


def header(machine_file: Path) -> str:
    machine = tomllib.loads(machine_file.read_text(encoding="utf-8"))
    leaves = list(numeric_leaves(machine))
    lines = [
        "/* Generated from scenarios/machine.toml by fmus/common/gen_machine.py: do not edit. */",
        "#ifndef EXC_MACHINE_DEFAULTS_H",
        "#define EXC_MACHINE_DEFAULTS_H",
        "",
    ]
    lines += [f"#define {macro_name(name)} ({value!r})" for name, value in leaves]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        sys.stderr.write("usage: gen_machine.py MACHINE.toml OUTPUT.h\n")
        return 2
    source, target = Path(argv[1]), Path(argv[2])
    try:
        text = header(source)
    except (OSError, tomllib.TOMLDecodeError) as error:
        sys.stderr.write(f"gen_machine.py: {source}: {error}\n")
        return 1
    # Write only on change, so that an untouched machine file rebuilds nothing.
    if not target.exists() or target.read_text(encoding="utf-8") != text:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
