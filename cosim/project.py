"""Where the project's files are: the machine file, the build tree, the shared libraries."""
from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MACHINE_FILE = ROOT / "scenarios" / "machine.toml"


def build_dir() -> Path:
    """The CMake build tree; EXCAVATOR_BUILD_DIR moves it (e.g. for an out-of-tree build)."""
    return Path(os.environ.get("EXCAVATOR_BUILD_DIR", ROOT / "build"))


def shared_library(name: str) -> Path:
    """build/lib/libexcavator_<name>.so, which the CMake build makes for the Python side."""
    path = build_dir() / "lib" / f"libexcavator_{name}.so"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: build the C code first (`make build` or `excavator build`)")
    return path
