"""The Jacobian of a Model Exchange FMU at its current point: the partial derivatives of its state
derivatives and Real outputs with respect to its states and continuous Real inputs (FMI 2.0,
section 2.1.9), either from the FMU's fmi2GetDirectionalDerivative (one call per column) or by
central difference quotients through fmi2SetContinuousStates and fmi2SetReal (two evaluations
per column), so that the two can be compared and timed on the same instance.

The instance must be in Continuous-Time Mode; the difference quotients leave its states and
inputs as they found them.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np
from fmpy.fmi2 import FMU2Model, fmi2Real
from fmpy.model_description import ModelDescription
from numpy.typing import NDArray


@dataclass(frozen=True)
class Known:
    name: str
    value_reference: int
    scale: float  # typical magnitude: a difference step is relative to it
    low: float  # allowed range (inputs; states are unbounded here)
    high: float
    state_index: int | None  # position in the state vector; None for an input


@dataclass(frozen=True)
class Layout:
    """Rows: the derivatives (state-vector order), then the Real outputs that are not states.
    Columns: the states (state-vector order), then the continuous Real inputs."""
    unknowns: tuple[str, ...]
    unknown_references: tuple[int, ...]
    knowns: tuple[Known, ...]
    state_count: int

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.unknowns), len(self.knowns)


def layout(description: ModelDescription) -> Layout:
    derivatives = [d.variable for d in description.derivatives]
    states = [d.derivative for d in derivatives]
    state_names = {s.name for s in states}
    outputs = [o.variable for o in description.outputs
               if o.variable.type == "Real" and o.variable.name not in state_names]
    inputs = [v for v in description.modelVariables
              if v.causality == "input" and v.type == "Real" and v.variability == "continuous"]

    def bound(text: str | None, default: float) -> float:
        return float(text) if text not in (None, "") else default

    knowns = [Known(s.name, s.valueReference, float(s.nominal) if s.nominal else 1.0, -np.inf, np.inf, i)
              for i, s in enumerate(states)]
    knowns += [Known(v.name, v.valueReference, 1.0, bound(v.min, -np.inf), bound(v.max, np.inf), None)
               for v in inputs]
    unknowns = derivatives + outputs
    return Layout(tuple(u.name for u in unknowns), tuple(u.valueReference for u in unknowns), tuple(knowns),
                  len(states))


def by_directional_derivatives(fmu: FMU2Model, lay: Layout) -> NDArray[np.float64]:
    """Column k: fmi2GetDirectionalDerivative with the seed e_k."""
    columns = [fmu.getDirectionalDerivative(list(lay.unknown_references), [k.value_reference], [1.0])
               for k in lay.knowns]
    return np.array(columns, dtype=float).T


def _pointer(array: NDArray[np.float64]) -> ctypes._Pointer:
    return array.ctypes.data_as(ctypes.POINTER(fmi2Real))


def states(fmu: FMU2Model, lay: Layout) -> NDArray[np.float64]:
    x = np.zeros(lay.state_count)
    fmu.getContinuousStates(_pointer(x), lay.state_count)
    return x


def set_states(fmu: FMU2Model, x: NDArray[np.float64]) -> None:
    x = np.ascontiguousarray(x, dtype=float)
    fmu.setContinuousStates(_pointer(x), len(x))


def _values(fmu: FMU2Model, lay: Layout, output_references: list[int]) -> NDArray[np.float64]:
    dx = np.zeros(lay.state_count)
    fmu.getDerivatives(_pointer(dx), lay.state_count)
    return np.concatenate([dx, np.asarray(fmu.getReal(output_references), dtype=float)])


def by_difference_quotients(fmu: FMU2Model, lay: Layout, relative_step: float = 1e-6,
                            side: str = "central") -> NDArray[np.float64]:
    """Central differences (side "central"), step relative_step * max(|value|, scale), or
    one-sided ones of second order ("forward", "backward": the slope on that side of a kink at
    the point); a known within two steps of an end of its range is differenced one-sidedly away
    from that end."""
    if side not in ("central", "forward", "backward"):
        raise ValueError(f"side {side!r} is not central, forward or backward")
    output_references = list(lay.unknown_references[lay.state_count:])
    x0 = states(fmu, lay)
    inputs = [k for k in lay.knowns if k.state_index is None]
    u0 = np.asarray(fmu.getReal([k.value_reference for k in inputs]), dtype=float) if inputs else np.empty(0)
    start = {k.value_reference: u0[i] for i, k in enumerate(inputs)}

    def at(known: Known, value: float) -> NDArray[np.float64]:
        if known.state_index is not None:
            x = x0.copy()
            x[known.state_index] = value
            set_states(fmu, x)
        else:
            fmu.setReal([known.value_reference], [value])
        return _values(fmu, lay, output_references)

    columns = []
    for known in lay.knowns:
        v = x0[known.state_index] if known.state_index is not None else start[known.value_reference]
        h = relative_step * max(abs(v), known.scale)
        if v + 2 * h > known.high or (side == "backward" and v - 2 * h >= known.low):
            column = (3 * at(known, v) - 4 * at(known, v - h) + at(known, v - 2 * h)) / (2 * h)
        elif v - 2 * h < known.low or side == "forward":
            column = (-3 * at(known, v) + 4 * at(known, v + h) - at(known, v + 2 * h)) / (2 * h)
        else:
            column = (at(known, v + h) - at(known, v - h)) / (2 * h)
        at(known, v)  # back where it was
        columns.append(column)
    return np.array(columns).T
