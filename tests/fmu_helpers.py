"""Shared by the FMU tests: where the built FMUs are, instances with their log captured (and
optionally their memory accounted), and name-based access to variables.

Only FMPy and the standard library: the FMUs are exercised as any importer would, without project code.
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "build" / "fmus"
TEST_FMU_DIR = ROOT / "build" / "test_fmus"  # FmuFrameworkTest, the framework's own test model
STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def fmu_path(name: str) -> Path:
    for directory in (FMU_DIR, TEST_FMU_DIR):
        path = directory / f"{name}.fmu"
        if path.is_file():
            return path
    pytest.fail(f"{name}.fmu is missing in {FMU_DIR} and {TEST_FMU_DIR}: build first (cmake --build build)")


@functools.lru_cache(maxsize=None)
def extracted(name: str) -> Path:
    """The FMU unzipped once per test session (removed at exit)."""
    directory = Path(tempfile.mkdtemp(prefix=f"{name}_"))
    atexit.register(shutil.rmtree, directory, True)
    with zipfile.ZipFile(fmu_path(name)) as archive:
        archive.extractall(directory)
    return directory


@functools.lru_cache(maxsize=None)
def model_description(name: str):
    return read_model_description(str(fmu_path(name)))


class Memory:
    """allocateMemory/freeMemory that count what the FMU holds (calloc and free of libc)."""

    def __init__(self) -> None:
        libc = ctypes.CDLL(None)
        self._calloc = libc.calloc
        self._calloc.restype = ctypes.c_void_p
        self._calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        self._free = libc.free
        self._free.argtypes = [ctypes.c_void_p]
        self.allocations = 0
        self.live: set[int] = set()

    def allocate(self, count: int, size: int) -> int | None:
        pointer = self._calloc(count, size)
        if pointer:
            self.allocations += 1
            self.live.add(pointer)
        return pointer

    def free(self, pointer: int | None) -> None:
        if pointer:
            self.live.discard(pointer)
            self._free(pointer)


# FMPy's objects of freed instances of the shared unpacked FMUs, by class and FMU, each with its
# library still loaded: a new Instance instantiates in one of them, as an importer making many
# instances would, instead of loading the library and binding its functions again (FMPy reads
# every function's signature: two thirds of the cost of a short test instance).
_idle: dict[tuple[type, str], list[FMU2Slave | FMU2Model]] = {}


class Instance:
    """One FMU instance (CS or ME) through FMPy's low-level classes, with the FMU's log messages
    kept in `log` as (status, category, message) and variables addressed by name."""

    def __init__(self, name: str = "Controller", kind: str = "CS", instance_name: str = "test",
                 logging_on: bool = False, memory: Memory | None = None, guid: str | None = None,
                 unzip_directory: Path | None = None):
        """unzip_directory: an unpacked copy of the FMU to use instead of the shared one (own resources)."""
        self.md = model_description(name)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[str, str, str]] = []
        cls = FMU2Slave if kind == "CS" else FMU2Model
        self._idle_key = None if unzip_directory is not None else (cls, name)
        idle = _idle.get(self._idle_key, []) if self._idle_key else []
        if idle:
            self.fmu = idle.pop()
            self.fmu.guid, self.fmu.instanceName = guid or self.md.guid, instance_name
        else:
            self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=str(unzip_directory or extracted(name)),
                           modelIdentifier=name, instanceName=instance_name)
        self.memory = memory
        self.callbacks = self._callbacks()
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.kind = kind

    def _callbacks(self) -> fmi2CallbackFunctions:
        def logger(_env, _instance, status, category, message):
            self.log.append((STATUS[status], category.decode(), message.decode()))

        callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)  # kept alive with the instance
        callbacks.logger = self._logger
        if self.memory is not None:
            self._allocate = fmi2CallbackAllocateMemoryTYPE(self.memory.allocate)
            self._free = fmi2CallbackFreeMemoryTYPE(self.memory.free)
        else:
            from fmpy.fmi2 import defaultCallbacks
            self._allocate, self._free = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
        callbacks.allocateMemory = self._allocate
        callbacks.freeMemory = self._free
        addLoggerProxy(ctypes.byref(callbacks))  # formats the message like a C importer would
        return callbacks

    def vr(self, *names: str) -> list[int]:
        return [self.variables[n].valueReference for n in names]

    def name(self, keyword: str) -> str:
        """A variable's name from a keyword argument: boom_length -> boom.length (the first
        underscore is the dot), unless the keyword is a name already (sample_time, u)."""
        if keyword in self.variables:
            return keyword
        head, _, tail = keyword.partition("_")
        return f"{head}.{tail}"

    def set(self, **values: float) -> None:
        """set(boom_length=1.2) sets boom.length."""
        self.fmu.setReal(self.vr(*map(self.name, values)), list(values.values()))

    def set_named(self, values: dict[str, float]) -> None:
        self.fmu.setReal(self.vr(*values), list(values.values()))

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal(self.vr(*names))

    def start(self, start_time: float = 0.0, stop_time: float | None = None, **values: float) -> None:
        """setupExperiment, initialization with the given values, exit initialization (ME: the
        initial event iteration and Continuous-Time Mode)."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        if values:
            self.set_named({self.name(k): v for k, v in values.items()})
        self.fmu.exitInitializationMode()
        if self.kind == "ME":
            self.event_info = self.fmu.newDiscreteStates()
            self.fmu.enterContinuousTimeMode()

    def errors(self) -> str:
        return "\n".join(m for s, _, m in self.log if s in ("ERROR", "DISCARD"))

    def free(self) -> None:
        """fmi2FreeInstance; the library stays loaded for the next Instance of the shared FMU."""
        if self._idle_key is None:
            self.fmu.freeInstance()
            return
        self.fmu.fmi2FreeInstance(self.fmu.component)
        self.fmu.component = None
        _idle.setdefault(self._idle_key, []).append(self.fmu)
        self._idle_key = None  # a second free() frees nothing more than FMPy's would


def fails(call, *args) -> int:
    """Run an FMI call expected to fail; return its status (2 discard, 3 error)."""
    with pytest.raises(FMICallException) as raised:
        call(*args)
    return raised.value.status


def moving_plan(table: Path, stop_time: float) -> None:
    """The Trajectory's default table (the machine at rest) replaced by one in which every column
    moves, a row every 10 ms up to past stop_time."""
    lines = table.read_text().splitlines()
    header, rest = lines[0], np.array([float(x) for x in lines[1].split(",")])
    times = np.arange(0.0, stop_time + 0.05, 0.01)
    columns = rest[1:] + 0.01 * np.arange(1, len(rest)) * np.sin(2 * np.pi * 3.0 * times[:, None])
    rows = [",".join(repr(float(x)) for x in (t, *row)) for t, row in zip(times, columns)]
    table.write_text("\n".join([header, *rows]) + "\n")
