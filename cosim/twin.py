"""CasADi symbolic twin of the excavator's kinematic maps (forward kinematics, actuator lengths).

Written from the geometry spec in ``scenarios/machine.toml`` independently of the C library, so
tests can compare the two; the expressions also go straight into IPOPT problems (SX or MX).
All attachment geometry lives in the (x, z) plane that contains the swing axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

N_JOINTS = 5  # q = (theta1, theta2, theta3, a3, theta4)
N_POSE = 4  # pose = (x, y, z, pitch)


def _rot(angle: Any, p: Any) -> Any:
    """Rotate the plane point p = (x, z) by +angle (x towards z)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(c * p[0] - s * p[1], s * p[0] + c * p[1])


def _pt(xz: Any) -> ca.DM:
    return ca.DM([float(xz[0]), float(xz[1])])


def _circle_intersection_left(c1: Any, r1: float, c2: Any, r2: float) -> Any:
    """Intersection of circle(c1, r1) and circle(c2, r2) on the left of the directed line c1->c2.

    Standard construction: foot point at distance a from c1 along c1->c2, then offset h along the
    +90 deg perpendicular, which is the left side (cross(c2 - c1, J - c1) = h*d > 0). No branch is
    needed. Outside the assembly range h^2 < 0 and the result is NaN on purpose: clamping would
    hand the solver a silently wrong linkage.
    """
    delta = c2 - c1
    d = ca.sqrt(ca.sumsqr(delta))
    u = delta / d
    a = (r1**2 - r2**2 + d**2) / (2 * d)
    h = ca.sqrt(r1**2 - a**2)
    left = ca.vertcat(-u[1], u[0])
    return c1 + a * u + h * left


@dataclass(frozen=True, eq=False)
class Twin:
    d1: float
    a1: float
    a2: float
    a3_retracted: float
    a4: float
    tele_lmin: float
    A_in_upper: ca.DM
    B_in_boom: ca.DM
    D_in_boom: ca.DM
    E_in_outer_arm: ca.DM
    H_in_inner_arm: ca.DM
    K_in_inner_arm: ca.DM
    L_in_bucket: ca.DM
    rocker_KJ: float
    link_JL: float
    # Compiled functions, built in __post_init__ from the symbolic expressions.
    forward: ca.Function = field(init=False, repr=False, compare=False)
    forward_jacobian: ca.Function = field(init=False, repr=False, compare=False)
    actuators: ca.Function = field(init=False, repr=False, compare=False)
    actuators_jacobian: ca.Function = field(init=False, repr=False, compare=False)
    _maps: dict[tuple[str, int], ca.Function] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )

    @classmethod
    def from_machine(cls, machine: dict[str, Any]) -> "Twin":
        dh, pts = machine["dh"], machine["points"]
        return cls(
            d1=float(dh["d1"]),
            a1=float(dh["a1"]),
            a2=float(dh["a2"]),
            a3_retracted=float(dh["a3_retracted"]),
            a4=float(dh["a4"]),
            tele_lmin=float(machine["cylinders"]["tele"]["Lmin"]),
            A_in_upper=_pt(pts["A_in_upper"]),
            B_in_boom=_pt(pts["B_in_boom"]),
            D_in_boom=_pt(pts["D_in_boom"]),
            E_in_outer_arm=_pt(pts["E_in_outer_arm"]),
            H_in_inner_arm=_pt(pts["H_in_inner_arm"]),
            K_in_inner_arm=_pt(pts["K_in_inner_arm"]),
            L_in_bucket=_pt(pts["L_in_bucket"]),
            rocker_KJ=float(pts["rocker_KJ"]),
            link_JL=float(pts["link_JL"]),
        )

    def __post_init__(self) -> None:
        # SX for the compiled functions: cheapest to evaluate and differentiate.
        q = ca.SX.sym("q", N_JOINTS)
        fk, act = self.forward_expr(q), self.actuators_expr(q)
        funcs = {
            "forward": ca.Function("forward", [q], [fk], ["q"], ["pose"]),
            "forward_jacobian": ca.Function(
                "forward_jacobian", [q], [ca.jacobian(fk, q)], ["q"], ["J"]
            ),
            "actuators": ca.Function("actuators", [q], [act], ["q"], ["act"]),
            "actuators_jacobian": ca.Function(
                "actuators_jacobian", [q], [ca.jacobian(act, q)], ["q"], ["J"]
            ),
        }
        for name, f in funcs.items():
            object.__setattr__(self, name, f)  # frozen dataclass: set once here

    # ---- symbolic building blocks (SX or MX in, same type out) ----

    def forward_expr(self, q: Any) -> Any:
        """Tooth tip (x, y, z) in the world frame and bucket pitch, the paper's D-H form."""
        t1, t2, t3, a3, t4 = (q[i] for i in range(N_JOINTS))
        t23, t234 = t2 + t3, t2 + t3 + t4
        r = self.a1 + self.a2 * ca.cos(t2) + a3 * ca.cos(t23) + self.a4 * ca.cos(t234)
        z = self.d1 + self.a2 * ca.sin(t2) + a3 * ca.sin(t23) + self.a4 * ca.sin(t234)
        return ca.vertcat(ca.cos(t1) * r, ca.sin(t1) * r, z, t234)

    def boom_length_expr(self, theta2: Any) -> Any:
        """|A B| in the upper frame; B is carried by the boom frame (origin C, angle theta2)."""
        c = ca.DM([self.a1, self.d1])
        b = c + _rot(theta2, self.B_in_boom)
        return ca.norm_2(b - self.A_in_upper)

    def arm_length_expr(self, theta3: Any) -> Any:
        """|D E| in the boom frame; E is carried by the outer arm (origin F, angle theta3)."""
        f = ca.DM([self.a2, 0.0])
        e = f + _rot(theta3, self.E_in_outer_arm)
        return ca.norm_2(e - self.D_in_boom)

    def tele_length_expr(self, a3: Any) -> Any:
        """The telescopic cylinder strokes one-to-one with the equivalent arm length a3."""
        return self.tele_lmin + (a3 - self.a3_retracted)

    def bucket_length_expr(self, theta4: Any) -> Any:
        """|H J| through the four-bar, in the inner-arm frame where G = 0 and H, K are fixed."""
        l_pin = _rot(theta4, self.L_in_bucket)
        j = _circle_intersection_left(self.K_in_inner_arm, self.rocker_KJ, l_pin, self.link_JL)
        return ca.norm_2(j - self.H_in_inner_arm)

    def actuators_expr(self, q: Any) -> Any:
        """(swing angle, boom, arm, tele, bucket cylinder lengths); each depends on one joint."""
        return ca.vertcat(
            q[0],
            self.boom_length_expr(q[1]),
            self.arm_length_expr(q[2]),
            self.tele_length_expr(q[3]),
            self.bucket_length_expr(q[4]),
        )

    # ---- numpy convenience: q of shape (5,) or (N, 5) ----

    def _eval(self, name: str, q: Any, out_shape: tuple[int, ...]) -> np.ndarray:
        qa = np.asarray(q, dtype=float)
        single = qa.ndim == 1
        qa = np.atleast_2d(qa)
        if qa.shape[1] != N_JOINTS:
            raise ValueError(f"q must have shape (5,) or (N, 5), got {np.shape(q)}")
        n = qa.shape[0]
        key = (name, n)
        if key not in self._maps:  # Function.map builds a new function: cache one per N
            self._maps[key] = getattr(self, name).map(n)
        # The mapped function takes samples as columns and returns outputs stacked horizontally.
        raw = self._maps[key](qa.T).full()
        rows, cols = out_shape[0], (out_shape[1] if len(out_shape) == 2 else 1)
        out = raw.reshape(rows, n, cols).transpose(1, 0, 2).reshape((n, *out_shape))
        return out[0] if single else out

    def forward_np(self, q: Any) -> np.ndarray:
        return self._eval("forward", q, (N_POSE,))

    def actuators_np(self, q: Any) -> np.ndarray:
        return self._eval("actuators", q, (N_JOINTS,))

    def forward_jacobian_np(self, q: Any) -> np.ndarray:
        return self._eval("forward_jacobian", q, (N_POSE, N_JOINTS))

    def actuators_jacobian_np(self, q: Any) -> np.ndarray:
        return self._eval("actuators_jacobian", q, (N_JOINTS, N_JOINTS))
