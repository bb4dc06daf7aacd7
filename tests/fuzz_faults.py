"""Faults planted in the Trajectory FMU for tests/test_fmi_fuzz.py: a Python stand-in for its dll
that hangs, crashes, hands out NaN with fmi2OK, refuses without a message, lets instances share a
value, or leaves a restored state one ulp off. A module of its own, importing no more than the
fuzzer does, so that the fuzzer's fork server (cosim/fuzz_children.py) imports it for the
pickled factories (functools.partial(planted, fault)) without importing pytest.
"""
from __future__ import annotations

import math
import os
import signal
import time
from typing import Any, Callable

from cosim.fuzz_calls import FmuInfo, Library


class FaultyLibrary(Library):
    """The Trajectory's binary behind a Python stand-in for its dll that plants one fault."""

    def __init__(self, fmu: FmuInfo, fault: Callable[["FaultyLibrary", str, Callable, tuple], Any]):
        super().__init__(fmu)
        real, self.fault, self.log = self.dll, fault, []
        library = self

        class Dll:
            def __getattr__(self, name: str) -> Callable:
                function = getattr(real, name)
                return lambda *arguments: library.fault(library, name, function, arguments)

        self.dll = Dll()


def planted(fault: Callable[[FaultyLibrary, str, Callable, tuple], Any], fmu: FmuInfo) -> Library:
    """The fault planted in the Trajectory, the other FMUs as they are (with functools.partial: a
    library factory that pickles, for the fork server)."""
    return FaultyLibrary(fmu, fault) if fmu.name == "Trajectory" else Library(fmu)


def hang(library, name, function, arguments):
    if name == "fmi2DoStep" and arguments[2] == 0.1:
        while True:
            pass
    return function(*arguments)


def slow_step(library, name, function, arguments):
    """A step of 0.1 s that takes 0.2 s of CPU: over a limit of 0.05 s, under the default 1 s."""
    if name == "fmi2DoStep" and arguments[2] == 0.1:
        began = time.process_time()
        while time.process_time() - began < 0.2:
            pass
    return function(*arguments)


def crash(library, name, function, arguments):
    if name == "fmi2SetupExperiment" and arguments[3] == 1e9:
        os.kill(os.getpid(), signal.SIGSEGV)
    return function(*arguments)


def nan_with_ok(library, name, function, arguments):
    status = function(*arguments)
    if name == "fmi2DoStep" and arguments[2] == 10.0 and status == 0:
        library.log.append("stepped")
    if name == "fmi2GetReal" and library.log and status == 0 and arguments[2] > 0:
        arguments[3][0] = math.nan
    return status


def silent_refusal(library, name, function, arguments):
    return 2 if name == "fmi2Terminate" else function(*arguments)


def shared_value(library, name, function, arguments):
    """A global counter of steps leaks into every instance's first output."""
    status = function(*arguments)
    if name == "fmi2DoStep" and status == 0:
        library.log.append(arguments[0])
    if name == "fmi2GetReal" and status == 0 and arguments[2] > 0:
        arguments[3][0] += sum(1 for c in library.log if c != arguments[0])
    return status


def unrestored_state(library, name, function, arguments):
    """fmi2SetFMUstate leaves the first output one ulp off."""
    status = function(*arguments)
    if name == "fmi2SetFMUstate" and status == 0:
        library.log.append(arguments[0])
    if name == "fmi2GetReal" and status == 0 and arguments[2] > 0 and arguments[0] in library.log:
        arguments[3][0] = math.nextafter(arguments[3][0], math.inf)
    return status
