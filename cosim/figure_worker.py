"""A run's figures drawn beside the main process. The worker is forked as the command starts (this
module imports nothing heavy; numpy, which both need, just before), imports the figures' modules
(matplotlib: most of a second) while the main process imports its own and plans, then forks a
second process, and both prepare their share of the figures from the plan they are sent
(cosim.plots.RunFigures: figures, axes, labels, ticks) while the FMUs step; once the results are
sent, they finish them, each about half of their CPU time (bench/figures.py), while the main
process writes the tables. On a single core the main process draws them itself.

Ctrl-C reaches the main process alone (the workers ignore SIGINT; the main process kills them),
and a worker dies with its parent (Linux PR_SET_PDEATHSIG), so that nothing is written into a
staging directory (cosim.results) after the process that owns it is gone."""
from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import threading
import time
import traceback
from multiprocessing.connection import Connection
from multiprocessing.reduction import ForkingPickler
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator

if TYPE_CHECKING:
    import numpy as np

    from .planning import Plan

# The run's figures (cosim.plots.RUN_FIGURES) in two shares of about the same CPU time, prepared
# and written (bench/figures.py, per figure: 1.31 s and 1.33 s on a loaded machine).
SHARES = (("snapshots", "tip_path_xz", "pressures"), ("cylinder_lengths", "joint_angles", "pump", "soil_payload"))
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class FigureWorker:
    """`with FigureWorker() as figures:` ... `figures.prepare(plan, title)` ... `with
    figures.drawing(...):` (the tables written meanwhile): cosim.plots.RunFigures of the plan in
    the worker's two processes, or here on one core."""

    def __init__(self) -> None:
        self._figure_of: tuple[Plan, str] | None = None
        self._job: tuple | None = None
        self._sender: tuple[threading.Thread, list[BaseException]] | None = None
        self.drawing_cpu: list[float] = []  # CPU seconds of each drawing process, once drawn
        self._process: multiprocessing.process.BaseProcess | None = None
        self._connection: Connection | None = None
        if cores() < 2:
            return
        import numpy  # noqa: F401 - before the fork: both processes need it (0.2 s), the worker inherits it

        context = multiprocessing.get_context("fork")  # inherits what is imported; no thread runs yet
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(child, os.getpid()), name="excavator figures",
                                        daemon=True)
        self._process.start()
        child.close()

    def __enter__(self) -> FigureWorker:
        return self

    def __exit__(self, *exception: object) -> None:
        self.close()

    def prepare(self, plan: Plan, title: str) -> None:
        """The figures of this plan prepared in the worker (here, on one core: at wait())."""
        self._figure_of = (plan, title)
        if self._connection is not None:
            self._send(self._figure_of)

    @contextlib.contextmanager
    def drawing(self, columns: dict[str, np.ndarray], directory: Path,
                ground: tuple[np.ndarray, np.ndarray] | None) -> Iterator[None]:
        """The figures drawn while the block runs, written when it ends; an exception in the block
        or in the worker ends the worker before it goes on (nothing writes into directory after)."""
        try:
            self.start(columns, directory, ground)
            yield
            self.wait()
        except BaseException:
            self.close()
            raise

    def start(self, columns: dict[str, np.ndarray], directory: Path,
              ground: tuple[np.ndarray, np.ndarray] | None) -> None:
        """The figures' drawing with the run's columns begun (here, on one core: at wait())."""
        self._job = (columns, directory, ground)
        if self._connection is not None:
            self._send(self._job)

    def wait(self) -> list[Path]:
        """The figures' paths once they are written; the worker's exception raised here."""
        if self._connection is None:
            from .kinematics import default
            from .plots import RunFigures

            plan, title = self._figure_of
            columns, directory, ground = self._job
            return RunFigures(plan, title, default()).write(columns, directory, ground)
        self._guarded(self._sent)
        status, value = self._guarded(self._connection.recv)
        if status == "ready":
            status, value = self._guarded(self._connection.recv)
        if status != "ok":
            raise value
        paths, self.drawing_cpu = value
        return paths

    def ready(self) -> None:
        """Back once the worker has prepared the figures (as it does while the FMUs step;
        bench/figures.py, to time the drawing with the columns alone)."""
        if self._connection is not None:
            self._guarded(self._sent)
            status, value = self._guarded(self._connection.recv)
            assert status == "ready", status

    def _send(self, message: object) -> None:
        """The message pickled here and written to the worker by a thread: the pipe holds 64 KiB,
        and the worker reads only once it has imported (the plan) or prepared (the columns), while
        this process goes on (sends keep their order: each waits for the one before)."""
        payload = ForkingPickler.dumps(message)
        self._guarded(self._sent)
        failure: list[BaseException] = []

        def write() -> None:
            try:
                self._connection.send_bytes(payload)
            except BaseException as error:  # noqa: BLE001 - raised in this process's main thread by _sent
                failure.append(error)
        self._sender = (threading.Thread(target=write, name="excavator figures sender", daemon=True), failure)
        self._sender[0].start()

    def _sent(self) -> None:
        """Back once the last message is written; its failure raised here."""
        if self._sender is not None:
            thread, failure = self._sender
            thread.join()
            self._sender = None
            if failure:
                raise failure[0]

    def _guarded(self, call: Callable[[], Any]) -> Any:
        try:
            return call()
        except BaseException:
            self.close()  # before the staging directory is removed: nothing writes into it after
            raise

    def close(self) -> None:
        if self._process is not None:
            self._process.kill()  # its own child dies with it (PR_SET_PDEATHSIG)
            self._process.join()
            self._process = None
        if self._sender is not None:  # its write fails now that the worker's end is closed
            self._sender[0].join()
            self._sender = None
        if self._connection is not None:
            self._connection.close()
            self._connection = None


def _serve(connection: Connection, parent: int) -> None:
    _die_with_parent(parent)
    from .kinematics import default
    from .plots import RUN_FIGURES, RunFigures

    try:
        plan, title = connection.recv()
    except (EOFError, BrokenPipeError):  # the command ended before it planned
        return
    # Forked before either process prepares: a font both opened before a fork would be read by
    # both through one file offset (FreeType reads glyphs from the file as it needs them).
    second = _Second(lambda: RunFigures(plan, title, default(), SHARES[1]))
    failure: BaseException | None = None
    try:
        figures = RunFigures(plan, title, default(), SHARES[0])
        second.prepared()
    except BaseException as error:  # noqa: BLE001 - raised in the main process once it waits for the figures
        failure = error
    try:
        connection.send(("ready", None))
        job = connection.recv_bytes()
    except (EOFError, BrokenPipeError):  # the run ended without figures
        second.end()
        return
    try:
        if failure is not None:
            raise failure
        second.start(job)
        started = time.process_time()
        first = figures.write(*ForkingPickler.loads(job))
        cpu = time.process_time() - started
        drawn, second_cpu = second.written()
        connection.send(("ok", (sorted(first + drawn, key=lambda path: RUN_FIGURES.index(path.stem)),
                                [cpu, second_cpu])))
    except BaseException as error:  # noqa: BLE001 - every failure goes to the main process
        second.end()
        connection.send(("error", _sendable(error)))


class _Second:
    """The worker's second drawing process: forked with the plan, it prepares SHARES[1] (prepare()),
    says so, then writes them with the job's columns it is sent (the pickled bytes the worker
    received) and replies with its CPU seconds of writing and the paths, or its traceback."""

    def __init__(self, prepare: Callable[[], Any]) -> None:
        parent = os.getpid()
        job_read, self._job = os.pipe()
        self._reply, reply_write = os.pipe()
        self._pid = os.fork()
        if self._pid == 0:
            os.close(self._job)
            os.close(self._reply)
            code = 0
            try:
                _die_with_parent(parent)
                figures = prepare()
                os.write(reply_write, b"r")
                with os.fdopen(job_read, "rb") as pipe:
                    job = pipe.read()
                if job:  # else the worker ended without a job
                    started = time.process_time()
                    paths = figures.write(*ForkingPickler.loads(job))
                    _write_all(reply_write, "\n".join([repr(time.process_time() - started)]
                                                      + [str(p) for p in paths]).encode())
            except BaseException:  # noqa: BLE001 - its traceback goes to the worker
                _write_all(reply_write, ("\0" + traceback.format_exc()).encode())
                code = 1
            finally:
                os._exit(code)
        os.close(job_read)
        os.close(reply_write)

    def prepared(self) -> None:
        """Back once the second process has prepared its figures; its failure raised here."""
        if os.read(self._reply, 1) != b"r":
            self._raise()

    def start(self, job: bytes) -> None:
        _write_all(self._job, job)
        os.close(self._job)
        self._job = -1

    def written(self) -> tuple[list[Path], float]:
        """Its paths and CPU seconds, once it has written its figures."""
        with os.fdopen(self._reply, "rb") as pipe:
            reply = pipe.read().decode()
        self._reply = -1
        os.waitpid(self._pid, 0)
        self._pid = 0
        if not reply or reply.startswith("\0"):
            raise RuntimeError(f"drawing {', '.join(SHARES[1])} failed:\n{reply[1:]}")
        cpu, *paths = reply.splitlines()
        return [Path(line) for line in paths], float(cpu)

    def _raise(self) -> None:
        with os.fdopen(self._reply, "rb") as pipe:
            reply = pipe.read().decode()
        self._reply = -1
        self.end()
        raise RuntimeError(f"preparing {', '.join(SHARES[1])} failed:\n{reply[1:]}")

    def end(self) -> None:
        """The second process killed (if it still runs) and reaped, its pipes closed."""
        if self._pid:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
            self._pid = 0
        for descriptor in (self._job, self._reply):
            if descriptor >= 0:
                os.close(descriptor)
        self._job = self._reply = -1


def _write_all(descriptor: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(descriptor, view):]


def _die_with_parent(parent: int) -> None:
    """SIGKILL when the parent (its process id before the fork) ends; Ctrl-C left to the main process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except AttributeError:  # not Linux
        return
    prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # it ended before the call took effect
        os._exit(1)


def _sendable(error: BaseException) -> Any:
    """The exception if it survives pickling, else a RuntimeError with its traceback."""
    import pickle

    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:  # noqa: BLE001
        return RuntimeError("".join(traceback.format_exception(error)))
