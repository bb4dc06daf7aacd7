"""The plan as the Trajectory FMU plays it: per actuator its position, rate, acceleration and jerk
at the sample instants, written as the FMU's resources/plan.csv (format: docs/system.md)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .machine import ACTUATORS
from .planning import Plan
from .results import write_table

SIGNALS = ("reference", "reference_rate", "reference_acceleration", "reference_jerk")
PLAN_FILE = "plan.csv"  # in the Trajectory FMU's resources/


def reference_table(plan: Plan, period: float) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """The sample instants t0 + k period (one past the plan's end) and, named "<actuator>.<signal>",
    the planned positions, rates, accelerations and jerks there: the last two by differentiating
    the planned rates on the plan's grid (second-order central differences), where they are
    smooth; after the plan's end at rest."""
    count = int(np.ceil((plan.time[-1] - plan.time[0]) / period - 1e-9)) + 1
    times = plan.time[0] + period * np.arange(count + 1)
    accelerations = np.gradient(plan.actuator_rates, plan.time, axis=0)
    jerks = np.gradient(accelerations, plan.time, axis=0)
    after = times > plan.time[-1]
    columns = {}
    for signal, values in zip(SIGNALS, (plan.actuators, plan.actuator_rates, accelerations, jerks)):
        for index, actuator in enumerate(ACTUATORS):
            column = np.interp(times, plan.time, values[:, index])
            if signal != SIGNALS[0]:
                column[after] = 0.0
            columns[f"{actuator}.{signal}"] = column
    return times, columns


def write_plan(path: Path, plan: Plan, period: float, outputs: list[str]) -> None:
    """plan.csv of the plan sampled at the period (reference_table): `time` and the FMU's outputs
    in its order, every number to the last bit (%.17g)."""
    times, columns = reference_table(plan, period)
    missing = [name for name in outputs if name not in columns]
    if missing:
        raise ValueError(f"the plan has no column for the trajectory's output {missing[0]!r}")
    write_table(path, ["time", *outputs], np.column_stack([times] + [columns[name] for name in outputs]), 17)
