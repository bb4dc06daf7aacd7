"""The machine file (scenarios/machine.toml): read once, shared by every Python module."""
from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path
from typing import Any

from .project import MACHINE_FILE

ACTUATORS = ("swing", "boom", "arm", "tele", "bucket")
CYLINDERS = ACTUATORS[1:]
JOINTS = ("theta1", "theta2", "theta3", "a3", "theta4")


@lru_cache(maxsize=8)
def _load(path: Path) -> dict[str, Any]:
    with open(path, "rb") as handle:
        return tomllib.load(handle)


def load_machine(path: str | Path | None = None) -> dict[str, Any]:
    """The parsed machine file (the project's own unless a path is given)."""
    return _load(Path(path or MACHINE_FILE).resolve())

