"""Output directories written whole or not at all, and the CSV/JSON files in them.

A directory is written into a hidden staging directory beside it, `.<name>.staging.<host>.<pid>.<random>`,
which then takes the target's place in one step: an existing target and the staging directory are
exchanged atomically (Linux renameat2 RENAME_EXCHANGE) and the old one, now under the staging
name, removed. So at every moment, also under SIGKILL, the target is absent, the previous complete
directory or the new complete one. What a killed process leaves is hidden and named after it: the
next writer of the same target removes the staging directories of processes of this host that
are gone, and where the file system cannot exchange (the fallback renames the target aside to
`.<name>.previous.<host>.<pid>` first) restores a previous directory left without its target.
Ctrl-C during the exchange and the removal is held until both are done.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import shutil
import signal
import socket
import tempfile
import threading
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np
from numpy.typing import NDArray

STAGING, PREVIOUS = "staging", "previous"
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2  # <fcntl.h>, <linux/fs.h>


@contextlib.contextmanager
def output_directory(target: Path) -> Iterator[Path]:
    """A fresh staging directory beside target; on success it replaces target in one step, on
    failure it disappears and an existing target stays as it was."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging: Path | None = None
    try:
        with interrupts_held():  # a Ctrl-C while it is made comes once it has a name, to remove
            staging = staging_directory(target)
        yield staging
    except BaseException:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        raise
    with interrupts_held():
        replace_directory(staging, target)


def staging_directory(target: Path) -> Path:
    """A new hidden directory beside target, named after this process (what killed writers of
    target left removed first)."""
    remove_stale(target)
    return Path(tempfile.mkdtemp(prefix=f"{_hidden(target, STAGING)}.", dir=target.parent))


def replace_directory(new: Path, target: Path) -> None:
    """new (a directory beside target) in target's place, the previous target removed."""
    if not target.exists():
        new.rename(target)
        return
    if _exchange(new, target):
        shutil.rmtree(new)  # the previous target, under new's name
        return
    previous = target.with_name(_hidden(target, PREVIOUS))
    shutil.rmtree(previous, ignore_errors=True)
    target.rename(previous)
    new.rename(target)
    shutil.rmtree(previous)


def remove_stale(target: Path) -> list[Path]:
    """What writers of target on this host left when they were killed: their staging directories
    removed, a previous directory restored where the target is missing (else removed). Returns
    the paths handled."""
    target = Path(target)
    pattern = re.compile(rf"\.{re.escape(target.name)}\.({STAGING}|{PREVIOUS})\.{re.escape(_host())}\.(\d+)"
                         r"(\.[A-Za-z0-9_]+)?")
    handled = []
    if not target.parent.is_dir():
        return handled
    for entry in sorted(target.parent.iterdir()):
        match = pattern.fullmatch(entry.name)
        if not match or (match.group(1) == STAGING) != (match.group(3) is not None) or _alive(int(match.group(2))):
            continue
        if match.group(1) == PREVIOUS and not target.exists():
            entry.rename(target)
        else:
            shutil.rmtree(entry, ignore_errors=True)
        handled.append(entry)
    return handled


def _hidden(target: Path, kind: str) -> str:
    return f".{target.name}.{kind}.{_host()}.{os.getpid()}"


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's
        return True
    return True


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically; False where the system or the file system cannot."""
    libc = ctypes.CDLL(None, use_errno=True)
    try:
        renameat2 = libc.renameat2
    except AttributeError:  # not glibc 2.28 or later
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Ctrl-C (SIGINT) raised as KeyboardInterrupt after the block instead of inside it (in the
    main thread, where Python handles signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: received.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def write_csv(path: Path, columns: Mapping[str, NDArray[np.float64]]) -> None:
    """One header line of column names, then one row per sample (12 significant digits)."""
    write_table(path, list(columns), np.column_stack(list(columns.values())), 12)


def write_table(path: Path, names: list[str], table: NDArray[np.float64], digits: int) -> None:
    """The header line of names, then a line per row of table, its numbers in %g to the digits
    given: the bytes np.savetxt writes (tests/test_results.py), in 0.8 of its time: one format
    of each row's Python floats, where np.savetxt formatted a tuple of numpy scalars."""
    row = ",".join([f"%.{digits}g"] * table.shape[1])
    with open(path, "w", encoding="utf-8") as file:
        file.write(",".join(names) + "\n")
        file.writelines([row % values + "\n" for values in map(tuple, table.tolist())])


def read_csv(path: Path) -> dict[str, NDArray[np.float64]]:
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().strip().split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: table[:, i] for i, name in enumerate(names)}


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
