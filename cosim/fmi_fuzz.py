"""The project's own FMI 2.0 fuzzer: seeded random and directed call sequences on an FMU (both
interfaces, cosim/fuzz_sequences.py), run in child processes so that a crash or a hang is caught,
with invariants checked on every call (cosim/fuzz_calls.py); a failing sequence is shrunk by delta
debugging over its recorded operations, each candidate replayed in a fresh child, and reported as
JSON that `replay` (or `studies/fuzz_fmus.py --replay`) runs again.

    fmus = unpack(["Controller", "Mechanics"], Path("build"), Path(tmp))
    report = campaign(fmus, "Controller", seed=1, calls=10_000)
    print(counts_table([report])); [print(f.describe()) for f in report.failures]
"""
from __future__ import annotations

import json
import math
import os
import random
import signal
import tempfile
import zipfile
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable

from cosim.fuzz_calls import STATUS, Executor, FmuInfo, Library, read_fmu
from cosim.fuzz_children import EXIT_VIOLATION, Forker, LibraryFactory, fork_here
from cosim.fuzz_sequences import Generator

CHUNK_CALLS = 2500  # calls per child: short enough to shrink fast, long enough to get deep
SHRINK_REPLAYS = 150
READING = {"fingerprint", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
           "fmi2GetDirectionalDerivative", "fmi2GetRealOutputDerivatives", "fmi2GetNominalsOfContinuousStates",
           "fmi2GetEventIndicators", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
           "fmi2GetBooleanStatus", "fmi2GetStringStatus", "fmi2GetTypesPlatform", "fmi2GetVersion"}

Op = dict[str, Any]


def unpack(names: list[str], build: Path, into: Path) -> dict[str, FmuInfo]:
    """The FMUs of build/fmus (and build/test_fmus) unzipped into `into`."""
    fmus = {}
    for name in names:
        archive = next(p for p in (build / "fmus" / f"{name}.fmu", build / "test_fmus" / f"{name}.fmu") if p.is_file())
        directory = into / name
        with zipfile.ZipFile(archive) as z:
            z.extractall(directory)
        fmus[name] = read_fmu(name, directory)
    return fmus


@dataclass
class Failure:
    kind: str      # "crash", "hang", or a Violation's kind
    function: str  # the FMI function (or operation) it happened in
    message: str
    ops: list[Op]  # the sequence up to and with the failing operation
    fmu: str = ""
    seed: str = ""
    blocks: list[int] = field(default_factory=list)  # the generator's block of each operation
    replays: int = 0  # how many replays shrinking it took

    detail: str = ""  # what tells failures of one kind and function apart (see signature)

    @property
    def signature(self) -> tuple[str, str, str]:
        """What a shrunk sequence must still fail with, and what counts as another kind of failure:
        kind, function, and the variable that was not finite or, for a hang in fmi2DoStep,
        whether the step was long (>= 1 s) or short (a hang in a short step has another cause)."""
        return self.kind, self.function, self.detail

    def describe(self) -> str:
        lines = [f"{self.fmu}: {self.kind} in {self.function}: {self.message}",
                 f"  seed {self.seed}; {len(self.ops)} operations, shrunk in {self.replays} replays "
                 "(studies/fuzz_fmus.py --replay FILE runs them again):"]
        return "\n".join(lines + ["    " + json.dumps(op) for op in self.ops])

    def to_json(self) -> str:
        return json.dumps({"fmu": self.fmu, "kind": self.kind, "function": self.function, "detail": self.detail,
                           "message": self.message, "seed": self.seed, "ops": self.ops}, indent=1)


@dataclass
class Outcome:
    ops: list[Op]
    failure: Failure | None
    counts: Counter[str] = field(default_factory=Counter)
    refusals: Counter[tuple[str, str]] = field(default_factory=Counter)


def run_in_child(fmus: dict[str, FmuInfo], body: Callable[[Executor], None],
                 library: LibraryFactory = Library, forker: Forker | None = None) -> Outcome:
    """Run body(executor) in a forked child (from forker, if given: then body and library must be
    picklable); its recorded operations and what became of it."""
    with tempfile.NamedTemporaryFile(prefix="fmi_fuzz_", suffix=".jsonl", delete=False) as handle:
        path = Path(handle.name)
    try:
        status = (forker.run if forker is not None else fork_here)(fmus, body, library, path)
        return _outcome(path.read_text().splitlines(), status)
    finally:
        path.unlink(missing_ok=True)


def _outcome(lines: list[str], status: int) -> Outcome:
    records = [json.loads(line) for line in lines]
    ops = [r["op"] for r in records if "op" in r]
    blocks = [r.get("block", 0) for r in records if "op" in r]
    end = next((r["end"] for r in records if "end" in r), None)
    bug = next((r["bug"] for r in records if "bug" in r), None)
    if bug is not None:
        raise RuntimeError(f"the fuzzer itself failed in its child:\n{bug}")
    last = ops[-1]["f"] if ops else "(none)"
    failure = None
    if os.WIFSIGNALED(status):
        number = os.WTERMSIG(status)
        if number == signal.SIGPROF:
            failure = Failure("hang", last, "the call used more than 1 s of CPU", ops)
        elif number == signal.SIGALRM:
            failure = Failure("hang", last, "the call took more than 10 s of wall-clock time", ops)
        else:
            failure = Failure("crash", last, f"the process died of {signal.Signals(number).name}", ops)
    elif end is None or os.WEXITSTATUS(status) not in (0, EXIT_VIOLATION):
        failure = Failure("crash", last, f"the process exited with status {os.WEXITSTATUS(status)}", ops)
    elif "failure" in end:
        failure = Failure(end["failure"]["kind"], end["failure"]["function"], end["failure"]["message"], ops,
                          detail=end["failure"]["detail"])
    if failure is not None:
        failure.blocks = blocks
        if failure.kind == "hang" and last == "fmi2DoStep":
            failure.detail = "step >= 1 s" if ops[-1]["h"] >= 1.0 else "step < 1 s"
    outcome = Outcome(ops, failure)
    tally = end if end is not None else next((r["tally"] for r in reversed(records) if "tally" in r), None)
    if tally is not None:
        outcome.counts.update(tally["counts"])
        outcome.refusals.update({(f, s): n for f, s, n in tally["refusals"]})
    return outcome


@dataclass(frozen=True)
class _Generated:
    """A child's body: the generator's sequence from seed (a class, so that it pickles)."""
    target: str
    seed: str
    calls: int
    other: str
    longest_step: float

    def __call__(self, executor: Executor) -> None:
        Generator(random.Random(self.seed), executor, self.target, self.other, self.longest_step).generate(self.calls)


@dataclass(frozen=True)
class _Replayed:
    """A child's body: the operations again (each with its block, if given), every instance freed."""
    ops: list[Op]
    blocks: list[int] | None

    def __call__(self, executor: Executor) -> None:
        executor.replay(self.ops, self.blocks)
        executor.free_all()


def fuzz(fmus: dict[str, FmuInfo], target: str, seed: str, calls: int, other: str,
         library: LibraryFactory = Library, longest_step: float = math.inf, forker: Forker | None = None) -> Outcome:
    """One generated sequence of about `calls` FMI calls on target, from seed."""
    outcome = run_in_child(fmus, _Generated(target, seed, calls, other, longest_step), library, forker)
    if outcome.failure is not None:
        outcome.failure.fmu, outcome.failure.seed = target, seed
    return outcome


def replay(fmus: dict[str, FmuInfo], ops: list[Op], library: LibraryFactory = Library,
           blocks: list[int] | None = None, forker: Forker | None = None) -> Outcome:
    """The operations again, in a fresh child, every instance freed at the end; with blocks (the
    generator's block of each operation), the outcome's failure has the blocks of its operations."""
    return run_in_child(fmus, _Replayed(ops, blocks), library, forker)


def shrink(fmus: dict[str, FmuInfo], failure: Failure, replays: int = SHRINK_REPLAYS,
           library: LibraryFactory = Library, forker: Forker | None = None) -> Failure:
    """The failure with as few operations as delta debugging finds within `replays` replays, each
    candidate replayed in a fresh child and kept if it fails the same way (its signature) with
    fewer operations: two guesses (the failing instance's operations since its fmi2Instantiate;
    all its operations), runs of the generator's blocks of calls removed, a guess (no reading
    operations), then runs of single operations removed. A replay records only the operations it
    ran up to its failure (not those it skipped for want of an instance), and the next candidates
    are cut from that record; a candidate is never replayed twice. (Against ddmin over blocks and
    then operations, the guesses last: about half the replays for the planted faults of
    tests/test_fmi_fuzz.py, as short a result but for one of 30 failures, one operation longer.)"""
    best = failure if len(failure.blocks) == len(failure.ops) else replace(failure, blocks=[0] * len(failure.ops))
    budget = [replays]
    tried: set[str] = set()

    def fails(kept: Iterable[int]) -> bool:
        """Whether best.ops[:-1] at the indices kept, then best.ops[-1], fail the same way."""
        nonlocal best
        indices = sorted(kept) + [len(best.ops) - 1]
        ops = [best.ops[k] for k in indices]
        key = json.dumps(ops)
        if budget[0] <= 0 or key in tried:
            return False
        budget[0] -= 1
        tried.add(key)
        found = replay(fmus, ops, library, [best.blocks[k] for k in indices], forker).failure
        if found is None or found.signature != failure.signature or len(found.ops) >= len(best.ops):
            return False
        best = found
        return True

    def instance_ops(since_instantiation: bool) -> list[int]:
        slot, body = best.ops[-1].get("i"), best.ops[:-1]
        born = max((k for k, op in enumerate(body) if op["f"] == "fmi2Instantiate" and op.get("i") == slot),
                   default=0) if since_instantiation else 0
        return [k for k, op in enumerate(body) if k >= born and op.get("i") == slot]

    def by_block() -> list[list[int]]:
        groups: dict[int, list[int]] = {}
        for k, block in enumerate(best.blocks[:-1]):
            groups.setdefault(block, []).append(k)
        return list(groups.values())

    for since_instantiation in (True, False):
        fails(instance_ops(since_instantiation))
    _delete_runs(by_block, fails)
    fails(k for k, op in enumerate(best.ops[:-1]) if op["f"] not in READING)
    _delete_runs(lambda: [[k] for k in range(len(best.ops) - 1)], fails)
    best.fmu, best.seed, best.replays = failure.fmu, failure.seed, replays - budget[0]
    return best


def _delete_runs(units: Callable[[], list[list[int]]], fails: Callable[[list[int]], bool]) -> None:
    """Runs of consecutive units removed while the rest still fails: at each position a run that
    doubles after a removal and halves after a failure, the position moving on once one unit
    cannot go; round and round (the units regrouped after each removal) until every unit has
    failed to go since the last removal."""
    position, run, failed = 0, 1, 0
    while True:
        groups = units()
        if failed >= len(groups):
            return
        position %= len(groups)
        run = min(run, len(groups) - position)
        if fails([i for group in groups[:position] + groups[position + run:] for i in group]):
            failed, run = 0, 2 * run
        elif run > 1:
            run //= 2
        else:
            failed, position = failed + 1, position + 1


@dataclass
class Report:
    fmu: str
    seed: str
    counts: Counter[str] = field(default_factory=Counter)
    refusals: Counter[tuple[str, str]] = field(default_factory=Counter)
    failures: list[Failure] = field(default_factory=list)
    occurrences: Counter[tuple[str, str, str]] = field(default_factory=Counter)
    chunks: int = 0


def campaign(fmus: dict[str, FmuInfo], target: str, seed: int | str, calls: int, other: str | None = None,
             chunk: int = CHUNK_CALLS, replays: int = SHRINK_REPLAYS, library: LibraryFactory = Library,
             stop_after: int | None = None, progress: Callable[[Report], None] | None = None,
             longest_step: float = math.inf, forker: Forker | None = None) -> Report:
    """`calls` FMI calls on target in sequences of `chunk` calls, each in its own child from the
    seed "<seed>:<target>:<k>"; each kind of failure shrunk once (its first occurrence); with
    stop_after, done once that many kinds are found. With forker, the children are forked by it
    (cosim/fuzz_children.py), else by this process."""
    other = other or next(n for n in fmus if n != target)
    report = Report(target, str(seed))
    done = 0
    while done < calls:
        chunk_seed = f"{seed}:{target}:{report.chunks}"
        outcome = fuzz(fmus, target, chunk_seed, min(chunk, calls - done), other, library, longest_step, forker)
        report.chunks += 1
        report.counts.update(outcome.counts)
        report.refusals.update(outcome.refusals)
        done += max(sum(outcome.counts.values()), 1)
        if progress is not None:
            progress(report)
        if outcome.failure is not None:
            report.occurrences[outcome.failure.signature] += 1
            if report.occurrences[outcome.failure.signature] == 1:
                report.failures.append(shrink(fmus, outcome.failure, replays, library, forker))
                if stop_after is not None and len(report.failures) >= stop_after:
                    break
    return report


def counts_table(reports: list[Report]) -> str:
    """Calls and refusals per FMI function, one column per FMU."""
    names = [r.fmu for r in reports]
    functions = sorted({f for r in reports for f in r.counts} | {f for r in reports for f, _ in r.refusals})
    width = max([len(f) for f in functions] + [8]) + 12
    header = f"{'function':<{width}}" + "".join(f"{n:>14}" for n in names)
    lines = [header, "-" * len(header)]
    for function in functions:
        lines.append(f"{function:<{width}}" + "".join(f"{r.counts.get(function, 0):>14}" for r in reports))
        for status in STATUS[1:] + ("NULL",):
            if any(r.refusals.get((function, status)) for r in reports):
                lines.append(f"{'  ' + status:<{width}}" + "".join(f"{r.refusals.get((function, status), 0):>14}"
                                                                   for r in reports))
    lines.append("-" * len(header))
    lines.append(f"{'calls':<{width}}" + "".join(f"{sum(r.counts.values()):>14}" for r in reports))
    lines.append(f"{'refusals':<{width}}" + "".join(f"{sum(r.refusals.values()):>14}" for r in reports))
    lines.append(f"{'failures (kinds)':<{width}}" + "".join(f"{sum(r.occurrences.values()):>10} ({len(r.failures)})"
                                                           for r in reports))
    return "\n".join(lines)
