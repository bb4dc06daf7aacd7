"""The project's own FMI fuzz test (issue 16): seeded random and directed FMI 2.0 call sequences on
every FMU (cosim/fmi_fuzz.py), at least 10^4 calls each, in child processes; a failure is reported
shrunk, as the operations that replay it. And the fuzzer itself: a seed gives the same sequence,
and faults planted in a ctypes-level fake of an FMU (a hang, a crash, a NaN with OK, a refusal
without a message, instances sharing a value, a state that does not restore) are each caught and
shrunk to the few calls that cause them.

Longer runs: studies/fuzz_fmus.py --seed S --calls N [--fmu NAME].
"""
from __future__ import annotations

import functools
import math
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import pytest

import cosim.fuzz_calls
from cosim.fmi_fuzz import campaign, fuzz, replay, unpack
from cosim.fuzz_calls import FmuInfo, Library
from cosim.fuzz_children import Forker

from fmu_helpers import ROOT

FMUS = ["Controller", "Hydraulics", "Mechanics", "Trajectory"]
CALLS = 10_000
SEED = "make-test"


@pytest.fixture(scope="module")
def fmus():
    with tempfile.TemporaryDirectory(prefix="test_fmi_fuzz_") as directory:
        yield unpack(FMUS, ROOT / "build", Path(directory))


@pytest.fixture(scope="module")
def forker():
    """The children forked from a small server of their own, not from this (large) pytest process."""
    with Forker() as server:
        yield server


@pytest.mark.parametrize("name", FMUS)
def test_fuzzed_fmu_neither_crashes_hangs_nor_hands_out_non_finite_values(fmus, forker, name):
    other = FMUS[(FMUS.index(name) + 1) % len(FMUS)]
    report = campaign(fmus, name, SEED, CALLS, other, replays=60, stop_after=1, forker=forker)  # a hang costs 1 s a replay
    assert not report.failures, "\n".join(f.describe() for f in report.failures)
    assert sum(report.counts.values()) >= CALLS
    assert len(report.counts) >= 40  # (almost) every FMI 2.0 function was called
    assert report.refusals  # and out-of-order calls were refused, each with its message


def test_a_seed_gives_the_same_sequence_and_another_seed_another(fmus, forker):
    first, again = (fuzz(fmus, "Trajectory", "same", 1500, "Controller", forker=forker) for _ in range(2))
    other = fuzz(fmus, "Trajectory", "different", 1500, "Controller", forker=forker)
    assert len(first.ops) > 1000
    assert first.ops == again.ops and first.counts == again.counts and first.refusals == again.refusals
    assert other.ops != first.ops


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


@pytest.mark.parametrize("fault, kind, function, most", [
    (hang, "hang", "fmi2DoStep", 5),
    (crash, "crash", "fmi2SetupExperiment", 2),
    (nan_with_ok, "non-finite with OK", "fmi2GetReal", 15),
    (silent_refusal, "unlogged refusal", "fmi2Terminate", 4),
    (shared_value, "values changed", "fingerprint", 15),
    (unrestored_state, "values changed", "fingerprint", 8),
])
def test_the_fuzzer_catches_a_planted_fault_and_shrinks_it(fmus, forker, monkeypatch, fault, kind, function, most):
    monkeypatch.setattr(cosim.fuzz_calls, "CPU_LIMIT", 0.05)  # the planted hang never ends: a short wait will do
    faulty = functools.partial(planted, fault)
    report = campaign(fmus, "Trajectory", "planted", 20_000, "Controller", chunk=500, library=faulty, stop_after=1,
                      forker=forker)
    assert [f.signature[:2] for f in report.failures] == [(kind, function)]
    shrunk = report.failures[0]
    assert len(shrunk.ops) <= most, shrunk.describe()  # from hundreds (the bounds: as measured, the fault's own path)
    again = replay(fmus, shrunk.ops, faulty, forker=forker).failure
    assert again is not None and again.signature == shrunk.signature
    assert replay(fmus, shrunk.ops, forker=forker).failure is None  # without the fault the same calls pass


def test_a_child_ends_alike_forked_from_the_caller_or_from_the_server(fmus, forker, monkeypatch):
    """The fork server's children are the caller's own: a planted crash, a slow step (over the
    caller's CPU limit, not the default's) and a step that passes give the same record, failure and
    counts either way."""
    monkeypatch.setattr(cosim.fuzz_calls, "CPU_LIMIT", 0.05)
    instantiate = {"f": "fmi2Instantiate", "i": 0, "fmu": "Trajectory", "kind": 1, "name": "i0", "guid": "ok",
                   "resources": "ok", "logging": 0}
    cases = [(crash, [instantiate, {"f": "fmi2SetupExperiment", "i": 0, "start": 1e9, "tolerance": None, "stop": None}]),
             (slow_step, [instantiate, {"f": "fmi2DoStep", "i": 0, "dt": 0.0, "h": 0.1}]),
             (slow_step, [instantiate, {"f": "fmi2DoStep", "i": 0, "dt": 0.0, "h": 1e-3}])]
    ends = []
    for fault, ops in cases:
        here, served = (replay(fmus, ops, functools.partial(planted, fault), forker=f) for f in (None, forker))
        assert here.ops == served.ops and here.counts == served.counts and here.refusals == served.refusals
        ends.append([(o.failure.signature, o.failure.message) if o.failure else None for o in (here, served)])
    assert ends[0] == [(("crash", "fmi2SetupExperiment", ""), "the process died of SIGSEGV")] * 2
    assert ends[1][0] == ends[1][1] and ends[1][0][0] == ("hang", "fmi2DoStep", "step < 1 s")
    assert ends[2] == [None, None]  # a step other than the planted one passes, both ways
