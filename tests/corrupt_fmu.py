"""A misbehaving copy of one of the project's FMUs for the master's tests: its binary replaced by
tests/fmu_corrupting_shim.c, built here with the system's C compiler, which forwards every call to
the real binary (kept beside it) and from a given time on hands out a value that is not finite for
one variable, with fmi2OK."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

from fmpy import platform, read_model_description, sharedLibraryExtension

ROOT = Path(__file__).resolve().parent.parent
SHIM = Path(__file__).resolve().parent / "fmu_corrupting_shim.c"
FMI_HEADERS = ROOT / "fmus" / "common" / "fmi2"
VALUES = {"nan": "NAN", "inf": "INFINITY", "-inf": "(-INFINITY)"}


def corrupted_fmu(source: Path, variable: str, from_time: float, value: str, directory: Path) -> Path:
    """directory/<source's name>: source with its variable handed out as value ("nan", "inf" or
    "-inf") by fmi2GetReal from from_time (s) on."""
    description = read_model_description(str(source))
    reference = next(v.valueReference for v in description.modelVariables if v.name == variable)
    identifiers = {i.modelIdentifier for i in (description.coSimulation, description.modelExchange) if i}
    unpacked = directory / f"{source.stem}.unpacked"
    with zipfile.ZipFile(source) as archive:
        archive.extractall(unpacked)
    binaries = unpacked / "binaries" / platform
    for identifier in identifiers:
        binary = binaries / f"{identifier}{sharedLibraryExtension}"
        wrapped = binary.with_name(f"{identifier}_wrapped{sharedLibraryExtension}")
        binary.rename(wrapped)
        subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-shared", "-fPIC",
                        "-fvisibility=hidden", f"-I{FMI_HEADERS}", f'-DWRAPPED_BINARY="{wrapped.name}"',
                        f"-DCORRUPT_REFERENCE={reference}u", f"-DCORRUPT_FROM={float(from_time)!r}",
                        f"-DCORRUPT_VALUE={VALUES[value]}", str(SHIM), "-o", str(binary), "-ldl"],
                       check=True, capture_output=True, text=True)
    target = directory / source.name
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(unpacked.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(unpacked).as_posix())
    shutil.rmtree(unpacked)
    return target
