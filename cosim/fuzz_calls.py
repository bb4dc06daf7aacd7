"""The fuzzer's executor: every FMI 2.0 function through ctypes, one recorded operation at a time,
with the invariants checked on every call (cosim/fmi_fuzz.py runs it in child processes).

An operation is a JSON-able dict {"f": function, "i": instance slot, ...arguments}. Arguments that
depend on what happened before are relative, so that a shrunk sequence stays meaningful: a step
starts at the instance's own time plus "dt", states are set from the last ones read. An operation
whose objects do not exist (an instance slot that is empty, a state never taken) is skipped
without calling the FMU: a removed fmi2Instantiate must not turn into a call on a freed pointer.

Invariants, checked after every call (a violation raises Violation):
- the status is one of fmi2Status;
- a Real handed out with fmi2OK or fmi2Warning is finite (getters, derivatives, states, nominals,
  directional and output derivatives, fmi2GetRealStatus, nextEventTime);
- a refusal (Warning, Discard, Error, Fatal, or fmi2Instantiate's NULL) comes with a log message,
  unless the importer switched that status's category off with fmi2SetDebugLogging;
- "fingerprint" operations: every Real and Integer of an instance read back bitwise equal when
  nothing may have changed them (only other instances were called since: instances in one process
  do not disturb each other) or after fmi2SetFMUstate of a state taken there;
- a state serialized again (after deserialization, in any instance) gives the same bytes.
No call may run longer than CPU_LIMIT of CPU time (WALL_LIMIT wall-clock as a backstop for a call
that blocks): the timers' default action kills the process, which the parent reports as a hang.
"""
from __future__ import annotations

import ctypes
import functools
import json
import math
import os
import signal
import struct
from collections import Counter
from ctypes import POINTER, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fmpy import platform, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2EventInfo, defaultCallbacks
from fmpy.logging import addLoggerProxy

CPU_LIMIT = 1.0    # s of CPU per call: issue 16's bound, independent of the machine's load
WALL_LIMIT = 10.0  # s of wall-clock per call: only a call that blocks without computing gets here
TALLY_EVERY = 256
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
REFUSAL_CATEGORY = {1: "logStatusWarning", 2: "logStatusDiscard", 3: "logStatusError", 4: "logStatusError"}
MODEL_EXCHANGE, CO_SIMULATION = 0, 1

_C, _S, _D = c_void_p, c_int, c_double
_PROTOTYPES: dict[str, tuple[Any, list[Any]]] = {
    "fmi2GetTypesPlatform": (c_char_p, []),
    "fmi2GetVersion": (c_char_p, []),
    "fmi2SetDebugLogging": (_S, [_C, c_int, c_size_t, POINTER(c_char_p)]),
    "fmi2Instantiate": (_C, [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]),
    "fmi2FreeInstance": (None, [_C]),
    "fmi2SetupExperiment": (_S, [_C, c_int, _D, _D, c_int, _D]),
    "fmi2EnterInitializationMode": (_S, [_C]),
    "fmi2ExitInitializationMode": (_S, [_C]),
    "fmi2Terminate": (_S, [_C]),
    "fmi2Reset": (_S, [_C]),
    "fmi2GetReal": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(_D)]),
    "fmi2GetInteger": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetBoolean": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetString": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2SetReal": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(_D)]),
    "fmi2SetInteger": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetBoolean": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetString": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2GetFMUstate": (_S, [_C, POINTER(c_void_p)]),
    "fmi2SetFMUstate": (_S, [_C, c_void_p]),
    "fmi2FreeFMUstate": (_S, [_C, POINTER(c_void_p)]),
    "fmi2SerializedFMUstateSize": (_S, [_C, c_void_p, POINTER(c_size_t)]),
    "fmi2SerializeFMUstate": (_S, [_C, c_void_p, POINTER(c_char), c_size_t]),
    "fmi2DeSerializeFMUstate": (_S, [_C, POINTER(c_char), c_size_t, POINTER(c_void_p)]),
    "fmi2GetDirectionalDerivative": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_uint), c_size_t,
                                          POINTER(_D), POINTER(_D)]),
    "fmi2EnterEventMode": (_S, [_C]),
    "fmi2NewDiscreteStates": (_S, [_C, POINTER(fmi2EventInfo)]),
    "fmi2EnterContinuousTimeMode": (_S, [_C]),
    "fmi2CompletedIntegratorStep": (_S, [_C, c_int, POINTER(c_int), POINTER(c_int)]),
    "fmi2SetTime": (_S, [_C, _D]),
    "fmi2SetContinuousStates": (_S, [_C, POINTER(_D), c_size_t]),
    "fmi2GetEventIndicators": (_S, [_C, POINTER(_D), c_size_t]),
    "fmi2GetContinuousStates": (_S, [_C, POINTER(_D), c_size_t]),
    "fmi2GetDerivatives": (_S, [_C, POINTER(_D), c_size_t]),
    "fmi2GetNominalsOfContinuousStates": (_S, [_C, POINTER(_D), c_size_t]),
    "fmi2SetRealInputDerivatives": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int), POINTER(_D)]),
    "fmi2GetRealOutputDerivatives": (_S, [_C, POINTER(c_uint), c_size_t, POINTER(c_int), POINTER(_D)]),
    "fmi2DoStep": (_S, [_C, _D, _D, c_int]),
    "fmi2CancelStep": (_S, [_C]),
    "fmi2GetStatus": (_S, [_C, c_int, POINTER(c_int)]),
    "fmi2GetRealStatus": (_S, [_C, c_int, POINTER(_D)]),
    "fmi2GetIntegerStatus": (_S, [_C, c_int, POINTER(c_int)]),
    "fmi2GetBooleanStatus": (_S, [_C, c_int, POINTER(c_int)]),
    "fmi2GetStringStatus": (_S, [_C, c_int, POINTER(c_char_p)]),
}
FMI2_FUNCTIONS = tuple(_PROTOTYPES)


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str  # "Real" or "Integer" (the project's FMUs have no Boolean or String variables)
    causality: str
    variability: str
    start: float | None
    min: float
    max: float


@dataclass(frozen=True, eq=False)
class FmuInfo:
    """What the fuzzer needs of an FMU, from its modelDescription.xml and its unpacked directory."""
    name: str
    guid: str
    unpacked: Path
    variables: tuple[Variable, ...]
    state_vrs: tuple[int, ...]
    derivative_vrs: tuple[int, ...]
    start_time: float

    @functools.cached_property
    def reals(self) -> tuple[int, ...]:
        return tuple(v.vr for v in self.variables if v.type == "Real")

    @functools.cached_property
    def integers(self) -> tuple[int, ...]:
        return tuple(v.vr for v in self.variables if v.type == "Integer")

    def of(self, *causalities: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality in causalities)

    @property
    def binary(self) -> Path:
        return self.unpacked / "binaries" / platform / f"{self.name}{sharedLibraryExtension}"


def read_fmu(name: str, unpacked: Path) -> FmuInfo:
    md = read_model_description(str(unpacked / "modelDescription.xml"))

    def number(text: str | None, default: float) -> float:
        return float(text) if text not in (None, "") else default

    variables = tuple(Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                               number(v.start, math.nan) if v.start is not None else None,
                               number(v.min, -math.inf), number(v.max, math.inf))
                      for v in md.modelVariables)
    states = tuple(d.variable.derivative.valueReference for d in md.derivatives)
    derivatives = tuple(d.variable.valueReference for d in md.derivatives)
    start = number(md.defaultExperiment.startTime if md.defaultExperiment else None, 0.0)
    return FmuInfo(md.modelIdentifier, md.guid, unpacked, variables, states, derivatives, start)


class Violation(Exception):
    """An invariant failed: kind and function name it for shrinking, message says what."""

    def __init__(self, kind: str, function: str, message: str, detail: str = ""):
        super().__init__(f"{kind} in {function}: {message}")
        self.kind, self.function, self.message, self.detail = kind, function, message, detail


class Library:
    """One FMU's binary with every FMI 2.0 function typed."""

    def __init__(self, fmu: FmuInfo):
        self.fmu = fmu
        self.dll = ctypes.CDLL(str(fmu.binary))
        for name, (restype, argtypes) in _PROTOTYPES.items():
            function = getattr(self.dll, name)
            function.restype, function.argtypes = restype, argtypes


@dataclass
class Instance:
    library: Library
    component: int
    kind: int
    time: float
    phase: str = "instantiated"  # the generator's guess, for steering only: never checked
    categories: frozenset[str] | None = None  # None: all (as at instantiation)
    states: list[float] = field(default_factory=list)       # last fmi2GetContinuousStates
    derivatives: list[float] = field(default_factory=list)  # last fmi2GetDerivatives
    next_event: float = math.inf
    origin: str | None = None  # the fingerprint key its values must still equal (see fingerprint)


@dataclass
class State:
    pointer: c_void_p
    library: Library
    kind: int
    time: float
    phase: str
    lineage: str  # states with one lineage hold the same bytes


@dataclass
class Serialized:
    data: bytes
    lineage: str
    time: float
    phase: str


def _array(ctype: Any, values: list) -> Any:
    return (ctype * max(len(values), 1))(*values)


def _bits(values: list[float]) -> bytes:
    return struct.pack(f"{len(values)}d", *values)


class Executor:
    """Runs operations on up to `slots` instances of the given FMUs in this process, recording each
    to `record_fd` (one JSON line, written before the call, so that a crash or a hang leaves the
    operation that caused it last)."""

    def __init__(self, fmus: dict[str, FmuInfo], record_fd: int | None,
                 library: Callable[[FmuInfo], Library] = Library, limits: tuple[float, float] | None = None):
        """limits: CPU and wall-clock seconds per call (default CPU_LIMIT and WALL_LIMIT)."""
        self.fmus = fmus
        self.cpu_limit, self.wall_limit = limits if limits is not None else (CPU_LIMIT, WALL_LIMIT)
        self._open = library
        self.libraries: dict[str, Library] = {}
        self.instances: dict[int, Instance] = {}
        self.states: dict[int, State] = {}
        self.serialized: dict[int, Serialized] = {}
        self.fingerprints: dict[str, tuple[int, bytes]] = {}
        self.lineage_bytes: dict[str, bytes] = {}
        self.record_fd = record_fd
        self.counts: Counter[str] = Counter()
        self.refusals: Counter[tuple[str, str]] = Counter()
        self.skipped = 0
        self.block = 0  # which block of the generator's the operations belong to (for shrinking)
        self.operations = 0
        self.last_status = 0
        self.messages: list[tuple[int, str]] = []
        self._lineages = 0
        self._state_size = 1 << 16
        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)  # kept alive with the executor
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(ctypes.byref(self.callbacks))
        for number in (signal.SIGPROF, signal.SIGALRM):
            signal.signal(number, signal.SIG_DFL)

    def _log(self, _environment, _instance, status, _category, message) -> None:
        self.messages.append((status, message.decode(errors="replace")))

    def tally(self) -> dict[str, Any]:
        """The counts so far, JSON-able (the record holds one every TALLY_EVERY operations, so that
        a child that crashed or hung still reports most of its calls)."""
        return {"counts": dict(self.counts), "refusals": [[f, s, n] for (f, s), n in self.refusals.items()]}

    @property
    def calls(self) -> int:
        return sum(self.counts.values())

    def library(self, name: str) -> Library:
        if name not in self.libraries:
            self.libraries[name] = self._open(self.fmus[name])
        return self.libraries[name]

    # ---- one call ---------------------------------------------------------------------------------

    def _call(self, name: str, library: Library, *arguments: Any) -> Any:
        self.messages.clear()
        signal.setitimer(signal.ITIMER_PROF, self.cpu_limit)
        signal.setitimer(signal.ITIMER_REAL, self.wall_limit)
        result = getattr(library.dll, name)(*arguments)
        signal.setitimer(signal.ITIMER_PROF, 0.0)
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        self.counts[name] += 1
        return result

    def _status(self, name: str, instance: Instance | None, status: int) -> int:
        if not 0 <= status < len(STATUS):
            raise Violation("bad status", name, f"returned {status}, not an fmi2Status")
        self.last_status = status
        if status == 0:
            return status
        self.refusals[(name, STATUS[status])] += 1
        wanted = instance is None or instance.categories is None or REFUSAL_CATEGORY.get(status) in instance.categories
        if wanted and not any(s >= 1 and text.strip() for s, text in self.messages):
            raise Violation("unlogged refusal", name, f"returned fmi2{STATUS[status]} without a log message")
        return status

    def _finite(self, name: str, status: int, values: Any, vrs: list[int] | None, instance: Instance,
                what: str = "") -> None:
        if status > 1 or all(map(math.isfinite, values)):
            return
        for k, value in enumerate(values):
            if not math.isfinite(value):
                fmu = instance.library.fmu
                label = what or (next(v.name for v in fmu.variables if v.vr == vrs[k]) if vrs else f"[{k}]")
                raise Violation("non-finite with OK", name,
                                f"{fmu.name}: {label} = {value} at t = {instance.time!r} with fmi2{STATUS[status]}",
                                label)

    # ---- operations --------------------------------------------------------------------------------

    def run(self, op: dict[str, Any]) -> int | None:
        """Run one operation; its status, or None if it was skipped."""
        handler: Callable[..., int | None] = getattr(self, "_" + op["f"])
        instance = self.instances.get(op.get("i", -1))
        needs_instance = op["f"] not in ("fmi2Instantiate", "fmi2GetTypesPlatform", "fmi2GetVersion")
        if needs_instance and instance is None or op["f"] == "fmi2Instantiate" and op["i"] in self.instances:
            self.skipped += 1
            return None
        if self.record_fd is not None:
            if self.operations % TALLY_EVERY == 0:
                os.write(self.record_fd, (json.dumps({"tally": self.tally()}) + "\n").encode())
            record = {"op": op, "at": instance.time if instance else None, "block": self.block}
            os.write(self.record_fd, (json.dumps(record) + "\n").encode())
        self.operations += 1
        if instance is not None and op["f"] not in ("fingerprint", "fmi2GetFMUstate", "fmi2SetFMUstate"):
            instance.origin = None
        return handler(op, instance) if needs_instance else handler(op)

    def replay(self, ops: list[dict[str, Any]], blocks: list[int] | None = None) -> None:
        """The operations in order, each recorded with its block (0 without blocks)."""
        for k, op in enumerate(ops):
            self.block = blocks[k] if blocks is not None else 0
            self.run(op)

    def free_all(self) -> None:
        for slot in list(self.instances):
            self.run({"f": "fmi2FreeInstance", "i": slot})

    def _fmi2GetTypesPlatform(self, op: dict) -> int:
        library = self.library(op["fmu"])
        text = self._call("fmi2GetTypesPlatform", library)
        if text != b"default":
            raise Violation("bad answer", "fmi2GetTypesPlatform", f"{text!r}, not b'default'")
        return 0

    def _fmi2GetVersion(self, op: dict) -> int:
        text = self._call("fmi2GetVersion", self.library(op["fmu"]))
        if text != b"2.0":
            raise Violation("bad answer", "fmi2GetVersion", f"{text!r}, not b'2.0'")
        return 0

    def _fmi2Instantiate(self, op: dict) -> int:
        library = self.library(op["fmu"])
        fmu = library.fmu
        guid = {"ok": fmu.guid.encode(), "bad": b"{00000000-0000-0000-0000-000000000000}", "null": None}[op["guid"]]
        resources = {"ok": (fmu.unpacked / "resources").resolve().as_uri().encode(),
                     "bad": b"file:///nonexistent/resources", "null": None}[op["resources"]]
        name = op["name"].encode()
        component = self._call("fmi2Instantiate", library, name, op["kind"], guid, resources,
                               ctypes.addressof(self.callbacks), 0, op["logging"])
        if not component:
            self.refusals[("fmi2Instantiate", "NULL")] += 1
            self.last_status = 3
            if not any(text.strip() for _, text in self.messages):
                raise Violation("unlogged refusal", "fmi2Instantiate", "returned NULL without a log message")
            return 3
        self.instances[op["i"]] = Instance(library, component, op["kind"], fmu.start_time)
        self.last_status = 0
        return 0

    def _fmi2FreeInstance(self, op: dict, instance: Instance) -> int:
        self._call("fmi2FreeInstance", instance.library, instance.component)
        del self.instances[op["i"]]
        self.last_status = 0
        return 0

    def _simple(self, name: str, instance: Instance, *arguments: Any) -> int:
        return self._status(name, instance, self._call(name, instance.library, instance.component, *arguments))

    def _fmi2SetDebugLogging(self, op: dict, instance: Instance) -> int:
        names = op["categories"]
        status = self._simple("fmi2SetDebugLogging", instance, op["on"], len(names),
                              _array(c_char_p, [n.encode() for n in names]))
        if status == 0:
            instance.categories = None if not names or "logAll" in names else frozenset(names)
        return status

    def _fmi2SetupExperiment(self, op: dict, instance: Instance) -> int:
        tolerance, stop = op.get("tolerance"), op.get("stop")
        status = self._simple("fmi2SetupExperiment", instance, tolerance is not None,
                              0.0 if tolerance is None else tolerance, op["start"], stop is not None,
                              0.0 if stop is None else stop)
        if status == 0:
            instance.time = op["start"]
        return status

    def _fmi2EnterInitializationMode(self, op: dict, instance: Instance) -> int:
        return self._phase(instance, self._simple("fmi2EnterInitializationMode", instance), "init")

    def _fmi2ExitInitializationMode(self, op: dict, instance: Instance) -> int:
        running = "step" if instance.kind == CO_SIMULATION else "event"
        return self._phase(instance, self._simple("fmi2ExitInitializationMode", instance), running)

    def _fmi2Terminate(self, op: dict, instance: Instance) -> int:
        return self._phase(instance, self._simple("fmi2Terminate", instance), "terminated")

    def _fmi2Reset(self, op: dict, instance: Instance) -> int:
        status = self._phase(instance, self._simple("fmi2Reset", instance), "instantiated")
        if status == 0:
            instance.time, instance.next_event = instance.library.fmu.start_time, math.inf
        return status

    def _fmi2EnterEventMode(self, op: dict, instance: Instance) -> int:
        return self._phase(instance, self._simple("fmi2EnterEventMode", instance), "event")

    def _fmi2EnterContinuousTimeMode(self, op: dict, instance: Instance) -> int:
        return self._phase(instance, self._simple("fmi2EnterContinuousTimeMode", instance), "continuous")

    def _fmi2CancelStep(self, op: dict, instance: Instance) -> int:
        return self._phase(instance, self._simple("fmi2CancelStep", instance), instance.phase)

    @staticmethod
    def _phase(instance: Instance, status: int, after: str) -> int:
        instance.phase = after if status <= 1 else "error" if status >= 3 else instance.phase
        return status

    def _vrs(self, op: dict, instance: Instance, kind: str) -> list[int]:
        vrs = op["vrs"]
        fmu = instance.library.fmu
        return list(fmu.reals if kind == "Real" else fmu.integers) if vrs == "all" else vrs

    def _fmi2GetReal(self, op: dict, instance: Instance) -> int:
        vrs = self._vrs(op, instance, "Real")
        values = (c_double * max(len(vrs), 1))()
        status = self._phase(instance, self._simple("fmi2GetReal", instance, _array(c_uint, vrs), len(vrs), values),
                             instance.phase)
        self._finite("fmi2GetReal", status, values[:len(vrs)], vrs, instance)
        return status

    def _get_other(self, name: str, ctype: Any, op: dict, instance: Instance) -> int:
        vrs = self._vrs(op, instance, "Integer")
        values = (ctype * max(len(vrs), 1))()
        return self._phase(instance, self._simple(name, instance, _array(c_uint, vrs), len(vrs), values), instance.phase)

    def _fmi2GetInteger(self, op: dict, instance: Instance) -> int:
        return self._get_other("fmi2GetInteger", c_int, op, instance)

    def _fmi2GetBoolean(self, op: dict, instance: Instance) -> int:
        return self._get_other("fmi2GetBoolean", c_int, op, instance)

    def _fmi2GetString(self, op: dict, instance: Instance) -> int:
        return self._get_other("fmi2GetString", c_char_p, op, instance)

    def _set(self, name: str, ctype: Any, op: dict, instance: Instance) -> int:
        values = [v.encode() if isinstance(v, str) else v for v in op["values"]]
        status = self._simple(name, instance, _array(c_uint, op["vrs"]), len(op["vrs"]), _array(ctype, values))
        return self._phase(instance, status, instance.phase)

    def _fmi2SetReal(self, op: dict, instance: Instance) -> int:
        return self._set("fmi2SetReal", c_double, op, instance)

    def _fmi2SetInteger(self, op: dict, instance: Instance) -> int:
        return self._set("fmi2SetInteger", c_int, op, instance)

    def _fmi2SetBoolean(self, op: dict, instance: Instance) -> int:
        return self._set("fmi2SetBoolean", c_int, op, instance)

    def _fmi2SetString(self, op: dict, instance: Instance) -> int:
        return self._set("fmi2SetString", c_char_p, op, instance)

    # ---- FMU states ---------------------------------------------------------------------------------

    def _lineage(self) -> str:
        self._lineages += 1
        return f"L{self._lineages}"

    def _fmi2GetFMUstate(self, op: dict, instance: Instance) -> int:
        old = self.states.get(op["s"])
        reuse = old is not None and old.library is instance.library and old.kind == instance.kind
        pointer = c_void_p(old.pointer.value if reuse else None)
        status = self._simple("fmi2GetFMUstate", instance, ctypes.byref(pointer))
        if status <= 1:
            lineage = self._lineage()
            self.states[op["s"]] = State(pointer, instance.library, instance.kind, instance.time, instance.phase, lineage)
            instance.origin = lineage
        else:
            instance.origin, instance.phase = None, "error"
        return status

    def _fmi2SetFMUstate(self, op: dict, instance: Instance) -> int:
        if "raw" in op:  # the serialized bytes passed as a state, as a confused importer would
            serialized = self.serialized.get(op["raw"])
            if serialized is None:
                return 0
            buffer = ctypes.create_string_buffer(serialized.data, max(len(serialized.data), self._state_size))
            status = self._simple("fmi2SetFMUstate", instance, ctypes.cast(buffer, c_void_p))
            instance.origin = None
            return self._phase(instance, status, "unknown")
        state = self.states.get(op["s"])
        if state is None:
            instance.origin = None
            return 0
        status = self._simple("fmi2SetFMUstate", instance, state.pointer)
        if status <= 1:
            instance.time, instance.phase, instance.origin = state.time, state.phase, state.lineage
        else:
            instance.origin, instance.phase = None, "error"
        return status

    def _fmi2FreeFMUstate(self, op: dict, instance: Instance) -> int:
        state = self.states.get(op["s"])
        if state is None:
            return 0
        status = self._simple("fmi2FreeFMUstate", instance, ctypes.byref(state.pointer))
        if status <= 1:
            del self.states[op["s"]]
        return self._phase(instance, status, instance.phase)

    def _fmi2SerializedFMUstateSize(self, op: dict, instance: Instance) -> int:
        state = self.states.get(op["s"])
        if state is None:
            return 0
        size = c_size_t(0)
        status = self._simple("fmi2SerializedFMUstateSize", instance, state.pointer, ctypes.byref(size))
        if status <= 1:
            self._state_size = max(self._state_size, size.value)
        return self._phase(instance, status, instance.phase)

    def _fmi2SerializeFMUstate(self, op: dict, instance: Instance) -> int:
        """Size, then the bytes, as an importer serializes ("short": a buffer one byte too small)."""
        state = self.states.get(op["s"])
        if state is None:
            return 0
        size = c_size_t(0)
        status = self._simple("fmi2SerializedFMUstateSize", instance, state.pointer, ctypes.byref(size))
        if status > 1:
            return self._phase(instance, status, instance.phase)
        self._state_size = max(self._state_size, size.value)
        n = size.value - 1 if op.get("short") else size.value
        buffer = ctypes.create_string_buffer(max(n, 1))
        status = self._simple("fmi2SerializeFMUstate", instance, state.pointer, buffer, n)
        if status <= 1:
            data = buffer.raw[:n]
            if self.lineage_bytes.setdefault(state.lineage, data) != data:
                raise Violation("state round trip", "fmi2SerializeFMUstate",
                                f"a state of lineage {state.lineage} serialized to other bytes than before")
            self.serialized[op["b"]] = Serialized(data, state.lineage, state.time, state.phase)
        return self._phase(instance, status, instance.phase)

    def _fmi2DeSerializeFMUstate(self, op: dict, instance: Instance) -> int:
        serialized = self.serialized.get(op["b"])
        if serialized is None:
            return 0
        data = corrupt(serialized.data, op.get("corrupt"))
        lineage = self._lineage() if op.get("corrupt") else serialized.lineage
        old = self.states.get(op["s"])
        reuse = old is not None and old.library is instance.library and old.kind == instance.kind
        pointer = c_void_p(old.pointer.value if reuse else None)
        buffer = ctypes.create_string_buffer(data, max(len(data), 1))
        status = self._simple("fmi2DeSerializeFMUstate", instance, buffer, len(data), ctypes.byref(pointer))
        if status <= 1:
            self.states[op["s"]] = State(pointer, instance.library, instance.kind, serialized.time, serialized.phase,
                                         lineage)
        return self._phase(instance, status, instance.phase)

    def _fingerprint(self, op: dict, instance: Instance) -> int:
        """Every Real and Integer of the instance, bitwise: equal to the values recorded under the
        same key if the instance's values must not have changed since (instance.origin)."""
        fmu = instance.library.fmu
        reals, integers = list(fmu.reals), list(fmu.integers)
        real_values = (c_double * max(len(reals), 1))()
        int_values = (c_int * max(len(integers), 1))()
        status = max(self._simple("fmi2GetReal", instance, _array(c_uint, reals), len(reals), real_values),
                     self._simple("fmi2GetInteger", instance, _array(c_uint, integers), len(integers), int_values))
        self._finite("fmi2GetReal", status, real_values[:len(reals)], reals, instance)
        key = op.get("key") or instance.origin
        observed = (status, _bits(real_values[:len(reals)]) + struct.pack(f"{len(integers)}i", *int_values[:len(integers)]))
        if status > 1:  # refused: the instance is in the error phase now, its values no measure
            instance.origin = None
        elif key is not None and instance.origin == key and key in self.fingerprints:
            before = self.fingerprints[key]
            if before != observed:
                raise Violation("values changed", "fingerprint", self._difference(fmu, key, before, observed))
        elif key is not None:
            self.fingerprints[key] = observed
            instance.origin = key
        return self._phase(instance, status, instance.phase)

    @staticmethod
    def _difference(fmu: FmuInfo, key: str, before: tuple[int, bytes], after: tuple[int, bytes]) -> str:
        if before[0] != after[0]:
            return f"{fmu.name} ({key}): the getters returned fmi2{STATUS[before[0]]}, now fmi2{STATUS[after[0]]}"
        reals = fmu.reals
        for k, vr in enumerate(reals):
            a, b = before[1][8 * k:8 * k + 8], after[1][8 * k:8 * k + 8]
            if a != b:
                name = next(v.name for v in fmu.variables if v.vr == vr)
                return (f"{fmu.name} ({key}): {name} was {struct.unpack('d', a)[0]!r}, "
                        f"now {struct.unpack('d', b)[0]!r}")
        return f"{fmu.name} ({key}): an Integer differs"

    # ---- directional and time derivatives -----------------------------------------------------------

    def _fmi2GetDirectionalDerivative(self, op: dict, instance: Instance) -> int:
        unknowns, knowns, seed = op["unknowns"], op["knowns"], op["seed"]
        result = (c_double * max(len(unknowns), 1))()
        status = self._simple("fmi2GetDirectionalDerivative", instance, _array(c_uint, unknowns), len(unknowns),
                              _array(c_uint, knowns), len(knowns), _array(c_double, seed), result)
        self._finite("fmi2GetDirectionalDerivative", status, result[:len(unknowns)], unknowns, instance)
        return self._phase(instance, status, instance.phase)

    def _fmi2SetRealInputDerivatives(self, op: dict, instance: Instance) -> int:
        status = self._simple("fmi2SetRealInputDerivatives", instance, _array(c_uint, op["vrs"]), len(op["vrs"]),
                              _array(c_int, op["orders"]), _array(c_double, op["values"]))
        return self._phase(instance, status, instance.phase)

    def _fmi2GetRealOutputDerivatives(self, op: dict, instance: Instance) -> int:
        vrs = op["vrs"]
        values = (c_double * max(len(vrs), 1))()
        status = self._simple("fmi2GetRealOutputDerivatives", instance, _array(c_uint, vrs), len(vrs),
                              _array(c_int, op["orders"]), values)
        self._finite("fmi2GetRealOutputDerivatives", status, values[:len(vrs)], vrs, instance)
        return self._phase(instance, status, instance.phase)

    # ---- Co-Simulation ------------------------------------------------------------------------------

    def _fmi2DoStep(self, op: dict, instance: Instance) -> int:
        t = instance.time + op["dt"]
        status = self._simple("fmi2DoStep", instance, t, op["h"], op.get("no_prior", 1))
        if status <= 1:
            instance.time = t + op["h"]
        return self._phase(instance, status, "step" if status <= 1 else "failed" if status == 2 else "error")

    def _status_getter(self, name: str, ctype: Any, op: dict, instance: Instance) -> int:
        value = ctype()
        status = self._simple(name, instance, op["kind"], ctypes.byref(value))
        if name == "fmi2GetRealStatus":
            self._finite(name, status, [value.value], None, instance, "fmi2LastSuccessfulTime")
        return self._phase(instance, status, instance.phase)

    def _fmi2GetStatus(self, op: dict, instance: Instance) -> int:
        return self._status_getter("fmi2GetStatus", c_int, op, instance)

    def _fmi2GetRealStatus(self, op: dict, instance: Instance) -> int:
        return self._status_getter("fmi2GetRealStatus", c_double, op, instance)

    def _fmi2GetIntegerStatus(self, op: dict, instance: Instance) -> int:
        return self._status_getter("fmi2GetIntegerStatus", c_int, op, instance)

    def _fmi2GetBooleanStatus(self, op: dict, instance: Instance) -> int:
        return self._status_getter("fmi2GetBooleanStatus", c_int, op, instance)

    def _fmi2GetStringStatus(self, op: dict, instance: Instance) -> int:
        return self._status_getter("fmi2GetStringStatus", c_char_p, op, instance)

    # ---- Model Exchange -----------------------------------------------------------------------------

    def _fmi2NewDiscreteStates(self, op: dict, instance: Instance) -> int:
        info = fmi2EventInfo()
        status = self._simple("fmi2NewDiscreteStates", instance, ctypes.byref(info))
        if status <= 1 and info.nextEventTimeDefined:
            self._finite("fmi2NewDiscreteStates", status, [info.nextEventTime], None, instance, "nextEventTime")
        if status <= 1:
            instance.next_event = info.nextEventTime if info.nextEventTimeDefined else math.inf
        return self._phase(instance, status, instance.phase)

    def _fmi2CompletedIntegratorStep(self, op: dict, instance: Instance) -> int:
        event, terminate = c_int(0), c_int(0)
        status = self._simple("fmi2CompletedIntegratorStep", instance, op.get("no_prior", 1), ctypes.byref(event),
                              ctypes.byref(terminate))
        return self._phase(instance, status, instance.phase)

    def _fmi2SetTime(self, op: dict, instance: Instance) -> int:
        t = instance.time + op["dt"]
        status = self._simple("fmi2SetTime", instance, t)
        if status <= 1:
            instance.time = t
        return self._phase(instance, status, instance.phase)

    def _vector(self, name: str, op: dict, instance: Instance) -> tuple[int, Any, int]:
        n = len(instance.library.fmu.state_vrs) + op.get("n", 0)
        values = (c_double * max(n, 1))()
        status = self._simple(name, instance, values, n)
        return status, values[:max(n, 0)], n

    def _fmi2GetContinuousStates(self, op: dict, instance: Instance) -> int:
        status, values, _ = self._vector("fmi2GetContinuousStates", op, instance)
        self._finite("fmi2GetContinuousStates", status, values, list(instance.library.fmu.state_vrs), instance)
        if status <= 1 and op.get("n", 0) == 0:
            instance.states = list(values)
        return self._phase(instance, status, instance.phase)

    def _fmi2GetDerivatives(self, op: dict, instance: Instance) -> int:
        status, values, _ = self._vector("fmi2GetDerivatives", op, instance)
        self._finite("fmi2GetDerivatives", status, values, list(instance.library.fmu.derivative_vrs), instance)
        if status <= 1 and op.get("n", 0) == 0:
            instance.derivatives = list(values)
        return self._phase(instance, status, instance.phase)

    def _fmi2GetNominalsOfContinuousStates(self, op: dict, instance: Instance) -> int:
        status, values, _ = self._vector("fmi2GetNominalsOfContinuousStates", op, instance)
        self._finite("fmi2GetNominalsOfContinuousStates", status, values, list(instance.library.fmu.state_vrs),
                     instance)
        return self._phase(instance, status, instance.phase)

    def _fmi2GetEventIndicators(self, op: dict, instance: Instance) -> int:
        n = op.get("n", 0)
        values = (c_double * max(n, 1))()
        status = self._simple("fmi2GetEventIndicators", instance, values, n)
        self._finite("fmi2GetEventIndicators", status, values[:n], None, instance, "event indicator")
        return self._phase(instance, status, instance.phase)

    def _fmi2SetContinuousStates(self, op: dict, instance: Instance) -> int:
        """x: the last states read, moved by h times the last derivatives read ("euler"), or with
        entry k replaced by v ("replace")."""
        nx = len(instance.library.fmu.state_vrs)
        x = (instance.states + [0.0] * nx)[:nx]
        if op["x"] == "euler":
            dx = (instance.derivatives + [0.0] * nx)[:nx]
            x = [a + op["h"] * b for a, b in zip(x, dx)]
        elif nx > 0:
            x[op["k"] % nx] = op["v"]
        n = nx + op.get("n", 0)
        status = self._simple("fmi2SetContinuousStates", instance, _array(c_double, x + [0.0] * max(n - nx, 0)), n)
        if status <= 1 and n == nx:
            instance.states = x
        return self._phase(instance, status, instance.phase)


def corrupt(data: bytes, how: dict[str, Any] | None) -> bytes:
    """A serialized state spoilt as an importer's bug or a damaged file would: bits flipped at an
    offset, cut short, extended, or overwritten with zeros from an offset on."""
    if not how:
        return data
    offset = how.get("offset", 0) % max(len(data), 1)
    if how["kind"] == "flip":
        return data[:offset] + bytes([data[offset] ^ (how.get("mask", 1) & 0xFF or 1)]) + data[offset + 1:]
    if how["kind"] == "truncate":
        return data[:offset]
    if how["kind"] == "extend":
        return data + bytes(how.get("extra", 8))
    return data[:offset] + bytes(len(data) - offset)
