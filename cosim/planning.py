"""The planning layer (the paper's host computer): Cartesian key points -> tip path -> joint and
actuator trajectories with their rates.

The tip moves on straight lines between key points, sampled at a fixed period as in the paper's
equidistant linear interpolation; along each line a smooth time law (cosine ramps, then a cruise
at constant speed) starts and stops at rest, so the references have no velocity step. The arm
length a3 is held for the whole cycle (paper). The bucket pitch is the redundant coordinate: it is
interpolated between given key-point values, or chosen by an IPOPT optimisation over the CasADi
twin that keeps every cylinder away from its stroke ends.
"""
from __future__ import annotations

import contextlib
import re
import signal
import threading

from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from numpy.typing import NDArray

from .kinematics import Kinematics, KinematicsError
from .kinematics import default as default_kinematics
from .machine import ACTUATORS, JOINTS, load_machine
from .scenario import KeyPoint, PlanSpec, Scenario
from .schema import InputError


@contextlib.contextmanager
def _noting_interrupts(noted: list[int]) -> Iterator[None]:
    """Ctrl-C (SIGINT) raises KeyboardInterrupt as usual, and is noted (in the main thread, where
    Python handles signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(number: int, frame) -> None:
        noted.append(number)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)

NODES_PER_SEGMENT = 16  # pitch optimisation nodes per line, ends included
PITCH_SCAN = np.radians(np.arange(-180.0, 180.0, 1.0))  # initial guess of the optimiser
SMOOTHING = 1e-4  # weight of the pitch curvature against the stroke-margin objective
OPTIMISED_CYLINDERS = (1, 2, 4)  # boom, arm, bucket: the telescopic cylinder is held


@dataclass(frozen=True)
class Plan:
    time: NDArray[np.float64]  # (n,) s
    tip: NDArray[np.float64]  # (n, 4) x, y, z in m, pitch in rad
    tip_rate: NDArray[np.float64]  # (n, 4) per s
    joints: NDArray[np.float64]  # (n, 5) q
    joint_rates: NDArray[np.float64]
    actuators: NDArray[np.float64]  # (n, 5) swing angle in rad, cylinder lengths in m
    actuator_rates: NDArray[np.float64]
    keypoint_times: NDArray[np.float64]  # the boundaries of the phases (key points)
    stroke_margin: NDArray[np.float64]  # (5,) smallest distance of each actuator from its ends, fraction of range
    phase_names: tuple[str, ...] = ()
    phase_tracked: tuple[bool, ...] = ()  # whether the tip error KPIs count the phase

    def tracked(self, time: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which of these times lie in a tracked phase (a boundary belongs to the phase it ends)."""
        if not self.phase_tracked:
            return np.ones(len(time), dtype=bool)
        phase = np.clip(np.searchsorted(self.keypoint_times, time, side="left") - 1, 0, len(self.phase_tracked) - 1)
        return np.asarray(self.phase_tracked)[phase]

    def in_phase(self, index: int, time: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which of these times lie in phase `index` (a boundary belongs to the phase it ends; the
        first phase also holds its start)."""
        start, end = self.keypoint_times[index], self.keypoint_times[index + 1]
        return (time > start) & (time <= end) if index else (time <= end)

    def columns(self) -> dict[str, NDArray[np.float64]]:
        """Named columns (SI units, see column_units) as written to plan.csv."""
        columns = {"time": self.time}
        columns.update({f"plan.tip.{axis}": self.tip[:, i] for i, axis in enumerate(("x", "y", "z", "pitch"))})
        columns.update({f"plan.joint.{name}": self.joints[:, i] for i, name in enumerate(JOINTS)})
        columns.update({f"plan.joint_rate.{name}": self.joint_rates[:, i] for i, name in enumerate(JOINTS)})
        columns.update({f"plan.{name}.reference": self.actuators[:, i] for i, name in enumerate(ACTUATORS)})
        columns.update({f"plan.{name}.reference_rate": self.actuator_rates[:, i] for i, name in enumerate(ACTUATORS)})
        return columns


def column_units(name: str) -> str:
    angular = ("pitch", "theta", "swing.")
    unit = "rad" if any(a in name for a in angular) else "m"
    if name == "time":
        return "s"
    return f"{unit}/s" if "rate" in name else unit


def time_law(tau: NDArray[np.float64], ramp: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Path fraction s(tau) and ds/dtau for tau in [0, 1]: cosine ramps of length `ramp` at both
    ends (velocity and acceleration continuous, zero at the ends) around a constant-speed cruise."""
    tau = np.clip(tau, 0.0, 1.0)
    cruise = 1.0 / (1.0 - ramp)  # peak ds/dtau, so that the path fraction reaches 1

    def ramp_up(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        angle = np.pi * t / ramp
        return cruise * (t / 2 - ramp / (2 * np.pi) * np.sin(angle)), cruise * (1 - np.cos(angle)) / 2

    s_start, v_start = ramp_up(np.minimum(tau, ramp))
    s_end, v_end = ramp_up(np.minimum(1.0 - tau, ramp))
    middle = cruise * (ramp / 2 + (tau - ramp))
    s = np.where(tau < ramp, s_start, np.where(tau > 1.0 - ramp, 1.0 - s_end, middle))
    v = np.where(tau < ramp, v_start, np.where(tau > 1.0 - ramp, v_end, cruise))
    return s, v


def sample_times(start: float, end: float, period: float) -> NDArray[np.float64]:
    """start, start + period, ... up to end, and end itself even where the period does not divide."""
    count = int(np.floor((end - start) / period * (1.0 + 1e-12)))
    time = start + period * np.arange(count + 1)
    if end - time[-1] > 1e-9 * period:
        time = np.append(time, end)
    time[-1] = end
    return time


def plan_scenario(scenario: Scenario, kinematics: Kinematics | None = None) -> Plan:
    kin = kinematics or default_kinematics()
    if scenario.plan.phases:
        return plan_phases(scenario.plan, str(scenario.path), kin)
    return plan_path(scenario.plan, str(scenario.path), kin)


def plan_path(spec: PlanSpec, source: str, kin: Kinematics) -> Plan:
    a3 = _arm_length(spec, source, kin)
    points = np.array([k.tip for k in spec.keypoints])
    times = np.array([k.time for k in spec.keypoints])
    time = sample_times(times[0], times[-1], spec.sample_time)
    segment = np.clip(np.searchsorted(times, time, side="right") - 1, 0, len(times) - 2)
    duration = times[segment + 1] - times[segment]
    s, ds_dtau = time_law((time - times[segment]) / duration, spec.ramp_fraction)
    s_rate = ds_dtau / duration
    delta = points[segment + 1] - points[segment]
    position = points[segment] + s[:, None] * delta
    velocity = s_rate[:, None] * delta

    pitch_of = _pitch_profile(spec, source, kin, a3)
    pitch = np.empty_like(time)
    pitch_slope = np.empty_like(time)
    for index in range(len(times) - 1):
        on = segment == index
        pitch[on], pitch_slope[on] = pitch_of(index, s[on])
    tip = np.column_stack([position, pitch])
    tip_rate = np.column_stack([velocity, pitch_slope * s_rate])

    try:
        joints = kin.inverse(position[:, 0], position[:, 1], position[:, 2], pitch, a3)
        actuators = kin.joints_to_cylinders(joints)
    except KinematicsError as error:
        i = int(error.index)
        k = int(segment[i])
        raise InputError(source, f"plan.keypoints[{k + 1}]",
                         f"at t = {time[i]:.3f} s, on the way from key point {k} to key point {k + 1}: {_reason(error)}") from None
    joint_rates = _joint_rates(kin, joints, tip_rate)
    actuator_rates = kin.cylinder_derivatives(joints) * joint_rates
    return Plan(time, tip, tip_rate, joints, joint_rates, actuators, actuator_rates, times, _margin(kin, actuators),
                tuple(f"line {k + 1}" for k in range(len(times) - 1)), tuple(True for _ in range(len(times) - 1)))


def _margin(kin: Kinematics, actuators: NDArray[np.float64]) -> NDArray[np.float64]:
    lo, hi = kin.actuator_limits()
    return np.minimum(actuators - lo, hi - actuators).min(axis=0) / (hi - lo)


def plan_phases(spec: PlanSpec, source: str, kin: Kinematics) -> Plan:
    """A start pose, then phases one after the other: actuator-space moves (listed actuators, or the
    pose of a tip and pitch, reached with the time law, the others held) and straight tip lines."""
    a3 = _arm_length(spec, source, kin)
    where = "plan.start"
    try:
        joints = kin.inverse(*spec.start_tip, spec.start_pitch, a3)
        actuators = kin.joints_to_cylinders(joints)
    except KinematicsError as error:
        raise InputError(source, where, f"the start pose is not reachable: {_reason(error)}") from None
    pieces, boundaries, t0 = [], [0.0], 0.0
    for index, phase in enumerate(spec.phases):
        where = f"plan.phases[{index}]"
        piece = (_actuator_move if phase.move == "actuators" else _line_move)(spec, source, kin, phase, where, actuators)
        piece = {key: (value + t0 if key == "time" else value) for key, value in piece.items()}
        pieces.append(piece if index == 0 else {key: value[1:] for key, value in piece.items()})
        t0 += phase.duration
        boundaries.append(t0)
        actuators = piece["actuators"][-1]
    merged = {key: np.concatenate([p[key] for p in pieces]) for key in pieces[0]}
    return Plan(merged["time"], merged["tip"], merged["tip_rate"], merged["joints"], merged["joint_rates"],
                merged["actuators"], merged["actuator_rates"], np.array(boundaries), _margin(kin, merged["actuators"]),
                tuple(p.name for p in spec.phases), tuple(p.tracked for p in spec.phases))


def _actuator_move(spec: PlanSpec, source: str, kin: Kinematics, phase, where: str, start: NDArray[np.float64]
                   ) -> dict[str, NDArray[np.float64]]:
    target = start.copy()
    try:
        if phase.tip is not None:
            target = kin.joints_to_cylinders(kin.inverse(*phase.tip, phase.pitch, kin.cylinders_to_joints(start)[3]))
        for actuator, value in phase.targets.items():
            target[actuator] = value
        kin.cylinders_to_joints(target)
    except KinematicsError as error:
        raise InputError(source, where, f"phase {phase.name!r}: its target is not reachable: {_reason(error)}") from None
    time = sample_times(0.0, phase.duration, spec.sample_time)
    s, ds_dtau = time_law(time / phase.duration, spec.ramp_fraction)
    actuators = start + s[:, None] * (target - start)
    actuator_rates = (ds_dtau / phase.duration)[:, None] * (target - start)
    joints = kin.cylinders_to_joints(actuators)  # inside the strokes: both ends are, and the path is linear
    joint_rates = actuator_rates / kin.cylinder_derivatives(joints)
    tip = np.column_stack(kin.forward(joints))
    tip_rate = np.einsum("nij,nj->ni", kin.forward_jacobian(joints), joint_rates)
    return {"time": time, "tip": tip, "tip_rate": tip_rate, "joints": joints, "joint_rates": joint_rates,
            "actuators": actuators, "actuator_rates": actuator_rates}


def _line_move(spec: PlanSpec, source: str, kin: Kinematics, phase, where: str, start: NDArray[np.float64]
               ) -> dict[str, NDArray[np.float64]]:
    joints = kin.cylinders_to_joints(start)
    here = np.array(kin.forward(joints))
    pitch = here[3] if phase.pitch is None else phase.pitch
    points = [(here[:3], float(here[3])), *phase.via, (phase.tip, float(pitch))]
    lengths = np.array([np.linalg.norm(b[0] - a[0]) for a, b in zip(points, points[1:])])
    if np.any(lengths < 1e-6):
        index = int(np.argmax(lengths < 1e-6))
        raise InputError(source, f"{where}.via" if phase.via else where,
                         f"phase {phase.name!r}: point {index + 1} of its line lies on the point before it")
    times = phase.duration * np.concatenate([[0.0], np.cumsum(lengths) / lengths.sum()])
    line = PlanSpec(spec.sample_time, float(start[3]), "keypoints", spec.ramp_fraction,
                    tuple(KeyPoint(float(t), tip, p) for t, (tip, p) in zip(times, points)))
    try:
        plan = plan_path(line, source, kin)
    except InputError as error:
        message = re.sub(r"at t = (\S+) s", r"\1 s into the phase", str(error).split(": ", 2)[-1])
        if phase.via:  # the inner key points are the line's start (0), via points (1, ...) and end
            message = message.replace("key point 0", "its start").replace("key point", "via point")
            message = message.replace(f"via point {len(phase.via) + 1}", "its end")
        raise InputError(source, where, f"phase {phase.name!r}: {message}") from None
    return {"time": plan.time, "tip": plan.tip, "tip_rate": plan.tip_rate, "joints": plan.joints,
            "joint_rates": plan.joint_rates, "actuators": plan.actuators, "actuator_rates": plan.actuator_rates}


def _reason(error: KinematicsError) -> str:
    return str(error).split(" (pose")[0]


def _arm_length(spec: PlanSpec, source: str, kin: Kinematics) -> float:
    lo, hi = kin.actuator_limits()
    if not lo[3] <= spec.tele_length <= hi[3]:
        raise InputError(source, "plan.tele_length_mm", f"{spec.tele_length * 1000:g} mm is outside the telescopic "
                         f"cylinder's stroke [{lo[3] * 1000:g}, {hi[3] * 1000:g}] mm")
    return float(kin.cylinders_to_joints([0.0, lo[1], lo[2], spec.tele_length, lo[4]])[3])


def _joint_rates(kin: Kinematics, joints: NDArray[np.float64], tip_rate: NDArray[np.float64]) -> NDArray[np.float64]:
    """Solve J(q) qdot = (xdot, ydot, zdot, pitchdot) with a3 held (its rate is zero)."""
    moving = [0, 1, 2, 4]
    jacobian = kin.forward_jacobian(joints)[:, :, moving]
    rates = np.zeros_like(joints)
    rates[:, moving] = np.linalg.solve(jacobian, tip_rate[:, :, None])[:, :, 0]
    return rates


def _pitch_profile(spec: PlanSpec, source: str, kin: Kinematics, a3: float):
    """A function (segment, s) -> (pitch, d pitch / d s)."""
    if spec.pitch_mode == "keypoints":
        pitches = [k.pitch for k in spec.keypoints]
        return lambda i, s: (pitches[i] + s * (pitches[i + 1] - pitches[i]), np.full_like(s, pitches[i + 1] - pitches[i]))
    nodes = np.linspace(0.0, 1.0, NODES_PER_SEGMENT)
    node_pitch = optimise_pitch(spec, source, kin, a3, nodes)
    splines = [not_a_knot_spline(nodes, node_pitch[i]) for i in range(len(spec.keypoints) - 1)]
    return lambda i, s: splines[i](s)


def not_a_knot_spline(x: NDArray[np.float64], y: NDArray[np.float64]
                      ) -> Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The cubic spline through the points (x increasing, at least four) with not-a-knot ends (the
    first two and the last two pieces one cubic each; de Boor, A Practical Guide to Splines, IV),
    as a function s -> (value, d value / d s): scipy.interpolate.CubicSpline's default, whose import
    took 0.6-1.4 s of every plan with an optimal pitch. Its slopes at the points solve the
    C2-continuity conditions; each piece is the cubic Hermite of its ends' values and slopes."""
    h = np.diff(x)
    secant = np.diff(y) / h
    n = len(x)
    system, right = np.zeros((n, n)), np.zeros(n)
    for i in range(1, n - 1):  # the second derivative continuous at x[i]
        system[i, i - 1:i + 2] = h[i], 2.0 * (h[i - 1] + h[i]), h[i - 1]
        right[i] = 3.0 * (h[i] * secant[i - 1] + h[i - 1] * secant[i])
    # the third derivative continuous at x[1] and x[n - 2]
    system[0, :2] = h[1], h[0] + h[1]
    right[0] = ((h[0] + 2.0 * (h[0] + h[1])) * h[1] * secant[0] + h[0] ** 2 * secant[1]) / (h[0] + h[1])
    system[-1, -2:] = h[-1] + h[-2], h[-2]
    right[-1] = (h[-1] ** 2 * secant[-2] + (2.0 * (h[-2] + h[-1]) + h[-1]) * h[-2] * secant[-1]) / (h[-2] + h[-1])
    slope = np.linalg.solve(system, right)
    c2 = (3.0 * secant - 2.0 * slope[:-1] - slope[1:]) / h
    c3 = (slope[:-1] + slope[1:] - 2.0 * secant) / h ** 2

    def evaluate(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        piece = np.clip(np.searchsorted(x, s, side="right") - 1, 0, n - 2)
        d = s - x[piece]
        value = y[piece] + d * (slope[piece] + d * (c2[piece] + d * c3[piece]))
        return value, slope[piece] + d * (2.0 * c2[piece] + 3.0 * d * c3[piece])

    return evaluate


def optimise_pitch(spec: PlanSpec, source: str, kin: Kinematics, a3: float, nodes: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """Pitch at the nodes of every segment, shape (segments, nodes): maximal distance of boom, arm and
    bucket cylinders from their stroke ends (a quartic penalty, steep near the ends, flat in the
    middle), with a small curvature penalty so that the pitch varies smoothly along the path."""
    import casadi as ca  # imported here, as is the twin: a plan with key-point pitch needs neither

    from .twin import Twin

    points = np.array([k.tip for k in spec.keypoints])
    segments = len(points) - 1
    tips = points[:-1, None, :] + nodes[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    guess = _initial_pitch(spec, source, kin, a3, tips)
    lo, hi = kin.actuator_limits()
    joint_lo, joint_hi = kin.joint_limits()
    twin = Twin.from_machine(load_machine())

    opti = ca.Opti()
    angles = opti.variable(3, segments * len(nodes))  # theta2, theta3, theta4 at every node
    cost = 0
    for column, (k, j) in enumerate(np.ndindex(segments, len(nodes))):
        theta2, theta3, theta4 = angles[0, column], angles[1, column], angles[2, column]
        q = ca.vertcat(0.0, theta2, theta3, a3, theta4)
        planar = twin.forward_expr(q)  # with theta1 = 0, x is the radius in the attachment plane
        radius, height = np.hypot(*tips[k, j, :2]), tips[k, j, 2]
        opti.subject_to([planar[0] == radius, planar[2] == height])
        lengths = twin.actuators_expr(q)
        for c in OPTIMISED_CYLINDERS:
            fraction = (lengths[c] - lo[c]) / (hi[c] - lo[c])
            opti.subject_to(opti.bounded(0.0, fraction, 1.0))
            cost += (2 * fraction - 1) ** 4 / (segments * len(nodes))
        for row, joint in enumerate((1, 2, 4)):
            opti.subject_to(opti.bounded(joint_lo[joint], angles[row, column], joint_hi[joint]))
        if j in (0, len(nodes) - 1):
            pinned = spec.keypoints[k + (j > 0)].pitch
            if pinned is not None:
                opti.subject_to(theta2 + theta3 + theta4 == pinned)
        if j == 0 and k > 0:  # the key point between two lines: one pose, or the references would jump
            opti.subject_to(angles[:, column] == angles[:, column - 1])
        if 0 < j < len(nodes) - 1:
            pitch = ca.sum1(angles[:, column - 1:column + 2])  # pitch at the nodes j-1, j, j+1
            curvature = (pitch[0] - 2 * pitch[1] + pitch[2]) * (len(nodes) - 1) ** 2
            cost += SMOOTHING * curvature ** 2 / (segments * len(nodes))
    opti.minimize(cost)
    start = kin.inverse(tips[..., 0], tips[..., 1], tips[..., 2], guess, a3).reshape(-1, 5)
    opti.set_initial(angles, start[:, [1, 2, 4]].T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-10})
    interrupted: list[int] = []
    try:
        with _noting_interrupts(interrupted):
            solution = opti.solve()
    except RuntimeError as error:
        if interrupted:  # CasADi reports a Ctrl-C inside IPOPT as a solver failure
            raise KeyboardInterrupt from None
        raise InputError(source, "plan.keypoints", f"the pitch optimisation failed ({opti.stats()['return_status']}): "
                         f"try plan.pitch = 'keypoints' with a pitch_deg at every key point") from error
    return solution.value(ca.sum1(angles)).reshape(segments, len(nodes))


def _initial_pitch(spec: PlanSpec, source: str, kin: Kinematics, a3: float, tips: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """At every node, the scanned pitch with the largest smallest stroke margin (a feasible start)."""
    shape = tips.shape[:2] + (len(PITCH_SCAN),)
    _, act, feasible = kin.inverse_feasible(tips[..., 0, None], tips[..., 1, None], tips[..., 2, None], PITCH_SCAN, a3)
    lo, hi = kin.actuator_limits()
    fraction = ((np.where(feasible[..., None], act, lo) - lo) / (hi - lo))[..., list(OPTIMISED_CYLINDERS)]
    margin = np.minimum(fraction, 1.0 - fraction).min(axis=-1)
    score = np.where(feasible, margin, -np.inf).reshape(shape)
    best = score.argmax(axis=-1)
    unreachable = list(zip(*np.nonzero(~np.isfinite(score.max(axis=-1)))))
    # an unreachable key point is the cause of the line to it failing: report it first
    for k, j in sorted(unreachable, key=lambda node: node[1] not in (0, shape[1] - 1)):
        at_keypoint = j in (0, shape[1] - 1)
        index = k + (j > 0) if at_keypoint else k + 1
        tip_mm = ", ".join(f"{v * 1000:g}" for v in tips[k, j])
        where = "this key point" if at_keypoint else f"({tip_mm}) mm on the way from key point {k} to {k + 1}"
        raise InputError(source, f"plan.keypoints[{index}]" + (".tip_mm" if at_keypoint else ""),
                         f"no bucket pitch reaches {where} within the joint and stroke limits with "
                         f"plan.tele_length_mm = {spec.tele_length * 1000:g} mm"
                         + (f" (tip at ({tip_mm}) mm)" if at_keypoint else ""))
    return PITCH_SCAN[best]
