"""Over which values of each geometry parameter, the others at the design, does the machine still
work? The Mechanics FMU declares its geometry ranges from this (fmus/mechanics/README.md, "Ranges").

A value works when the shared kinematics library (fmus/common/kinematics.c, through ctypes) accepts
the geometry (exc_geometry_derive: both hinge triangles one-to-one over their joints' ranges, the
boom and arm strokes inside the structure's joint limits, the bucket four-bar assembled on one
branch and monotonic over the whole stroke) and every cylinder keeps, at every one of 201 lengths
of its stroke, at least half the design's least lever arm |d length / d joint| (a cylinder near a
dead centre, or a four-bar near its toggle, would need forces without bound and make the equations
of motion stiff). The boom's and the arm's structure stops (the joint limits of theta2 and theta3)
lie just beyond the images of their strokes by design, within 0.01-0.09 deg: a design that moves
the strokes moves them too, so the declared ranges are measured with those stops 5 deg further
out, and the Mechanics FMU refuses, naming the parameters, a geometry whose stroke maps past the
machine's stops (its second table: what one parameter alone may change). Each parameter is walked away from the design in steps of 1 mm up to 20 % of its
design value (at least 0.1 m) each way; the first value that fails ends the range on that side.

    .venv/bin/python studies/geometry_ranges.py
"""
from __future__ import annotations

import ctypes

import numpy as np

from cosim.kinematics import Kinematics, _Violation

STEP = 1e-3           # m
SHARE = 0.2           # the largest variation studied, of the design value
LEAST_VARIATION = 0.1  # m, for coordinates near 0
LEVER_SHARE = 0.5      # of the design's least lever arm, per cylinder
SAMPLES = 201          # lengths per stroke
STOPS_MOVED = np.radians(5.0)  # a design change moves the structure stops with the strokes
FMU_KEYS = ("dh.", "cylinders.", "points.")  # the Mechanics FMU's geometry parameters


class VariedGeometry(Kinematics):
    """The library's maps over the design geometry with one machine-file member changed."""

    def __init__(self) -> None:
        super().__init__()
        self._lib.exc_geometry_param_set.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double]
        self._lib.exc_geometry_derive.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self._names = list(self.parameters())
        self._design = self.parameters()

    def set(self, name: str, value: float, stops_moved: float = 0.0) -> str | None:
        """Set one member (the others back at the design), with the boom's and the arm's structure
        stops moved out by stops_moved (rad); None, or what the library refused."""
        why = _Violation()
        for key, design in self._design.items():
            if key.startswith(("limits.theta2", "limits.theta3")):
                design += stops_moved * (-1.0 if key.endswith("[0]") else 1.0)
            self._lib.exc_geometry_param_set(self._geometry, self._names.index(key), value if key == name else design)
        if self._lib.exc_geometry_derive(self._geometry, ctypes.byref(why)) == 0:
            return None
        return self._lib.exc_quantity_name(why.quantity).decode()

    def least_levers(self) -> np.ndarray | None:
        """Per cylinder (boom, arm, tele, bucket), the least |d length / d joint| over its stroke."""
        lo, hi = self.actuator_limits()
        lengths = np.linspace(lo, hi, SAMPLES)
        lengths[:, 0] = 0.0
        try:
            levers = np.abs(self.cylinder_derivatives(self.cylinders_to_joints(lengths)))
        except ValueError:
            return None
        return levers[:, 1:].min(axis=0)


def failure(geometry: VariedGeometry, name: str, value: float, design_levers: np.ndarray,
            stops_moved: float) -> str | None:
    """None when the value works, else why not."""
    refused = geometry.set(name, value, stops_moved)
    if refused is not None:
        return refused
    levers = geometry.least_levers()
    if levers is None:
        return "stroke not assembled"
    weak = np.flatnonzero(levers < LEVER_SHARE * design_levers)
    return None if len(weak) == 0 else f"{('boom', 'arm', 'tele', 'bucket')[weak[0]]} lever arm"


def measured_range(geometry: VariedGeometry, name: str, design: float, design_levers: np.ndarray,
                   stops_moved: float) -> tuple[tuple[float, str], tuple[float, str]]:
    """Each end of the range and what ended it (the walk's reach, or the first failure beyond)."""
    reach = max(SHARE * abs(design), LEAST_VARIATION)
    ends = []
    for direction in (-1.0, 1.0):
        last, why = design, "reach"
        for k in range(1, int(round(reach / STEP)) + 1):
            value = design + direction * k * STEP
            why = failure(geometry, name, value, design_levers, stops_moved) or "reach"
            if why != "reach":
                break
            last = value
        ends.append((last, why))
    return ends[0], ends[1]


def main() -> None:
    geometry = VariedGeometry()
    design = geometry.parameters()
    geometry.set(next(iter(design)), design[next(iter(design))])
    design_levers = geometry.least_levers()
    assert design_levers is not None
    print(f"design least lever arms (boom, arm, tele, bucket): {np.round(design_levers, 4)}")
    for stops_moved, title in ((STOPS_MOVED, "the boom's and the arm's structure stops moved out 5 deg (declared)"),
                               (0.0, "the machine's structure stops (accepted alone)")):
        print(f"\n{title}\n{'parameter':40s} {'design':>8s} {'min':>8s} {'max':>8s}  what ends it below / above")
        for name, value in design.items():
            if not name.startswith(FMU_KEYS) or "fourbar_side" in name:
                continue  # the joint limits and the assembly branch are the machine's, not parameters
            (lo, below), (hi, above) = measured_range(geometry, name, value, design_levers, stops_moved)
            print(f"geometry.{name:31s} {value:8.4f} {lo:8.4f} {hi:8.4f}  {below} / {above}")


if __name__ == "__main__":
    main()
