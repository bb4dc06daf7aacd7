"""The master's macro steps in C (fmus/common/coupling.h, build/lib/libexcavator_coupling.so): the
records, the sampled FMUs' exchanges and steps, and the exchanges and doSteps of the coupled FMUs
(the hydraulics and the mechanics) over a stretch of macro steps in one call, instead of a dozen
ctypes calls per macro step from Python."""
from __future__ import annotations

import ctypes
from functools import lru_cache
from typing import Callable, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from .project import shared_library

FUNCTIONS = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2GetRealOutputDerivatives",
             "fmi2SetRealInputDerivatives")  # by coupling_function (coupling.h)


class _Link(ctypes.Structure):
    _fields_ = [("source", ctypes.c_void_p), ("get", ctypes.c_void_p), ("source_refs", ctypes.c_void_p),
                ("target", ctypes.c_void_p), ("set", ctypes.c_void_p), ("target_refs", ctypes.c_void_p),
                ("count", ctypes.c_size_t), ("column", ctypes.c_size_t), ("lagging", ctypes.c_int),
                ("get_derivatives", ctypes.c_void_p), ("set_derivatives", ctypes.c_void_p), ("ramped", ctypes.c_int)]


class _Stage(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("first_link", ctypes.c_size_t), ("link_count", ctypes.c_size_t)]


NOT_FINITE = -1  # COUPLING_NOT_FINITE: a call gave a value that is not finite


class _Failure(ctypes.Structure):
    _fields_ = [("step", ctypes.c_long), ("status", ctypes.c_int), ("function", ctypes.c_int),
                ("stage", ctypes.c_int), ("link", ctypes.c_int), ("index", ctypes.c_int), ("value", ctypes.c_double),
                ("part", ctypes.c_int)]


COUPLED, SAMPLED, RECORD = 0, 1, 2  # coupling_part


class _Record(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("get", ctypes.c_void_p), ("refs", ctypes.c_void_p),
                ("count", ctypes.c_size_t), ("column", ctypes.c_size_t)]


class _Run(ctypes.Structure):
    _fields_ = [("stages", ctypes.c_void_p), ("stage_count", ctypes.c_size_t), ("links", ctypes.c_void_p),
                ("jacobi", ctypes.c_int), ("extrapolate", ctypes.c_int), ("weights", ctypes.c_double * 2),
                ("start_time", ctypes.c_double), ("macro_step", ctypes.c_double),
                ("history", ctypes.c_void_p), ("width", ctypes.c_size_t), ("scratch", ctypes.c_void_p),
                ("interpolate", ctypes.c_int), ("slopes", ctypes.c_void_p), ("orders", ctypes.c_void_p),
                ("sampled", ctypes.c_void_p), ("sampled_count", ctypes.c_size_t), ("sampled_links", ctypes.c_void_p),
                ("sampled_values", ctypes.c_void_p), ("sample_multiple", ctypes.c_long),
                ("records", ctypes.c_void_p), ("record_count", ctypes.c_size_t), ("record_every", ctypes.c_long),
                ("table", ctypes.c_void_p), ("table_width", ctypes.c_size_t), ("failure", _Failure)]


class FMU(Protocol):
    """What the loop needs of an FMU instance (cosim.master.Instance)."""
    component: int
    dll: ctypes.CDLL

    def check(self, function: str, status: int, time_s: float) -> None: ...

    def not_finite(self, function: str, reference: int | None, value: float, time_s: float, what: str = "") -> None: ...


class Input(Protocol):
    """One link into a stepped FMU (cosim.master.Link)."""
    source: FMU
    target: FMU
    source_refs: ctypes.Array
    target_refs: ctypes.Array
    offset: int  # its first column in the history


@lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    library = ctypes.CDLL(str(shared_library("coupling")))
    for function in (library.coupling_run_steps, library.coupling_finish):
        function.restype = ctypes.c_int
    library.coupling_run_steps.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long]
    library.coupling_finish.argtypes = [ctypes.c_void_p, ctypes.c_long]
    return library


def _address(dll: ctypes.CDLL, function: str) -> int:
    return ctypes.cast(getattr(dll, function), ctypes.c_void_p).value


class StepLoop:
    """Macro steps over the stepped FMUs, in order, each with its input links; every value given goes
    through a row of the history (one row per macro step, `offset` of each link its first column).
    lagging(link): the link's values are older than its target's step, so extrapolation applies.
    slopes (None: no interpolation): shaped like the history, the rates given to the ramped links
    (ramped(link): its source is a stepped FMU), as coupling.h describes. Besides, for the run:
    the sampled FMUs with their input links, stepped every sample_multiple macro steps, and the
    records, each an FMU and the value references of its outputs, into a row of the table (C-
    contiguous float64, the records side by side) every record_every macro steps."""

    def __init__(self, stages: Sequence[tuple[FMU, Sequence[Input]]], lagging: Callable[[Input], bool],
                 jacobi: bool, extrapolate: bool, weights: NDArray[np.float64], start_time: float,
                 macro_step: float, history: NDArray[np.float64], slopes: NDArray[np.float64] | None = None,
                 ramped: Callable[[Input], bool] = lambda link: False,
                 sampled: Sequence[tuple[FMU, Sequence[Input]]] = (), sample_multiple: int = 1,
                 records: Sequence[tuple[FMU, ctypes.Array]] = (), table: NDArray[np.float64] | None = None,
                 record_every: int = 1):
        for array in (history, slopes if slopes is not None else history):
            if not (array.flags.c_contiguous and array.dtype == np.float64 and array.shape == history.shape):
                raise ValueError("the history and the slopes must be C-contiguous float64 arrays of one shape")
        if slopes is not None and extrapolate:
            raise ValueError("interpolation and extrapolation exclude each other")
        self._history, self._slopes = history, slopes  # the C side writes into them: kept alive with the loop
        self._scratch = np.zeros(history.shape[1])
        self._orders = (ctypes.c_int * max(1, history.shape[1]))(*([1] * max(1, history.shape[1])))
        self._stage_fmus = [fmu for fmu, _ in stages]
        self._inputs = [link for _, links in stages for link in links]
        self._links = (_Link * len(self._inputs))()
        self._stages = (_Stage * len(stages))()
        index = 0
        for s, (fmu, links) in enumerate(stages):
            self._stages[s] = _Stage(fmu.component, _address(fmu.dll, "fmi2DoStep"), index, len(links))
            for link in links:
                self._links[index] = _Link(link.source.component, _address(link.source.dll, "fmi2GetReal"),
                                           ctypes.addressof(link.source_refs),
                                           link.target.component, _address(link.target.dll, "fmi2SetReal"),
                                           ctypes.addressof(link.target_refs),
                                           len(link.source_refs), link.offset, int(lagging(link)),
                                           _address(link.source.dll, "fmi2GetRealOutputDerivatives"),
                                           _address(link.target.dll, "fmi2SetRealInputDerivatives"),
                                           int(slopes is not None and ramped(link)))
                index += 1
        self._run = _Run(ctypes.addressof(self._stages), len(stages), ctypes.addressof(self._links),
                         int(jacobi), int(extrapolate), (ctypes.c_double * 2)(*weights), start_time, macro_step,
                         history.ctypes.data, history.shape[1], self._scratch.ctypes.data,
                         int(slopes is not None), slopes.ctypes.data if slopes is not None else None,
                         ctypes.addressof(self._orders))
        self._sampled_fmus = [fmu for fmu, _ in sampled]
        self._sampled_inputs = [link for _, links in sampled for link in links]
        self._sampled_values = np.zeros(max(1, sum(len(link.source_refs) for link in self._sampled_inputs)))
        self._sampled_links = (_Link * max(1, len(self._sampled_inputs)))()
        self._sampled = (_Stage * max(1, len(sampled)))()
        index = column = 0
        for s, (fmu, links) in enumerate(sampled):
            self._sampled[s] = _Stage(fmu.component, _address(fmu.dll, "fmi2DoStep"), index, len(links))
            for link in links:
                self._sampled_links[index] = _Link(link.source.component, _address(link.source.dll, "fmi2GetReal"),
                                                   ctypes.addressof(link.source_refs), link.target.component,
                                                   _address(link.target.dll, "fmi2SetReal"),
                                                   ctypes.addressof(link.target_refs), len(link.source_refs), column,
                                                   0, None, None, 0)
                index += 1
                column += len(link.source_refs)
        self._records = list(records)
        self._record_structs = (_Record * max(1, len(records)))()
        column = 0
        for r, (fmu, refs) in enumerate(records):
            self._record_structs[r] = _Record(fmu.component, _address(fmu.dll, "fmi2GetReal"), ctypes.addressof(refs),
                                              len(refs), column)
            column += len(refs)
        if records and (table is None or not (table.flags.c_contiguous and table.dtype == np.float64
                                              and table.ndim == 2 and table.shape[1] == column)):
            raise ValueError("the table must be a C-contiguous float64 array of a column per recorded value")
        self._table = table  # written by the C side: kept alive with the loop
        self._run.sampled, self._run.sampled_count = ctypes.addressof(self._sampled), len(sampled)
        self._run.sampled_links = ctypes.addressof(self._sampled_links)
        self._run.sampled_values, self._run.sample_multiple = self._sampled_values.ctypes.data, sample_multiple
        self._run.records, self._run.record_count = ctypes.addressof(self._record_structs), len(records)
        self._run.record_every = record_every
        self._run.table = table.ctypes.data if table is not None else None
        self._run.table_width = column
        self._run_address = ctypes.addressof(self._run)
        library = _library()
        self._run_steps, self._finish = library.coupling_run_steps, library.coupling_finish

    def run_steps(self, first: int, last: int) -> None:
        """Macro steps first .. last - 1 with the records and the sampled FMUs (coupling.h); a refused
        call raises through its FMU's check()."""
        if self._run_steps(self._run_address, first, last):
            self._raise()

    def finish(self, k: int) -> None:
        """The run's end at step k: its record when k is a record instant, and the coupled inputs'
        values at k into row k of the history, given to no one (the run's last row)."""
        if self._finish(self._run_address, k):
            self._raise()

    def _raise(self) -> None:
        failure = self._run.failure
        function = FUNCTIONS[failure.function]
        stage_fmus, inputs = (self._sampled_fmus, self._sampled_inputs) if failure.part == SAMPLED \
            else (self._stage_fmus, self._inputs)
        if failure.part == RECORD:
            fmu, refs = self._records[failure.link]
        elif function == "fmi2DoStep":
            fmu = stage_fmus[failure.stage]
        else:
            link = inputs[failure.link]
            fmu, refs = link.source if function.startswith("fmi2Get") else link.target, link.source_refs
        time_s = self._run.start_time + failure.step * self._run.macro_step
        if failure.status == NOT_FINITE:
            what = "the derivative of " if function == "fmi2GetRealOutputDerivatives" else ""
            fmu.not_finite(function, refs[failure.index], failure.value, time_s, what)
        fmu.check(function, failure.status, time_s)
        raise AssertionError(f"the step loop reported status {failure.status} of {function}, which is no failure")
