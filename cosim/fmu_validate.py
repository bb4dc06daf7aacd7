"""Validate the built FMUs with FMPy (schema, variable names, model structure, start values,
units): the `excavator validate` command prints the table and fails when any FMU has a problem."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple, TextIO


class ValidationRow(NamedTuple):
    """One FMU and what FMPy found wrong with it (empty: valid); unpacks as (fmu, problems)."""

    fmu: Path
    problems: list[str]

    @property
    def ok(self) -> bool:
        return not self.problems


def validate_all(build_dir: Path) -> list[ValidationRow]:
    """One row per build_dir/fmus/*.fmu (sorted by name). No FMU at all is itself a problem, reported
    as a row for the missing directory, so that a forgotten build cannot pass as valid."""
    from fmpy.validation import validate_fmu

    fmu_dir = Path(build_dir) / "fmus"
    fmus = sorted(fmu_dir.glob("*.fmu"))
    if not fmus:
        return [ValidationRow(fmu_dir, [f"no FMU in {fmu_dir}: build first (`make build` or `excavator build`)"])]
    return [ValidationRow(path, list(validate_fmu(str(path)))) for path in fmus]


def print_table(rows: list[ValidationRow], out: TextIO = sys.stdout) -> None:
    """FMU name, OK or the number of problems, then each problem indented below its FMU."""
    width = max(len(row.fmu.name) for row in rows) if rows else 3
    print(f"{'FMU':<{width}}  result", file=out)
    for row in rows:
        verdict = "ok" if row.ok else f"{len(row.problems)} problem{'s' if len(row.problems) != 1 else ''}"
        print(f"{row.fmu.name:<{width}}  {verdict}", file=out)
        for problem in row.problems:
            print(f"{'':<{width}}    - {problem}", file=out)
