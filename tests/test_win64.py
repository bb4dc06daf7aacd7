"""The win64 binaries inside every FMU, FMI 2.0 and FMI 3.0 (cross-built with mingw-w64:
fmus/win64): Windows' ABI and C library, checked under wine. The DLL needs system DLLs only and exports the FMI functions alone,
the same as the linux64 binary; and one fixed script of FMI calls (instantiate, every parameter,
initialization, 300 steps with moving inputs, an FMU state saved, serialized, deserialized and
restored) gives the same outputs on both, read by one test host built for each platform
(tests/fmu_sequence_host.c), and the FMI 3.0 FMU's binaries the FMI 2.0 outputs (the same model
code under the FMI 3.0 layer: to the bit on one platform). Agreement within 1e-9 relative: the two C libraries may round
transcendental functions differently in the last bit, and 300 steps may grow that a little."""
from __future__ import annotations

import fcntl
import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.project import build_dir
from fmu_helpers import moving_plan

FMUS = ("Controller", "Trajectory", "Hydraulics", "Mechanics")
SYSTEM_DLLS = {"KERNEL32.dll", "msvcrt.dll"}
# per FMI version: the FMU's folder in build/fmus, its binaries' platform folders (linux, windows)
VERSIONS = {2: ("", "linux64", "win64"), 3: ("fmi3", "x86_64-linux", "x86_64-windows")}
STEP = 1e-3  # s
STEPS = 300
SAVED_AT, SERIALIZED_AT, RESTORED_AFTER = 100, 150, 200  # steps
ORDER = list(range(RESTORED_AFTER + 1)) + list(range(SAVED_AT, STEPS))  # the steps run, in turn
# input amplitudes by unit (pressures rise from their start only)
AMPLITUDE = {"m": 0.02, "m/s": 0.05, "m/s2": 0.5, "m/s3": 5.0, "rad": 0.05, "rad/s": 0.05, "rad/s2": 0.5,
             "rad/s3": 5.0, "Pa": 5e5, "N": 5e4, "N.m": 5e4}
WINE = shutil.which("wine64") or "/usr/lib/wine/wine64"
OBJDUMP = "x86_64-w64-mingw32-objdump"


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory) -> dict[tuple[str, int], Path]:
    """Each FMU of each FMI version, unpacked; the Trajectories play a moving plan."""
    directories = {}
    for name in FMUS:
        for version, (folder, _, windows) in VERSIONS.items():
            fmu = build_dir() / "fmus" / folder / f"{name}.fmu"
            directory = tmp_path_factory.mktemp(f"{name}{version}")
            with zipfile.ZipFile(fmu) as archive:
                archive.extractall(directory)
            if name == "Trajectory":
                moving_plan(directory / "resources" / "plan.csv", STEPS * STEP)
            dll = directory / "binaries" / windows / f"{name}.dll"
            assert dll.is_file(), f"{fmu} has no binaries/{windows}/{name}.dll: install gcc-mingw-w64-x86-64 (make does)"
            directories[name, version] = directory
    return directories


@pytest.fixture(scope="module")
def wine_environment() -> dict[str, str]:
    """wine with its own prefix in the build tree, made once (a few seconds) by whichever test
    process comes first."""
    assert Path(WINE).is_file() or shutil.which(WINE), "wine64 is missing: install wine64 (make does)"
    prefix = build_dir() / "wine-prefix"
    environment = dict(os.environ, WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    wineserver = shutil.which("wineserver") or str(Path(WINE).with_name("wineserver"))
    with open(build_dir() / "wine-prefix.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (prefix / "system.reg").is_file():
            subprocess.run([WINE, "wineboot", "--init"], env=environment, capture_output=True, timeout=300)
            subprocess.run([wineserver, "--wait"], env=environment, capture_output=True, timeout=300)
    return environment


def windows_path(path: Path) -> str:
    """The path as a Windows program under wine sees it (wine's drive Z: is /)."""
    return "Z:" + str(path).replace("/", "\\")


def inputs_at(variables, t: float) -> list[tuple[int, float]]:
    """Each input moving around its start, at its own frequency: commands within their range."""
    values = []
    for i, variable in enumerate(variables):
        start = float(variable.start or 0.0)
        phase = 2.0 * math.pi * (0.5 + 0.37 * i) * t
        if variable.min is not None and variable.max is not None:
            lo, hi = float(variable.min), float(variable.max)
            value = 0.5 * (lo + hi) + 0.4 * (hi - lo) * math.sin(phase)
        elif variable.unit == "Pa":
            value = start + AMPLITUDE["Pa"] * (1.0 - math.cos(phase))
        else:
            value = start + AMPLITUDE.get(variable.unit, 0.05 * max(1.0, abs(start))) * math.sin(phase)
        values.append((variable.valueReference, value))
    return values


def script(directory: Path, windows: bool) -> str:
    """The calls: every Real parameter at its start value, initialization, 300 steps with inputs and
    all Real outputs read after each; at step 100 the state is saved, at 150 serialized and read
    back, after 200 restored, and steps 100-299 run again. An FMI 3.0 FMU gets its resource folder
    as a path, an FMI 2.0 one as a file: URI."""
    description = read_model_description(str(directory / "modelDescription.xml"))
    variables = description.modelVariables
    resources = directory / "resources"
    if description.fmiVersion.startswith("3"):
        where = windows_path(resources) + "\\" if windows else f"{resources}/"
        lines = [f"instantiate3 {description.coSimulation.modelIdentifier} {description.guid} {where}"]
    else:
        uri = ("file:///" + windows_path(resources).replace("\\", "/")) if windows else resources.as_uri()
        lines = [f"instantiate {description.coSimulation.modelIdentifier} {description.guid} {uri}"]
    real = ("Real", "Float64")
    lines += [f"set {v.valueReference} {float(v.start)!r}" for v in variables
              if v.causality == "parameter" and v.type in real and v.start is not None]
    inputs = [v for v in variables if v.causality == "input" and v.type in real]
    outputs = " ".join(str(v.valueReference) for v in variables if v.causality == "output" and v.type in real)
    lines.append(f"init 0 {STEPS * STEP!r}")
    for position, k in enumerate(ORDER):
        t = k * STEP
        if k == SAVED_AT and position == k:
            lines.append("save")
        if k == SERIALIZED_AT and position == k:
            lines.append("serialize")
        lines += [f"set {reference} {value!r}" for reference, value in inputs_at(inputs, t)]
        lines += [f"step {t!r} {STEP!r}", f"get {outputs}"]
        if k == RESTORED_AFTER and position == k:
            lines.append("restore")
    return "\n".join(lines) + "\n"


def run_host(command: list[str], script_file: Path, environment=None) -> list[str]:
    """The host's output lines. Into files, not pipes: the wineserver a wine program starts keeps
    the program's pipes open for as long as it lingers after it (seconds)."""
    output, errors = script_file.with_suffix(".out"), script_file.with_suffix(".err")
    with open(output, "w") as out, open(errors, "w") as err:
        code = subprocess.run(command + [str(script_file)], stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                              timeout=300, env=environment).returncode
    lines = output.read_text()
    assert code == 0, f"{command[0]} failed ({code}):\n{lines[-2000:]}\n{errors.read_text()[-2000:]}"
    return lines.splitlines()


def numbers(lines: list[str]) -> np.ndarray:
    rows = [[float(x) for x in line.split()] for line in lines if not line.startswith("status")]
    return np.array(rows)


def exported(dll: Path) -> tuple[set[str], set[str]]:
    """The DLL's imported DLLs and exported names (objdump -p)."""
    dump = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    imports = {line.split("DLL Name:")[1].strip() for line in dump.splitlines() if "DLL Name:" in line}
    table = dump.split("[Ordinal/Name Pointer] Table")[1].split("\n\n")[0]
    exports = {line.split()[-1] for line in table.splitlines() if line.strip().startswith("[")}
    return imports, exports


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", FMUS)
def test_the_dll_needs_system_dlls_only_and_exports_what_the_so_does(unpacked, name, version):
    _, linux, windows = VERSIONS[version]
    directory = unpacked[name, version]
    imports, exports = exported(directory / "binaries" / windows / f"{name}.dll")
    assert imports <= SYSTEM_DLLS, imports
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(directory / "binaries" / linux / f"{name}.so")],
                             capture_output=True, text=True, check=True).stdout
    linux_exports = {line.split()[-1] for line in symbols.splitlines() if line.split()[1] in "TtWiD"}
    prefix = f"fmi{version}"
    assert all(e.startswith(prefix) for e in exports), sorted(e for e in exports if not e.startswith(prefix))
    assert exports == {s for s in linux_exports if s.startswith(prefix)} == linux_exports
    assert len(exports) == (44 if version == 2 else 75)


def run_both(directory: Path, name: str, version: int, wine_environment, tmp_path: Path) -> tuple[list, list]:
    """The script's output from the linux binary and, under wine, from the windows one."""
    _, linux, windows = VERSIONS[version]
    native_script, windows_script = tmp_path / f"{linux}.txt", tmp_path / f"{windows}.txt"
    native_script.write_text(script(directory, windows=False))
    windows_script.write_text(script(directory, windows=True))
    native = run_host([str(build_dir() / "bin" / "fmu_sequence_host"),
                       str(directory / "binaries" / linux / f"{name}.so")], native_script)
    on_wine = run_host([WINE, str(build_dir() / "win64" / "bin" / "fmu_sequence_host.exe"),
                        windows_path(directory / "binaries" / windows / f"{name}.dll")],
                       windows_script, wine_environment)
    return native, on_wine


@pytest.mark.parametrize("name", FMUS)
def test_win64_under_wine_gives_the_linux64_outputs_and_fmi3_those_of_fmi2(unpacked, wine_environment, name,
                                                                           tmp_path):
    outputs = {version: run_both(unpacked[name, version], name, version, wine_environment, tmp_path)
               for version in VERSIONS}
    for native, windows in outputs.values():
        assert [line for line in windows if line.startswith("status")] == \
            [line for line in native if line.startswith("status")]
        linux_values, windows_values = numbers(native), numbers(windows)
        assert linux_values.shape == windows_values.shape and len(linux_values) == len(ORDER)
        scale = np.maximum(np.abs(linux_values).max(axis=0), 1e-300)
        assert np.abs(windows_values - linux_values).max(axis=0) / scale == pytest.approx(0.0, abs=1e-9)
        # the restored state repeats the first pass, on both platforms, to the bit
        first = slice(SAVED_AT, RESTORED_AFTER + 1)
        again = slice(RESTORED_AFTER + 1, 2 * RESTORED_AFTER + 2 - SAVED_AT)
        for values in (linux_values, windows_values):
            np.testing.assert_array_equal(values[again], values[first])
        assert np.ptp(linux_values, axis=0).max() > 0  # the outputs move: the comparison compares something
    # one model, two FMI versions: the same numbers on each platform
    assert outputs[3][0] == outputs[2][0] and outputs[3][1] == outputs[2][1]
