"""The fuzzer's child processes (cosim/fmi_fuzz.py): a body run on an Executor in a forked child
that records its operations to a file, forked either from the caller or from a small fork server
started once (Forker), so that a crash or a hang kills only the child.

Why a fork server: a fork copies the page tables of the process that forks and the child's exit
tears them down, so a child's cost grows with the caller's memory: a replay of one fmi2Instantiate
costs about 15 ms of CPU (fork, child, exit) from a 50 MB process, 25 ms from a pytest process
that collected the suite (170 MB), 35 ms from one with 300 MB more; pytest workers of `make test`
reach 250-300 MB. The server (about 45 MB) forks each child for about 12 ms, after a start of
0.5 s of CPU (its imports; more if the library factory's module is to be imported), so it pays
for itself from a few dozen children in a large caller, not in a small one. It unpickles each
request (the body and the library factory must be picklable: module-level functions and
classes, functools.partial of them) and answers with the child's wait status. The children are
the same as when forked from the caller: the same code, the same CPU and wall-clock limits per
call (the caller's, see limits).

    with Forker() as forker:
        report = campaign(fmus, "Controller", 1, 10_000, forker=forker)
"""
from __future__ import annotations

import faulthandler
import json
import os
import pickle
import signal
import struct
import subprocess
import sys
import traceback
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, NoReturn

from cosim import fuzz_calls
from cosim.fuzz_calls import Executor, FmuInfo, Library, Violation

EXIT_VIOLATION, EXIT_BUG = 3, 4
Body = Callable[[Executor], None]
LibraryFactory = Callable[[FmuInfo], Library]


def limits() -> tuple[float, float]:
    """The CPU and wall-clock limits per call a child gets: fuzz_calls' when the child starts."""
    return fuzz_calls.CPU_LIMIT, fuzz_calls.WALL_LIMIT


def child(fmus: dict[str, FmuInfo], body: Body, library: LibraryFactory, path: Path,
          call_limits: tuple[float, float]) -> NoReturn:
    """What a forked child does: body(executor), its operations appended to path as JSON lines and
    an "end" record with the tally (or the Violation, or the fuzzer's own bug); never returns."""
    code = 0
    faulthandler.disable()  # the parent's (pytest's): a crash here is a result, not a traceback to print
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        executor = Executor(fmus, fd, library, call_limits)
        end: dict[str, Any] = {}
        try:
            body(executor)
        except Violation as v:
            end["failure"] = {"kind": v.kind, "function": v.function, "message": v.message, "detail": v.detail}
            code = EXIT_VIOLATION
        end.update(executor.tally())
        os.write(fd, (json.dumps({"end": end}) + "\n").encode())
    except BaseException:
        os.write(fd, (json.dumps({"bug": traceback.format_exc()}) + "\n").encode())
        code = EXIT_BUG
    os._exit(code)


def fork_here(fmus: dict[str, FmuInfo], body: Body, library: LibraryFactory, path: Path) -> int:
    """The wait status of a child forked from this process."""
    call_limits = limits()
    pid = os.fork()
    if pid == 0:
        child(fmus, body, library, path, call_limits)
    return os.waitpid(pid, 0)[1]


def _send(fd: int, data: bytes) -> None:
    data = struct.pack("<Q", len(data)) + data
    while data:
        data = data[os.write(fd, data):]


def _receive(fd: int) -> bytes | None:
    """One message, or None at the end of the stream."""
    def exactly(n: int) -> bytes | None:
        chunks = b""
        while len(chunks) < n:
            chunk = os.read(fd, n - len(chunks))
            if not chunk:
                return None
            chunks += chunk
        return chunks
    header = exactly(8)
    return None if header is None else exactly(struct.unpack("<Q", header)[0])


class Forker:
    """A fork server for the fuzzer's children: a fresh interpreter (this module run as a script,
    with the caller's sys.path, so that the pickled bodies and library factories import), started
    on construction and ended by close() or the end of a with block."""

    def __init__(self) -> None:
        requests, self._requests = os.pipe()
        self._replies, replies = os.pipe()
        environment = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self._process = subprocess.Popen([sys.executable, "-m", "cosim.fuzz_children", str(requests), str(replies)],
                                         pass_fds=(requests, replies), env=environment, stdin=subprocess.DEVNULL)
        os.close(requests)
        os.close(replies)

    def run(self, fmus: dict[str, FmuInfo], body: Body, library: LibraryFactory, path: Path) -> int:
        """The wait status of a child forked by the server."""
        _send(self._requests, pickle.dumps((fmus, body, library, str(path), limits())))
        reply = _receive(self._replies)
        if reply is None:
            raise RuntimeError(f"the fuzzer's fork server ended (status {self._process.wait()})")
        answer = pickle.loads(reply)
        if isinstance(answer, str):
            raise RuntimeError(f"the fuzzer's fork server could not run the body:\n{answer}")
        return int(answer)

    def close(self) -> None:
        """The server ends once its request pipe is closed; waited for, so that its and its
        children's CPU count in this process's children's."""
        if self._requests >= 0:
            os.close(self._requests)
            os.close(self._replies)
            self._requests = self._replies = -1
            self._process.wait()

    def __enter__(self) -> Forker:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


def serve(requests: int, replies: int) -> None:
    """Fork a child for each request until the caller closes its end; answer with the child's wait
    status, or with the traceback if the request did not unpickle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller's Ctrl-C ends the child, the caller ends this
    while (request := _receive(requests)) is not None:
        try:
            fmus, body, library, path, call_limits = pickle.loads(request)
        except Exception:
            _send(replies, pickle.dumps(traceback.format_exc()))
            continue
        pid = os.fork()
        if pid == 0:
            os.close(requests)
            os.close(replies)
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            child(fmus, body, library, Path(path), call_limits)
        _send(replies, pickle.dumps(os.waitpid(pid, 0)[1]))


if __name__ == "__main__":
    serve(int(sys.argv[1]), int(sys.argv[2]))
