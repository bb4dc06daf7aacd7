"""CasADi symbolic Lagrangian of the excavator attachment (M(q), C(q, qd) qd, g(q)).

An independent reference for the C implementation of the Mechanics FMU
(``fmus/mechanics/README.md``): only the positions and absolute angles of the bodies are written
by hand; every derivative (velocities, M, Coriolis/centrifugal terms, gravity) comes from CasADi's
automatic differentiation of T and V, so a hand-derived Jacobian error in the C code cannot be
repeated here. Geometry (frames, four-bar) is shared with the kinematic twin ``cosim.twin``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .twin import N_JOINTS, Twin, _circle_intersection_left, _rot


@dataclass(frozen=True)
class _Body:
    """A planar body: mass, CoM position (r, z) and absolute angle in the plane, inertia about
    the CoM normal to the plane (0 for a point mass, which also has no swing inertia)."""

    mass: Any
    com: Any
    angle: Any | None = None
    inertia: Any = 0.0


def _dm(xz: Any) -> ca.DM:
    return ca.DM([float(xz[0]), float(xz[1])])


@dataclass(frozen=True, eq=False)
class DynamicsTwin:
    machine: dict[str, Any] = field(repr=False)
    mass_matrix: ca.Function = field(init=False, repr=False)
    coriolis: ca.Function = field(init=False, repr=False)
    gravity: ca.Function = field(init=False, repr=False)
    energy: ca.Function = field(init=False, repr=False)
    swing_inertia: ca.Function = field(init=False, repr=False)

    @classmethod
    def from_machine(cls, machine: dict[str, Any]) -> "DynamicsTwin":
        return cls(machine=machine)

    def bodies(self, q: Any, payload: Any) -> list[_Body]:
        """Every mass of the attachment at configuration q, in the upper-frame plane (r, z)."""
        m = self.machine
        kin = Twin.from_machine(m)
        b, pts, cyl = m["bodies"], m["points"], m["cylinders"]
        t2, t3, a3, t4 = q[1], q[2], q[3], q[4]
        t23, t234 = t2 + t3, t2 + t3 + t4

        # Body frame origins, as in the README table.
        c = ca.DM([kin.a1, kin.d1])
        f = c + _rot(t2, ca.DM([kin.a2, 0.0]))
        g = f + a3 * ca.vertcat(ca.cos(t23), ca.sin(t23))

        def boom(p: Any) -> Any:
            return c + _rot(t2, p)

        def outer(p: Any) -> Any:
            return f + _rot(t23, p)

        def inner(p: Any) -> Any:
            return g + _rot(t23, p)

        def bucket(p: Any) -> Any:
            return g + _rot(t234, p)

        # Four-bar in the inner-arm frame (G = 0): L carried by the bucket, J on the left of K->L.
        k_in = kin.K_in_inner_arm
        l_in = _rot(t4, kin.L_in_bucket)
        j_in = _circle_intersection_left(k_in, kin.rocker_KJ, l_in, kin.link_JL)
        k_w, j_w, l_w = inner(k_in), inner(j_in), inner(l_in)

        def direction(p0: Any, p1: Any) -> Any:
            d = p1 - p0
            return ca.atan2(d[1], d[0])  # only derivatives and cos^2 are used: branch is harmless

        def rigid(name: str, frame: Any, angle: Any) -> _Body:
            return _Body(float(b[name]["mass"]), frame(_dm(b[name]["com"])), angle,
                         float(b[name]["inertia"]))

        def bar(name: str, p0: Any, p1: Any, length: float) -> _Body:
            mass = float(b[name]["mass"])
            return _Body(mass, (p0 + p1) / 2, direction(p0, p1), mass * length**2 / 12)

        def half(name: str) -> float:
            return 0.5 * float(cyl[name]["mass"]) * float(cyl[name]["count"])

        outer_arm = rigid("outer_arm", outer, t23)
        inner_arm = rigid("inner_arm", inner, t23)
        return [
            rigid("boom", boom, t2),
            outer_arm,
            inner_arm,
            rigid("bucket", bucket, t234),
            _Body(payload, bucket(_dm(b["payload"]["com_in_bucket"]))),
            bar("rocker", k_w, j_w, kin.rocker_KJ),
            bar("link", j_w, l_w, kin.link_JL),
            # Cylinders: half their mass at each pin (A is fixed in the upper frame).
            _Body(half("boom"), kin.A_in_upper),
            _Body(half("boom"), boom(kin.B_in_boom)),
            _Body(half("arm"), boom(kin.D_in_boom)),
            _Body(half("arm"), outer(kin.E_in_outer_arm)),
            _Body(half("bucket"), inner(kin.H_in_inner_arm)),
            _Body(half("bucket"), j_w),
            # The telescopic cylinder's pins are inside the arm: half at each arm's CoM.
            _Body(half("tele"), outer_arm.com),
            _Body(half("tele"), inner_arm.com),
        ]

    def __post_init__(self) -> None:
        q, qd = ca.SX.sym("q", N_JOINTS), ca.SX.sym("qd", N_JOINTS)
        payload = ca.SX.sym("payload")
        grav = float(self.machine["environment"]["gravity"])

        j_swing: Any = float(self.machine["bodies"]["upper"]["inertia_swing_axis"])
        t_planar: Any = 0
        v_pot: Any = 0
        for body in self.bodies(q, payload):
            # Velocities by AD of the positions: independent of any hand-written Jacobian.
            vel = ca.jtimes(body.com, q, qd)
            t_planar += 0.5 * body.mass * ca.sumsqr(vel)
            v_pot += body.mass * grav * body.com[1]
            j_swing += body.mass * body.com[0] ** 2
            if body.angle is not None:
                omega = ca.jtimes(body.angle, q, qd)
                t_planar += 0.5 * body.inertia * omega**2
                # Slender body along its x axis: vertical-axis inertia I cos^2(alpha).
                j_swing += body.inertia * ca.cos(body.angle) ** 2

        kinetic = 0.5 * j_swing * qd[0] ** 2 + t_planar
        # Lagrange: d/dt(dT/dqd) - dT/dq + dV/dq = tau, with d/dt(dT/dqd) = M qdd + (d(dT/dqd)/dq) qd.
        mass = ca.hessian(kinetic, qd)[0]
        dt_dqd = ca.gradient(kinetic, qd)
        cor = ca.jtimes(dt_dqd, q, qd) - ca.gradient(kinetic, q)
        grav_vec = ca.gradient(v_pot, q)

        funcs = {
            "mass_matrix": ca.Function("mass_matrix", [q, payload], [mass],
                                       ["q", "payload"], ["M"]),
            "coriolis": ca.Function("coriolis", [q, qd, payload], [cor],
                                    ["q", "qd", "payload"], ["Cqd"]),
            "gravity": ca.Function("gravity", [q, payload], [grav_vec], ["q", "payload"], ["g"]),
            "energy": ca.Function("energy", [q, qd, payload], [kinetic, v_pot],
                                  ["q", "qd", "payload"], ["T", "V"]),
            "swing_inertia": ca.Function("swing_inertia", [q, payload], [j_swing],
                                         ["q", "payload"], ["J_swing"]),
        }
        for name, fn in funcs.items():
            object.__setattr__(self, name, fn)  # frozen dataclass: set once here

    def terms_np(self, q: Any, qd: Any, payload: float) -> dict[str, Any]:
        """All terms at one state as numpy arrays / floats."""
        qa = np.asarray(q, dtype=float).reshape(N_JOINTS)
        qda = np.asarray(qd, dtype=float).reshape(N_JOINTS)
        p = float(payload)
        t, v = self.energy(qa, qda, p)
        return {
            "M": self.mass_matrix(qa, p).full(),
            "coriolis": self.coriolis(qa, qda, p).full().ravel(),
            "gravity": self.gravity(qa, p).full().ravel(),
            "T": float(t),
            "V": float(v),
        }
