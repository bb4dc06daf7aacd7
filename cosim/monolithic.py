"""The monolithic reference (`algorithm = "monolithic"` in a scenario's [run]): the coupled
components' Model Exchange FMUs integrated as one ODE by CVODE (scikits.odes: BDF, Newton, the
Newton systems by GMRES preconditioned with the Newton matrix's own LU), every connection among
them exact at every evaluation; the sampled components exactly as
in the co-simulation (cosim.master), their outputs held between samples. Same set-up, same start
(the FMUs' own, propagated in Initialization Mode), same records: what is left between the two is
the co-simulation's coupling error.

FMI 2.0 Model Exchange as the standard asks: after initialization and at every event (each sample
instant, where the held inputs change, and each time event an FMU announces) the FMUs go through
Event Mode (fmi2EnterEventMode, the new inputs, fmi2NewDiscreteStates until nothing more is
needed, fmi2EnterContinuousTimeMode) and CVODE restarts from the states they report; after every
accepted CVODE step each FMU gets fmi2CompletedIntegratorStep, and an FMU that asks for an event
there gets one at that instant. FMUs with event indicators (state events) are refused: none of the
project's has any, and a reference that located them would need CVODE's root finding here.

The right-hand side and the Jacobian's difference quotients run in C (fmus/common/monolithic.h):
one ctypes call per evaluation. The Newton systems (I - gamma J) x = r go to GMRES, preconditioned
by the LU of that very matrix (made in C whenever CVODE would have factorized its dense one), with
J v from the same J: one iteration solves them, as a dense solve would, and the Jacobian stays in
C. With CVODE's dense solver scikits.odes copies every Jacobian into CVODE element by element
through Python indexing: about a seventh of the dig cycle's time in a profile (perf), beside the
dense LU and solves (a third). The solver's counts and the cost of an evaluation are returned in
RunResult.integrator.
"""
from __future__ import annotations

import collections
import ctypes
import time
from functools import lru_cache
from typing import Callable

import numpy as np

from .master import CoSimulation, CoSimulationError, Instance, Records, RunResult
from .project import shared_library

ALGORITHM = "monolithic"
FUNCTIONS = ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetReal", "fmi2SetReal", "fmi2GetDerivatives",
             "fmi2CompletedIntegratorStep", "fmi2GetDirectionalDerivative")  # by monolithic_function (monolithic.h)
ABSOLUTE_TOLERANCE_PER_NOMINAL = 1.0  # atol_i = rtol * nominal_i: the error control relative to each state's scale
MAX_EVENT_ITERATIONS = 100


class _Stage(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("set_time", ctypes.c_void_p), ("set_states", ctypes.c_void_p),
                ("get_derivatives", ctypes.c_void_p), ("completed_step", ctypes.c_void_p),
                ("directional", ctypes.c_void_p), ("state_refs", ctypes.c_void_p), ("derivative_refs", ctypes.c_void_p),
                ("first_state", ctypes.c_size_t), ("state_count", ctypes.c_size_t),
                ("first_link", ctypes.c_size_t), ("link_count", ctypes.c_size_t)]


class _Link(ctypes.Structure):
    _fields_ = [("source", ctypes.c_void_p), ("get", ctypes.c_void_p), ("source_refs", ctypes.c_void_p),
                ("target", ctypes.c_void_p), ("set", ctypes.c_void_p), ("target_refs", ctypes.c_void_p),
                ("count", ctypes.c_size_t), ("offset", ctypes.c_size_t)]


NOT_FINITE = -1  # MONOLITHIC_NOT_FINITE: a call gave a value that is not finite (not recoverable)


class _Failure(ctypes.Structure):
    _fields_ = [("time", ctypes.c_double), ("status", ctypes.c_int), ("function", ctypes.c_int),
                ("stage", ctypes.c_int), ("link", ctypes.c_int), ("index", ctypes.c_int), ("value", ctypes.c_double)]


class _System(ctypes.Structure):
    _fields_ = [("stages", ctypes.c_void_p), ("stage_count", ctypes.c_size_t), ("links", ctypes.c_void_p),
                ("values", ctypes.c_void_p), ("state_count", ctypes.c_size_t),
                ("segment_start", ctypes.c_double), ("segment_length", ctypes.c_double),
                ("evaluations", ctypes.c_long), ("failure", _Failure)]


@lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    library = ctypes.CDLL(str(shared_library("monolithic")))
    pointer = ctypes.c_void_p
    library.monolithic_set_point.argtypes = [pointer, ctypes.c_double, pointer]
    library.monolithic_rates.argtypes = [pointer, ctypes.c_double, pointer, pointer]
    library.monolithic_jacobian.argtypes = [pointer, ctypes.c_double, pointer, pointer, pointer, pointer, pointer]
    library.monolithic_jacobian_exact.argtypes = [pointer, ctypes.c_double, pointer, pointer, pointer]
    library.monolithic_completed_step.argtypes = [pointer, ctypes.c_double, pointer, pointer, pointer]
    for function in (library.monolithic_set_point, library.monolithic_rates, library.monolithic_jacobian,
                     library.monolithic_jacobian_exact, library.monolithic_completed_step):
        function.restype = ctypes.c_int
    library.monolithic_newton_factor.argtypes = [ctypes.c_size_t, pointer, ctypes.c_double, pointer, pointer]
    library.monolithic_newton_factor.restype = ctypes.c_int
    library.monolithic_newton_solve.argtypes = [ctypes.c_size_t, pointer, pointer, pointer, pointer]
    library.monolithic_newton_solve.restype = None
    library.monolithic_jacobian_times.argtypes = [ctypes.c_size_t, pointer, pointer, pointer]
    library.monolithic_jacobian_times.restype = None
    return library


def _address(dll: ctypes.CDLL, function: str) -> int:
    return ctypes.cast(getattr(dll, function), ctypes.c_void_p).value


def _data(array: np.ndarray) -> int:
    return array.__array_interface__["data"][0]


class Monolithic(CoSimulation):
    """The reference: set up as the co-simulation (cosim.master.CoSimulation), then run()."""

    model_exchange = True
    algorithms = (ALGORITHM,)
    complete_every_step = False  # call fmi2CompletedIntegratorStep also where no FMU needs it

    def run(self, progress: Callable[[float], None] | None = None) -> RunResult:
        # here: a co-simulation run needs the ALGORITHM name alone, not CVODE
        from scikits.odes.sundials.cvode import CVODE, StatusEnum

        settings, plan = self.settings, self.plan
        h = settings.macro_step
        t0, t_end = float(plan.time[0]), float(plan.time[-1])
        steps = int(round((t_end - t0) / h))
        every = max(1, int(round(settings.output_interval / h)))
        multiple = self.sample_multiple
        coupled = [self.instances[name] for name in self.system.coupled]
        for instance in coupled:
            if instance.description.numberOfEventIndicators:
                raise CoSimulationError(instance.name, "fmi2GetEventIndicators", t0, 3, [
                    f"{instance.description.numberOfEventIndicators} event indicators: the monolithic reference "
                    "does not locate state events"])
        self._check_no_feedthrough()
        sampled = [self.instances[name] for name in self.system.sampled]
        sampled_inputs = [link for name in self.system.sampled for link in self._links[name]]
        held_inputs = [link for name in self.system.coupled for link in self._links[name]
                       if link.source.name not in self.system.coupled]
        records = Records(self.instances, self.system.components, steps // every + 1)

        system = _CoupledODE(coupled, self._links)
        y = system.enter_continuous_time(t0)  # after initialization: Event Mode first
        next_event = system.next_event_time
        rtol = settings.tolerance
        atol = rtol * ABSOLUTE_TOLERANCE_PER_NOMINAL * system.nominals
        # fmi2CompletedIntegratorStep after every step for FMUs that need it: then CVODE returns
        # after each step; else it runs to the segment's end in one call
        one_step = self.complete_every_step or any(i.description.modelExchange.needsCompletedIntegratorStep
                                                   for i in coupled)
        solver = CVODE(system.rates, old_api=False, lmm_type="BDF", nonlinsolver="newton", linsolver="spgmr",
                       precond_type="left", prec_setupfn=system.preconditioner_setup,
                       prec_solvefn=system.preconditioner_solve, jac_times_vecfn=system.jacobian_times,
                       rtol=rtol, atol=atol, max_steps=100000, one_step_compute=one_step,
                       err_handler=system.solver_said)
        solver.set_options(tstop=1.0)
        started = time.perf_counter()
        k = 0
        restarts = solver_steps = krylov_iterations = 0
        restarted_by_reinit = False
        t = t0
        while True:
            # the instants of the co-simulation's grid: records and samples
            if k % every == 0 and abs(t - (t0 + k * h)) <= 1e-9 * max(1.0, abs(t)):
                system.set_point(t, y)
                records.take(t)
                if progress is not None:
                    progress((t - t0) / max(t_end - t0, 1e-12))
            if k == steps:
                break
            on_grid = abs(t - (t0 + k * h)) <= 1e-9 * max(1.0, abs(t))
            event = (on_grid and k % multiple == 0) or t >= next_event
            if event:
                system.set_point(t, y)
                if on_grid and k % multiple == 0:
                    for link in sampled_inputs:
                        link.pull(t)
                    for instance in sampled:
                        instance.step(t, multiple * h)
                y = system.event(t, y, held_inputs)
                next_event = system.next_event_time
                restarts += 1
            # one segment: to the next sample, record or time event, whichever comes first
            following = min(steps, (k // multiple + 1) * multiple, (k // every + 1) * every)
            t_next = min(t0 + following * h, next_event)
            system.segment(t, t_next - t)
            # CVODE's own restart (CVodeReInit: order 1, a new Jacobian at its first step) keeping
            # its memory and options, where init_step also rebuilds the linear solver and calls
            # both callbacks once more: 0.87 of the dig cycle's time, results equal to the bit.
            # Its stop time is given again (SUNDIALS drops it once reached). One step per call
            # restarts through init_step: scikits.odes keeps every stop reached since the last
            # init_step and copies them all at each call.
            if restarted_by_reinit:
                solver.reinit_IC(0.0, y)
                solver.set_options(tstop=1.0)
            else:
                solver.init_step(0.0, y)
                restarted_by_reinit = not one_step
            tau, landed_on_event = 0.0, False
            while tau < 1.0:
                result = solver.step(1.0)  # to tstop = 1, or one step towards it
                if result.flag == StatusEnum.TSTOP_RETURN:
                    values = result.tstop
                elif result.flag == StatusEnum.SUCCESS:
                    values = result.values
                elif system.interrupted:
                    raise KeyboardInterrupt
                else:
                    system.raise_failure(f"CVODE: {result.message}", t + tau * (t_next - t))
                tau = float(np.ravel(values.t)[-1])
                y = np.array(values.y, dtype=float).reshape(-1, system.state_count)[-1]
                if one_step and system.completed_step(tau, y) and tau < 1.0:
                    landed_on_event = True  # an FMU asks for an event here: end the segment
                    break
            counts = solver.get_info()  # counted from each restart
            solver_steps += int(counts["NumSteps"])
            krylov_iterations += int(counts["NumLinIters"])
            t_reached = t + tau * (t_next - t)
            if landed_on_event:
                next_event = t_reached
                t = t_reached
                continue
            t = t_next
            if t >= t0 + following * h - 1e-9 * max(1.0, abs(t)):
                k, t = following, t0 + following * h
        wall = time.perf_counter() - started
        times, columns = records.result()
        integrator = {"rhs_evaluations": system.evaluations(), "jacobian_evaluations": system.jacobians,
                      "jacobian": "directional derivatives" if system.exact_jacobian else "difference quotients",
                      "steps": solver_steps, "krylov_iterations": krylov_iterations,
                      "newton_factorizations": system.factorizations,
                      "restarts": restarts, "states": system.state_count,
                      "rhs_us_per_evaluation": 1e6 * system.rhs_seconds / max(system.rhs_calls, 1),
                      "rtol": rtol}
        # the interface's power is given and received at the same values in every evaluation
        return RunResult(times, columns, 0.0, {}, wall, settings, self.parameters, integrator)

    def _check_no_feedthrough(self) -> None:
        """Every output a coupled FMU gives another coupled FMU depends on its states alone: the
        right-hand side sets every input in one pass."""
        coupled = set(self.system.coupled)
        for name in self.system.coupled:
            for link in self._links[name]:
                if link.source.name not in coupled:
                    continue
                outputs = {u.variable.valueReference: u for u in link.source.description.outputs}
                for ref in link.source_refs:
                    unknown = outputs[ref]
                    inputs = [d.name for d in (unknown.dependencies or [])
                              if d.causality == "input"] if unknown.dependencies is not None else ["(all)"]
                    if inputs:
                        raise CoSimulationError(link.source.name, "fmi2GetReal", 0.0, 3, [
                            f"{unknown.variable.name} depends on the inputs {', '.join(inputs)}: the monolithic "
                            "reference needs coupled outputs that depend on states alone"])


class _SolverArrays:
    """The two vectors scikits.odes hands one callback, and their data addresses for C: it hands
    the same two to every call between restarts (held here, their addresses stay valid)."""

    __slots__ = ("first", "second", "addresses", "size")

    def __init__(self, size: int):
        self.first = self.second = None
        self.addresses = (0, 0)
        self.size = size

    def of(self, first: np.ndarray, second: np.ndarray) -> tuple[int, int]:
        if first is not self.first or second is not self.second:
            for array in (first, second):
                if array.dtype != np.float64 or not array.flags.c_contiguous or array.shape != (self.size,):
                    raise TypeError(f"the solver passed a {array.dtype} array of shape {array.shape}: "
                                    f"{self.size} contiguous float64 values expected")
            self.first, self.second, self.addresses = first, second, (_data(first), _data(second))
        return self.addresses


class _CoupledODE:
    """The coupled Model Exchange instances as one ODE in C (monolithic.h), with its FMI event
    handling."""

    def __init__(self, coupled: list[Instance], links: dict[str, list]):
        self.instances = coupled
        names = {instance.name for instance in coupled}
        counts = [len(instance.description.derivatives) for instance in coupled]
        self.state_count = sum(counts)
        self._first = np.cumsum([0, *counts])
        inner = [(i, link) for i, instance in enumerate(coupled) for link in links[instance.name]
                 if link.source.name in names]
        self._inner = [link for _, link in inner]
        # the Jacobian from the FMUs' directional derivatives when every one provides them, else
        # by difference quotients of the whole right-hand side
        self.exact_jacobian = all(instance.description.modelExchange.providesDirectionalDerivative
                                  for instance in coupled)
        self._refs = []  # (states, derivatives) value references per stage, kept alive for C
        for instance in coupled:
            derivatives = instance.description.derivatives
            self._refs.append(((ctypes.c_uint * len(derivatives))(*(d.variable.derivative.valueReference
                                                                    for d in derivatives)),
                               (ctypes.c_uint * len(derivatives))(*(d.variable.valueReference for d in derivatives))))
        self._stages = (_Stage * len(coupled))()
        self._links = (_Link * max(len(inner), 1))()
        self._values = np.zeros(max(sum(len(link.values) for link in self._inner), 1))
        offset = index = 0
        for s, instance in enumerate(coupled):
            mine = [link for i, link in inner if i == s]
            dll = instance.dll
            state_refs, derivative_refs = self._refs[s]
            self._stages[s] = _Stage(instance.component, _address(dll, "fmi2SetTime"),
                                     _address(dll, "fmi2SetContinuousStates"), _address(dll, "fmi2GetDerivatives"),
                                     _address(dll, "fmi2CompletedIntegratorStep"),
                                     _address(dll, "fmi2GetDirectionalDerivative") if self.exact_jacobian else None,
                                     ctypes.addressof(state_refs), ctypes.addressof(derivative_refs),
                                     int(self._first[s]), counts[s], index, len(mine))
            for link in mine:
                self._links[index] = _Link(link.source.component, _address(link.source.dll, "fmi2GetReal"),
                                           ctypes.addressof(link.source_refs), link.target.component,
                                           _address(link.target.dll, "fmi2SetReal"),
                                           ctypes.addressof(link.target_refs), len(link.source_refs), offset)
                offset += len(link.source_refs)
                index += 1
        self._system = _System(ctypes.addressof(self._stages), len(coupled), ctypes.addressof(self._links),
                               _data(self._values), self.state_count, 0.0, 1.0, 0)
        self._address = ctypes.addressof(self._system)
        library = _library()
        self._set_point, self._rates = library.monolithic_set_point, library.monolithic_rates
        self._jacobian, self._completed = library.monolithic_jacobian, library.monolithic_completed_step
        self._jacobian_exact = library.monolithic_jacobian_exact
        self._factor, self._solve = library.monolithic_newton_factor, library.monolithic_newton_solve
        self._times = library.monolithic_jacobian_times
        self.nominals = np.concatenate([self._read(instance, "get_nominals", count)
                                        for instance, count in zip(coupled, counts)])
        self._jacobian_buffer = np.zeros((self.state_count, self.state_count))
        widest = max([(counts[i] + 1) * len(link.source_refs) for i, link in inner], default=0)
        self._work = np.zeros(max(2 * self.state_count, widest))
        # the solver's vectors pass through buffers of fixed addresses (an address per call costs more)
        self._y, self._ydot = np.zeros(self.state_count), np.zeros(self.state_count)
        self._y_address, self._ydot_address = _data(self._y), _data(self._ydot)
        self._nominals_address, self._work_address = _data(self.nominals), _data(self._work)
        self._jacobian_address = _data(self._jacobian_buffer)
        self._flags = (ctypes.c_int * 2)()
        self.next_event_time = float("inf")
        self.jacobians = 0
        self._rate_arrays, self._solve_arrays, self._times_arrays = (_SolverArrays(self.state_count) for _ in range(3))
        self._lu = np.zeros((self.state_count, self.state_count))
        self._pivots = (ctypes.c_int * self.state_count)()
        self._lu_address, self._pivots_address = _data(self._lu), ctypes.addressof(self._pivots)
        self.factorizations = 0
        self.rhs_calls, self.rhs_seconds = 0, 0.0
        self.interrupted = False  # a Ctrl-C came inside a callback
        self.solver_log: collections.deque[str] = collections.deque(maxlen=5)

    # -- the ODE, in tau (monolithic.h) ------------------------------------------------------------
    def segment(self, start: float, length: float) -> None:
        """The segment's times; the failures of the evaluations before it forgotten."""
        self._system.segment_start, self._system.segment_length = start, length
        self._system.failure.status = 0

    def rates(self, tau: float, y: np.ndarray, ydot: np.ndarray) -> int:
        try:
            started = time.perf_counter()
            y_address, ydot_address = self._rate_arrays.of(y, ydot)
            status = self._rates(self._address, tau, y_address, ydot_address)
            self.rhs_calls += 1
            self.rhs_seconds += time.perf_counter() - started
            return self._solver_status(status)
        except KeyboardInterrupt:
            return self._interrupted()

    def solver_said(self, code: int, module: bytes, function: bytes, message: bytes, user_data=None) -> None:
        """CVODE's warnings and errors, kept for an error report instead of printed on stderr."""
        self.solver_log.append(f"[{module.decode()} {'warning' if code > 0 else 'error'}] {message.decode()}")

    def _interrupted(self) -> int:
        """A Ctrl-C inside a callback of CVODE: noted, and CVODE stopped (an exception left
        pending in scikits.odes' callback came out as a SystemError); run() raises it again."""
        self.interrupted = True
        return -1

    def preconditioner_setup(self, tau: float, y: np.ndarray, jacobian_ok: bool, jacobian_current,
                             gamma: float, user_data=None) -> int:
        """CVODE's linear-solver set-up: I - gamma J factorized, with J evaluated anew unless CVODE
        deems the last one good still (jacobian_ok, its rule for a dense Jacobian too)."""
        try:
            if not jacobian_ok or not self.jacobians:
                status = self.evaluate_jacobian(tau, y)
                if status:
                    return self._solver_status(status)
                jacobian_current.value = True
            else:
                jacobian_current.value = False
            self.factorizations += 1
            return 1 if self._factor(self.state_count, self._jacobian_address, gamma, self._lu_address,
                                     self._pivots_address) else 0
        except KeyboardInterrupt:
            return self._interrupted()

    def preconditioner_solve(self, tau: float, y: np.ndarray, r: np.ndarray, z: np.ndarray, gamma: float,
                             delta: float, left_or_right: int, user_data=None) -> int:
        try:
            r_address, z_address = self._solve_arrays.of(r, z)
            self._solve(self.state_count, self._lu_address, self._pivots_address, r_address, z_address)
            return 0
        except KeyboardInterrupt:
            return self._interrupted()

    def jacobian_times(self, v: np.ndarray, jv: np.ndarray, tau: float, y: np.ndarray, user_data=None) -> int:
        """J v with the J of the last set-up: the Newton iteration's matrix, as with a dense solver."""
        try:
            v_address, jv_address = self._times_arrays.of(v, jv)
            self._times(self.state_count, self._jacobian_address, v_address, jv_address)
            return 0
        except KeyboardInterrupt:
            return self._interrupted()

    def evaluate_jacobian(self, tau: float, y: np.ndarray) -> int:
        """d rates / d y at (tau, y) into jacobian_matrix: from the FMUs' directional derivatives, or
        by difference quotients of the whole right-hand side. 0 or the failed call's status."""
        self._y[:] = y
        if self.exact_jacobian:
            status = self._jacobian_exact(self._address, tau, self._y_address, self._jacobian_address,
                                          self._work_address)
        else:
            status = self._rates(self._address, tau, self._y_address, self._ydot_address)
            if status == 0:
                status = self._jacobian(self._address, tau, self._y_address, self._ydot_address,
                                        self._nominals_address, self._jacobian_address, self._work_address)
        self.jacobians += 1
        return status

    @property
    def jacobian_matrix(self) -> np.ndarray:
        return self._jacobian_buffer

    def _solver_status(self, status: int) -> int:
        """CVODE's convention: 0 done, > 0 recoverable (it retries with a smaller step), < 0 not.
        Recoverable: fmi2Discard (a state the FMU refuses). Not: a value that is not finite handed
        out with fmi2OK (an FMU that does so is at fault, and CVODE creeping up to where it starts
        took 10^5 steps of 1e-18 s: measured with tests/corrupt_fmu.py); raise_failure names it."""
        if status == 0:
            return 0
        return 1 if status == 2 else -1

    def evaluations(self) -> int:
        return int(self._system.evaluations)

    # -- FMI around the integration ---------------------------------------------------------------
    def set_point(self, t: float, y: np.ndarray) -> None:
        """Every FMU at t with the states y and the inputs consistent with them."""
        self.segment(t, 0.0)
        self._y[:] = y
        if self._set_point(self._address, 0.0, self._y_address):
            self.raise_failure(None, t)

    def completed_step(self, tau: float, y: np.ndarray) -> bool:
        """fmi2CompletedIntegratorStep for every FMU at (tau, y); whether any asks for an event.
        An FMU that asks to terminate stops the run."""
        self._y[:] = y
        flags = self._flags
        if self._completed(self._address, tau, self._y_address, ctypes.byref(flags, 0),
                           ctypes.byref(flags, ctypes.sizeof(ctypes.c_int))):
            self.raise_failure(None, self._system.segment_start + tau * self._system.segment_length)
        if flags[1]:
            self.raise_failure("fmi2CompletedIntegratorStep asked to terminate the simulation",
                               self._system.segment_start + tau * self._system.segment_length)
        return bool(flags[0])

    def enter_continuous_time(self, t: float) -> np.ndarray:
        """After fmi2ExitInitializationMode (the FMUs are in Event Mode): the event iteration, then
        Continuous-Time Mode; the states they start from."""
        self._iterate(t)
        return self._states(t)

    def event(self, t: float, y: np.ndarray, held_inputs: list) -> np.ndarray:
        """An event at t: every FMU into Event Mode, the held inputs (the sampled components' new
        outputs) given, the event iteration, back to Continuous-Time Mode; the states after it."""
        for instance in self.instances:
            instance.check("fmi2EnterEventMode", instance.slave.enter_event_mode(), t)
        for link in held_inputs:
            link.pull(t)
        changed = self._iterate(t)
        return self._states(t) if changed else y

    def _iterate(self, t: float) -> bool:
        """fmi2NewDiscreteStates until no FMU needs more, then fmi2EnterContinuousTimeMode; whether
        any FMU changed its continuous states. Fixes the next time event."""
        changed = False
        self.next_event_time = float("inf")
        for instance in self.instances:
            info = instance.slave.event_info
            for _ in range(MAX_EVENT_ITERATIONS):
                instance.check("fmi2NewDiscreteStates", instance.slave.new_discrete_states(), t)
                if info.terminateSimulation:
                    self.raise_failure(f"{instance.name} asked to terminate the simulation at its event", t)
                if not info.newDiscreteStatesNeeded:
                    break
            else:
                raise CoSimulationError(instance.name, "fmi2NewDiscreteStates", t, 3, [
                    f"the event iteration did not settle in {MAX_EVENT_ITERATIONS} calls"])
            changed |= bool(info.valuesOfContinuousStatesChanged)
            if info.nextEventTimeDefined:
                self.next_event_time = min(self.next_event_time, float(info.nextEventTime))
            instance.check("fmi2EnterContinuousTimeMode", instance.slave.enter_continuous_time_mode(), t)
        return changed

    def _states(self, t: float) -> np.ndarray:
        return np.concatenate([self._read(instance, "get_states", len(instance.description.derivatives), t)
                               for instance in self.instances])

    @staticmethod
    def _read(instance: Instance, call: str, count: int, t: float = 0.0) -> np.ndarray:
        values = (ctypes.c_double * count)()
        status = getattr(instance.slave, call)(values)
        function = {"get_states": "fmi2GetContinuousStates", "get_nominals": "fmi2GetNominalsOfContinuousStates"}[call]
        instance.check(function, status, t)
        read = np.frombuffer(values, dtype=np.float64, count=count).copy()
        if not np.isfinite(read).all():
            index = int(np.argmin(np.isfinite(read)))
            state = instance.description.derivatives[index].variable.derivative.valueReference
            instance.not_finite(function, state, float(read[index]), t)
        return read

    def raise_failure(self, message: str | None, t: float) -> None:
        """The failed C call (or the solver's message, with the last refusal of the segment's
        evaluations if there was one) as the FMU's CoSimulationError."""
        failure = self._system.failure
        if message is not None and failure.status == 0:
            instance = self.instances[0]
            raise CoSimulationError(", ".join(i.name for i in self.instances), "the monolithic reference", t, 3,
                                    [message, *self.solver_log] + list(instance.log)[-5:])
        function = FUNCTIONS[failure.function]
        if function in ("fmi2GetReal", "fmi2SetReal"):
            link = self._inner[failure.link]
            instance = link.source if function == "fmi2GetReal" else link.target
        else:
            instance = self.instances[failure.stage]
        if message is not None:
            instance.log.append(f"[master] then {message}")
        if failure.status == NOT_FINITE:
            if function == "fmi2GetReal":
                reference, what = link.source_refs[failure.index], ""
            elif function == "fmi2GetDerivatives":
                reference, what = self._refs[failure.stage][0][failure.index], "the derivative of "
            else:  # a directional derivative: of one of the stage's derivatives or outputs
                reference, what = None, f"a directional derivative (value {failure.index} of the call)"
            instance.not_finite(function, reference, failure.value, failure.time, what)
        raise CoSimulationError(instance.name, function, failure.time, failure.status, list(instance.log))
