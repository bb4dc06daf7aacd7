"""A run's figures drawn beside the main process. The worker is forked as the command starts (this
module imports nothing heavy), imports the figures' modules (matplotlib: most of a second) while
the main process imports its own and plans, and prepares the figures from the plan it is sent
(cosim.plots.RunFigures: figures, axes, labels, ticks) while the FMUs step; once the results are
sent, it finishes them in two processes, itself and one it forks, each about half of their CPU
time (bench/figures.py), while the main process writes the tables. On a single core the main
process draws them itself.

Ctrl-C reaches the main process alone (the workers ignore SIGINT; the main process kills them),
and a worker dies with its parent (Linux PR_SET_PDEATHSIG), so that nothing is written into a
staging directory (cosim.results) after the process that owns it is gone."""
from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator

if TYPE_CHECKING:
    import numpy as np

    from .planning import Plan

# The run's figures (cosim.plots.RUN_FIGURES) in two shares of about the same CPU time
# (bench/figures.py, per figure).
SHARES = (("snapshots", "tip_path_xz", "pressures", "pump"), ("cylinder_lengths", "joint_angles", "soil_payload"))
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
        self.drawing_cpu: list[float] = []  # CPU seconds of each drawing process, once drawn
        self._process: multiprocessing.process.BaseProcess | None = None
        self._connection: Connection | None = None
        if cores() < 2:
            return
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
            self._guarded(lambda: self._connection.send(self._figure_of))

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
            self._guarded(lambda: self._connection.send(self._job))

    def wait(self) -> list[Path]:
        """The figures' paths once they are written; the worker's exception raised here."""
        if self._connection is None:
            from .kinematics import default
            from .plots import RunFigures

            plan, title = self._figure_of
            columns, directory, ground = self._job
            return RunFigures(plan, title, default()).write(columns, directory, ground)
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
            status, value = self._guarded(self._connection.recv)
            assert status == "ready", status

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
    failure: BaseException | None = None
    try:
        figures = RunFigures(plan, title, default())
    except BaseException as error:  # noqa: BLE001 - raised in the main process once it waits for the figures
        failure = error
    try:
        connection.send(("ready", None))
        columns, directory, ground = connection.recv()
    except (EOFError, BrokenPipeError):  # the run ended without figures
        return
    try:
        if failure is not None:
            raise failure
        drawn, cpu = _in_two(lambda names: figures.write(columns, directory, ground, names))
        connection.send(("ok", (sorted(drawn, key=lambda path: RUN_FIGURES.index(path.stem)), cpu)))
    except BaseException as error:  # noqa: BLE001 - every failure goes to the main process
        connection.send(("error", _sendable(error)))


def _in_two(draw: Callable[[tuple[str, ...]], list[Path]]) -> tuple[list[Path], list[float]]:
    """draw(SHARES[1]) in a forked child while this process draws SHARES[0]: the paths of both and
    the CPU seconds each process drew for."""
    read, write = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        code = 0
        try:
            _die_with_parent(parent)
            started = time.process_time()
            paths = draw(SHARES[1])
            os.write(write, "\n".join([repr(time.process_time() - started)] + [str(p) for p in paths]).encode())
        except BaseException:  # noqa: BLE001 - its traceback goes to the parent
            os.write(write, ("\0" + traceback.format_exc()).encode())
            code = 1
        finally:
            os._exit(code)
    os.close(write)
    started = time.process_time()
    try:
        first = draw(SHARES[0])
    except BaseException:
        os.kill(pid, signal.SIGKILL)
        raise
    finally:
        with os.fdopen(read, "rb") as pipe:
            reply = pipe.read().decode()
        os.waitpid(pid, 0)
    if reply.startswith("\0"):
        raise RuntimeError(f"drawing {', '.join(SHARES[1])} failed:\n{reply[1:]}")
    cpu, *second = reply.splitlines()
    return first + [Path(line) for line in second], [time.process_time() - started, float(cpu)]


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
