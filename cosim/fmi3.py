"""A thin FMI 3.0 Co-Simulation binding of the project's own (ctypes), with the interface of
cosim.fmi2.Slave, so that the master runs FMI 3.0 FMUs as it runs FMI 2.0 ones. The set-up calls
are here; the step loop (cosim.coupling, in C) makes its FMI 2.0 calls on an adapter
(fmus/common/fmi3_adapter.c): its struct, holding the instance and the FMU's fmi3 functions, is
the `component`, and its functions stand in for the FMU's fmi2 ones in `dll`."""
from __future__ import annotations

import ctypes
import os
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Callable

from fmpy import platform_tuple, sharedLibraryExtension

from .fmi2 import CO_SIMULATION, InstantiationError, _libdl
from .project import shared_library

_INSTANCE = ctypes.c_void_p
_STATUS = ctypes.c_int
_REFS = ctypes.POINTER(ctypes.c_uint)
_LOG_MESSAGE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_PROTOTYPES: dict[str, list] = {
    "fmi3EnterInitializationMode": [_INSTANCE, ctypes.c_bool, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                                    ctypes.c_double],
    "fmi3ExitInitializationMode": [_INSTANCE],
    "fmi3Terminate": [_INSTANCE],
    "fmi3GetFloat64": [_INSTANCE, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t],
    "fmi3SetFloat64": [_INSTANCE, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t],
    "fmi3GetInt32": [_INSTANCE, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_int32), ctypes.c_size_t],
    "fmi3SetInt32": [_INSTANCE, _REFS, ctypes.c_size_t, ctypes.POINTER(ctypes.c_int32), ctypes.c_size_t],
}
# the adapter's stand-ins for the step loop's fmi2 calls (coupling.h)
_STAND_INS = {"fmi2GetReal": "fmi3_adapter_get_real", "fmi2SetReal": "fmi3_adapter_set_real",
              "fmi2DoStep": "fmi3_adapter_do_step",
              "fmi2GetRealOutputDerivatives": "fmi3_adapter_get_output_derivatives",
              "fmi2SetRealInputDerivatives": "fmi3_adapter_set_input_derivatives"}


class _Adapter(ctypes.Structure):  # fmi3_adapter (fmi3_adapter.c)
    _fields_ = [("instance", ctypes.c_void_p), ("get_float64", ctypes.c_void_p), ("set_float64", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get_output_derivatives", ctypes.c_void_p)]


@lru_cache(maxsize=1)
def _adapter_library() -> ctypes.CDLL:
    library = ctypes.CDLL(str(shared_library("fmi3_adapter")))
    library.fmi3_adapter_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    library.fmi3_adapter_do_step.restype = _STATUS
    return library


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


class Slave3:
    """One FMI 3.0 Co-Simulation instance of an unpacked FMU (binaries/x86_64-linux): without event
    mode, early return or intermediate update. logger(status, message) receives its log."""

    interface = CO_SIMULATION

    def __init__(self, unpacked: Path, identifier: str, token: str, instance_name: str,
                 logger: Callable[[int, str], None]):
        binary = Path(unpacked) / "binaries" / platform_tuple / f"{identifier}{sharedLibraryExtension}"
        self._fmu = ctypes.CDLL(str(binary))
        for name, arguments in _PROTOTYPES.items():
            function = getattr(self._fmu, name)
            function.argtypes, function.restype = arguments, _STATUS
        instantiate = self._fmu.fmi3InstantiateCoSimulation
        instantiate.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool,
                                ctypes.c_bool, ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                _LOG_MESSAGE, ctypes.c_void_p]
        instantiate.restype = _INSTANCE
        self._fmu.fmi3FreeInstance.argtypes, self._fmu.fmi3FreeInstance.restype = [_INSTANCE], None
        self._log_message = _LOG_MESSAGE(
            lambda _environment, status, _category, message: logger(status, message.decode(errors="replace")))
        resources = str((Path(unpacked) / "resources").resolve()) + os.sep
        self.instance = instantiate(instance_name.encode(), token.encode(), resources.encode(), False, False, False,
                                    False, None, 0, None, self._log_message, None)
        if not self.instance:
            raise InstantiationError(f"{instance_name}: fmi3InstantiateCoSimulation of {binary.name} failed")
        fmu, instance = self._fmu, self.instance
        self._adapter = _Adapter(instance, _address(fmu.fmi3GetFloat64), _address(fmu.fmi3SetFloat64),
                                 _address(fmu.fmi3DoStep), _address(fmu.fmi3GetOutputDerivatives))
        self.component = ctypes.addressof(self._adapter)
        library = _adapter_library()
        self.dll = SimpleNamespace(**{fmi2: getattr(library, stand_in) for fmi2, stand_in in _STAND_INS.items()})
        self._start = 0.0

        def setup_experiment(start: float) -> int:  # FMI 3.0 takes the start in fmi3EnterInitializationMode
            self._start = start
            return 0

        self.setup_experiment = setup_experiment
        self.enter_initialization = lambda: fmu.fmi3EnterInitializationMode(instance, False, 0.0, self._start,
                                                                            False, 0.0)
        self.exit_initialization = lambda: fmu.fmi3ExitInitializationMode(instance)
        self.terminate = lambda: fmu.fmi3Terminate(instance)
        self.get_real = lambda refs, values: fmu.fmi3GetFloat64(instance, refs, len(refs), values, len(refs))
        self.set_real = lambda refs, values: fmu.fmi3SetFloat64(instance, refs, len(refs), values, len(refs))
        self.get_integer = lambda refs, values: fmu.fmi3GetInt32(instance, refs, len(refs), values, len(refs))
        self.set_integer = lambda refs, values: fmu.fmi3SetInt32(instance, refs, len(refs), values, len(refs))
        self.do_step = lambda t, h: library.fmi3_adapter_do_step(self.component, t, h, 1)

    def free(self) -> None:
        """fmi3FreeInstance, then the binary is unloaded."""
        if self.instance:
            self._fmu.fmi3FreeInstance(self.instance)
            self.instance = None
        handle, self._fmu = self._fmu._handle, None
        _libdl().dlclose(ctypes.c_void_p(handle))
