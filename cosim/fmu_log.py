"""FMU log messages to the instance that sent them.

FMPy's logger proxy (fmpy.logging.addLoggerProxy, which formats an FMU's printf-style message with
its variadic arguments) keeps, for the whole process, the one Python logger it was given last. With
a logger per instance, every FMU's messages reached the instance created last: in a co-simulation a
controller refusing boom.bore = -1 reported "the FMU logged nothing" while its message sat in the
mechanics' log. So every instance here gets the same logger, and its own componentEnvironment, by
which that logger hands each message to the instance's receiver.
"""
from __future__ import annotations

import ctypes
import itertools
from typing import Callable

from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy

Receiver = Callable[[int, str, str], None]  # status, category, message

# The receivers by componentEnvironment: the one logger the proxy calls cannot be told apart per
# instance, so the instances it serves live here, each until its LogRoute is closed.
_receivers: dict[int, Receiver] = {}
_keys = itertools.count(1)


def _route(environment: int | None, _instance: bytes, status: int, category: bytes, message: bytes) -> None:
    receiver = _receivers.get(environment or 0)
    if receiver is not None:
        receiver(status, category.decode(errors="replace"), message.decode(errors="replace"))


_LOGGER = fmi2CallbackLoggerTYPE(_route)


class LogRoute:
    """The callbacks of one instance (libc memory, the shared logger), its messages to receiver
    until close()."""

    def __init__(self, receiver: Receiver) -> None:
        self.key = next(_keys)
        _receivers[self.key] = receiver
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _LOGGER
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        self.callbacks.componentEnvironment = self.key
        addLoggerProxy(ctypes.byref(self.callbacks))

    def close(self) -> None:
        _receivers.pop(self.key, None)
