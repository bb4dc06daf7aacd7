"""A thin FMI 2.0 binding of the project's own (ctypes): the calls the master makes, Co-Simulation
(Slave) and Model Exchange (Model), each returning the FMU's status for the caller to check, on
value buffers the caller allocates once. FMPy provides the callback types and its logger proxy (which formats the FMU's printf-style
messages, routed to each instance by cosim.fmu_log); everything else is the FMI 2.0 C API as the standard states it."""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Callable

from fmpy import platform, sharedLibraryExtension
from fmpy.fmi2 import fmi2EventInfo

from .fmu_log import LogRoute

_COMPONENT = ctypes.c_void_p
_STATUS = ctypes.c_int
_REFS = ctypes.POINTER(ctypes.c_uint)
_PROTOTYPES: dict[str, list] = {
    "fmi2SetupExperiment": [_COMPONENT, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double],
    "fmi2EnterInitializationMode": [_COMPONENT],
    "fmi2ExitInitializationMode": [_COMPONENT],
    "fmi2Terminate": [_COMPONENT],
    "fmi2GetReal": [_COMPONENT, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_double)],
    "fmi2SetReal": [_COMPONENT, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_double)],
    "fmi2GetInteger": [_COMPONENT, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_int)],
    "fmi2SetInteger": [_COMPONENT, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_int)],
    "fmi2DoStep": [_COMPONENT, ctypes.c_double, ctypes.c_double, ctypes.c_int],
}
_DOUBLES = ctypes.POINTER(ctypes.c_double)
_BOOLEAN = ctypes.POINTER(ctypes.c_int)
_MODEL_EXCHANGE_PROTOTYPES: dict[str, list] = {
    "fmi2EnterEventMode": [_COMPONENT],
    "fmi2NewDiscreteStates": [_COMPONENT, ctypes.POINTER(fmi2EventInfo)],
    "fmi2EnterContinuousTimeMode": [_COMPONENT],
    "fmi2SetTime": [_COMPONENT, ctypes.c_double],
    "fmi2GetContinuousStates": [_COMPONENT, _DOUBLES, ctypes.c_size_t],
    "fmi2GetNominalsOfContinuousStates": [_COMPONENT, _DOUBLES, ctypes.c_size_t],
}
MODEL_EXCHANGE, CO_SIMULATION = 0, 1  # fmi2Type


class InstantiationError(RuntimeError):
    """fmi2Instantiate returned NULL: the FMU's log says why."""


class Slave:
    """One Co-Simulation instance of an unpacked FMU. logger(status, message) receives its log."""

    interface = CO_SIMULATION

    def __init__(self, unpacked: Path, identifier: str, guid: str, instance_name: str,
                 logger: Callable[[int, str], None]):
        binary = Path(unpacked) / "binaries" / platform / f"{identifier}{sharedLibraryExtension}"
        self.dll = ctypes.CDLL(str(binary))
        for name, arguments in _PROTOTYPES.items():
            function = getattr(self.dll, name)
            function.argtypes, function.restype = arguments, _STATUS
        self.dll.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                             ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        self.dll.fmi2Instantiate.restype = _COMPONENT
        self.dll.fmi2FreeInstance.argtypes, self.dll.fmi2FreeInstance.restype = [_COMPONENT], None

        self._log = LogRoute(lambda status, _category, message: logger(status, message))
        resources = (Path(unpacked) / "resources").resolve().as_uri()
        self.component = self.dll.fmi2Instantiate(instance_name.encode(), self.interface, guid.encode(),
                                                  resources.encode(), ctypes.addressof(self._log.callbacks), 0, 0)
        if not self.component:
            self._log.close()
            raise InstantiationError(f"{instance_name}: fmi2Instantiate of {binary.name} failed")
        self.setup_experiment = lambda start: self.dll.fmi2SetupExperiment(self.component, 0, 0.0, start, 0, 0.0)
        self.enter_initialization = lambda: self.dll.fmi2EnterInitializationMode(self.component)
        self.exit_initialization = lambda: self.dll.fmi2ExitInitializationMode(self.component)
        self.terminate = lambda: self.dll.fmi2Terminate(self.component)
        self.get_real = lambda refs, values: self.dll.fmi2GetReal(self.component, refs, len(refs), values)
        self.set_real = lambda refs, values: self.dll.fmi2SetReal(self.component, refs, len(refs), values)
        self.get_integer = lambda refs, values: self.dll.fmi2GetInteger(self.component, refs, len(refs), values)
        self.set_integer = lambda refs, values: self.dll.fmi2SetInteger(self.component, refs, len(refs), values)
        self.do_step = lambda t, h: self.dll.fmi2DoStep(self.component, t, h, 1)

        self._bind()

    def _bind(self) -> None:
        """The interface's own calls."""

    def free(self) -> None:
        """fmi2FreeInstance, then the binary is unloaded (a sweep loads thousands)."""
        if self.component:
            self.dll.fmi2FreeInstance(self.component)
            self.component = None
        self._log.close()
        handle, self.dll = self.dll._handle, None
        _libdl().dlclose(ctypes.c_void_p(handle))


class Model(Slave):
    """One Model Exchange instance of an unpacked FMU: the calls above but fmi2DoStep, and those an
    integrator makes. event_info holds what the last new_discrete_states() returned."""

    interface = MODEL_EXCHANGE

    def _bind(self) -> None:
        for name, arguments in _MODEL_EXCHANGE_PROTOTYPES.items():
            function = getattr(self.dll, name)
            function.argtypes, function.restype = arguments, _STATUS
        self.do_step = None
        self.event_info = fmi2EventInfo()
        dll, component = self.dll, self.component
        self.enter_event_mode = lambda: dll.fmi2EnterEventMode(component)
        self.new_discrete_states = lambda: dll.fmi2NewDiscreteStates(component, ctypes.byref(self.event_info))
        self.enter_continuous_time_mode = lambda: dll.fmi2EnterContinuousTimeMode(component)
        self.set_time = lambda t: dll.fmi2SetTime(component, t)
        self.get_states = lambda x: dll.fmi2GetContinuousStates(component, x, len(x))
        self.get_nominals = lambda x: dll.fmi2GetNominalsOfContinuousStates(component, x, len(x))


def _libdl() -> ctypes.CDLL:
    library = ctypes.CDLL(None)
    library.dlclose.argtypes = [ctypes.c_void_p]
    return library
