"""Jacobians of the Hydraulics and Mechanics FMUs in Model Exchange: by fmi2GetDirectionalDerivative
against central difference quotients through the FMI API, side by side in one run.

    .venv/bin/python bench/directional_derivatives.py [--repeats 5]

At the middle of each of the dig cycle's seven phases (the cycle co-simulated first and the FMUs
put at its states by cosim.fmu_points, as tests/test_directional_derivatives.py does), times a
full Jacobian (derivatives and Real outputs by states and continuous Real inputs) both ways
through FMPy's FMU2Model, the values made stale before each so that the FMU computes afresh,
and prints the medians and their ratio. It also prints how far each FMU's partials (the
Mechanics' partly difference quotients inside the FMU) are from a fourth-order (Richardson)
quotient where the equations are smooth at the point, per entry |error| over the row's largest
entry per typical change of the knowns (the tests' units), and the cost of one call with the
FMU filling its matrix and from the filled one.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cosim.fmu_jacobian import by_difference_quotients, by_directional_derivatives
from cosim.fmu_points import PHASE_MIDDLES, PointInstance, dig_cycle, hydraulic_state, mechanical_state


def relative_error(J: np.ndarray, reference: np.ndarray, scale: np.ndarray) -> np.ndarray:
    row_scale = np.max(np.abs(reference) * scale, axis=1, keepdims=True) / scale
    return np.abs(J - reference) / (row_scale + 1e-300)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="Jacobians per state and way, the median kept")
    args = parser.parse_args()
    cycle = dig_cycle()
    print(f"{'FMU':12s} {'rows x columns':>15s} {'directional, ms':>16s} {'difference quotients, ms':>25s} {'ratio':>6s}"
          f" {'largest error vs 4th-order DQ':>30s}")
    for name, component, extra in (("Hydraulics", "hydraulics", hydraulic_state),
                                   ("Mechanics", "mechanics", mechanical_state)):
        with PointInstance(cycle, component) as inst:
            lay = inst.layout
            by_dd, by_dq, errors, first, later = [], [], [], [], []
            for t in PHASE_MIDDLES:
                state = extra(cycle, t)
                for _ in range(args.repeats):
                    inst.put_at(t, state)  # stale: the FMU fills its matrix afresh
                    start = time.perf_counter()
                    J = by_directional_derivatives(inst.fmu, lay)
                    by_dd.append(time.perf_counter() - start)
                    inst.put_at(t, state)
                    start = time.perf_counter()
                    by_difference_quotients(inst.fmu, lay)
                    by_dq.append(time.perf_counter() - start)
                    inst.put_at(t, state)
                    refs = list(lay.unknown_references)
                    start = time.perf_counter()
                    inst.fmu.getDirectionalDerivative(refs, [lay.knowns[0].value_reference], [1.0])
                    middle = time.perf_counter()
                    inst.fmu.getDirectionalDerivative(refs, [lay.knowns[1].value_reference], [1.0])
                    first.append(middle - start)
                    later.append(time.perf_counter() - middle)
                # the accuracy where the equations are smooth at the point (both one-sided quotients agree)
                scale = inst.typical_changes()
                forward = by_difference_quotients(inst.fmu, lay, relative_step=2e-5, side="forward")
                backward = by_difference_quotients(inst.fmu, lay, relative_step=2e-5, side="backward")
                smooth = relative_error(forward, backward, scale) < 1e-5
                coarse = by_difference_quotients(inst.fmu, lay, relative_step=2e-5)
                fine = by_difference_quotients(inst.fmu, lay, relative_step=1e-5)
                errors.append(relative_error(J, (4 * fine - coarse) / 3, scale)[smooth])
        dd, dq = statistics.median(by_dd), statistics.median(by_dq)
        error = np.concatenate(errors)
        print(f"{name:12s} {lay.shape[0]:>7d} x {lay.shape[1]:<5d} {1e3 * dd:16.3f} {1e3 * dq:25.3f} {dq / dd:6.1f}"
              f" {np.max(error):30.1e}")
        print(f"{'':12s} one call: {1e6 * statistics.median(first):.1f} us with the matrix filled, "
              f"{1e6 * statistics.median(later):.1f} us from the filled one (FMPy's per-call cost included)")


if __name__ == "__main__":
    main()
