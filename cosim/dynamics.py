"""The attachment's equations of motion from the C code of the Mechanics FMU (ctypes):
M(q) qdd + C(q, qd) qd + g(q) = tau, and the actuator forces that hold a pose still.

Model and assumptions: fmus/mechanics/README.md.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import Kinematics
from .kinematics import default as default_kinematics
from .project import shared_library

_DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_TERMS_SIZE = 47


@dataclass(frozen=True)
class Terms:
    mass_matrix: NDArray[np.float64]  # (5, 5) kg, kg m, kg m^2
    coriolis: NDArray[np.float64]  # (5,) C(q, qd) qd, N m or N
    gravity: NDArray[np.float64]  # (5,) dV/dq, N m or N
    tip_jacobian: NDArray[np.float64]  # (2, 5) d(tip r, tip z)/dq in the attachment plane
    kinetic: float  # J
    potential: float  # J, zero at ground level


class Dynamics:
    """The equations over the machine compiled into the library."""

    def __init__(self, kinematics: Kinematics | None = None):
        self._lib = ctypes.CDLL(str(shared_library("mechanics")))
        self._lib.mech_params_size.restype = ctypes.c_size_t
        self._lib.mech_params_default.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self._lib.mech_equations_flat.argtypes = [ctypes.c_void_p, ctypes.c_double, _DOUBLES, _DOUBLES, _DOUBLES]
        self._params = ctypes.create_string_buffer(self._lib.mech_params_size())
        if self._lib.mech_params_default(self._params, None) != 0:
            raise ValueError("the machine geometry compiled into the mechanics library is inconsistent")
        self._kinematics = kinematics or default_kinematics()

    def terms(self, q: ArrayLike, qd: ArrayLike, payload_mass: float = 0.0) -> Terms:
        out = np.empty(_TERMS_SIZE)
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        if q.shape != (5,) or qd.shape != (5,):
            raise ValueError(f"q and qd must have 5 components, got shapes {q.shape} and {qd.shape}")
        if self._lib.mech_equations_flat(self._params, float(payload_mass), q, qd, out) != 0:
            raise ValueError(f"theta4 = {np.degrees(q[4]):.6g} deg: the bucket four-bar cannot be assembled")
        return Terms(out[:25].reshape(5, 5), out[25:30], out[30:35], out[35:45].reshape(2, 5), out[45], out[46])

    def holding_forces(self, q: ArrayLike, payload_mass: float = 0.0) -> NDArray[np.float64]:
        """(swing torque, boom, arm, tele, bucket cylinder forces) that hold pose q at rest against
        gravity: tau = g(q) with tau_j = (d length_j / d q_j) F_j (virtual work)."""
        gravity = self.terms(q, np.zeros(5), payload_mass).gravity
        return gravity / self._kinematics.cylinder_derivatives(q)


@lru_cache(maxsize=1)
def default() -> Dynamics:
    return Dynamics()
