"""The project's own FMI fuzz test (issue 16): seeded random and directed FMI 2.0 call sequences on
every FMU (cosim/fmi_fuzz.py), at least 10^4 calls each, in child processes; a failure is reported
shrunk, as the operations that replay it. And the fuzzer itself: a seed gives the same sequence,
and faults planted in a ctypes-level fake of an FMU (tests/fuzz_faults.py: a hang, a crash, a NaN
with OK, a refusal without a message, instances sharing a value, a state that does not restore)
are each caught and shrunk to the few calls that cause them. The children are forked from a small
fork server (cosim/fuzz_children.py), not from this pytest process, whose size makes a fork dearer.

Longer runs: studies/fuzz_fmus.py --seed S --calls N [--fmu NAME].
"""
from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import pytest

import cosim.fuzz_calls
from cosim.fmi_fuzz import campaign, fuzz, replay, unpack
from cosim.fuzz_children import Forker

from fmu_helpers import ROOT
from fuzz_faults import crash, hang, nan_with_ok, planted, shared_value, silent_refusal, slow_step, unrestored_state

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
