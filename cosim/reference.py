"""A co-simulation against its monolithic reference (`excavator run --reference`, cosim.monolithic):
the tip's distance and the port pressures' differences at their common record times, overall and
per phase. The reference differs from the co-simulation only in the coupling (the same FMUs, start,
controller samples and records), so this is the co-simulation's coupling error."""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .master import RunResult
from .planning import Plan
from .system import System

MECHANICS, HYDRAULICS = "Mechanics", "Hydraulics"


def tip_distance(result: RunResult, reference: RunResult, mechanics: str) -> NDArray[np.float64]:
    """mm, at every record."""
    _same_times(result, reference)
    return 1000.0 * np.sqrt(sum((result.columns[f"{mechanics}.tip.{axis}"] - reference.columns[f"{mechanics}.tip.{axis}"])
                                ** 2 for axis in "xyz"))


def port_pressures(result: RunResult, hydraulics: str) -> list[str]:
    """The columns of every working port's pressure (cylinders and swing motor)."""
    return [name for name in result.columns if name.startswith(f"{hydraulics}.") and name.endswith((".pA", ".pB"))]


def pressure_difference(result: RunResult, reference: RunResult, hydraulics: str) -> NDArray[np.float64]:
    """bar, per record and port (columns in port_pressures' order)."""
    _same_times(result, reference)
    ports = port_pressures(result, hydraulics)
    return np.column_stack([np.abs(result.columns[p] - reference.columns[p]) for p in ports]) / 1e5


def coupling_error(result: RunResult, reference: RunResult, plan: Plan, system: System) -> dict[str, Any]:
    """summary.json's cosim_error_mm (max and rms of the tip distance, overall and per phase, over
    every record: soil contact included) and cosim_port_pressure_difference_bar (the largest
    difference, which port, when)."""
    mechanics, hydraulics = system.instance_of(MECHANICS), system.instance_of(HYDRAULICS)
    distance = tip_distance(result, reference, mechanics)
    phases = {name: _max_rms(distance[plan.in_phase(index, result.time)])
              for index, name in enumerate(plan.phase_names)}
    pressures = pressure_difference(result, reference, hydraulics)
    row, column = np.unravel_index(int(np.argmax(pressures)), pressures.shape)
    port = port_pressures(result, hydraulics)[column]
    return {
        "cosim_error_mm": {**_max_rms(distance), "per_phase": phases},
        "cosim_port_pressure_difference_bar": {"max": float(pressures[row, column]),
                                               "port": port.removeprefix(f"{hydraulics}."),
                                               "time_s": float(result.time[row])},
    }


def _max_rms(values: NDArray[np.float64]) -> dict[str, float]:
    if values.size == 0:
        return {"max": float("nan"), "rms": float("nan")}
    return {"max": float(np.max(values)), "rms": float(np.sqrt(np.mean(values ** 2)))}


def _same_times(result: RunResult, reference: RunResult) -> None:
    if result.time.shape != reference.time.shape or np.max(np.abs(result.time - reference.time)) > 1e-9:
        raise ValueError("the run and its reference were recorded at different times: compare runs of one scenario "
                         "with one output interval")
