"""Figures of a plan: joint angles, cylinder lengths, the tip path in the XZ plane (the paper's
Figs. 7-9), with the machine drawn at the first and last pose."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .kinematics import Kinematics  # noqa: E402
from .machine import CYLINDERS  # noqa: E402
from .planning import Plan  # noqa: E402

JOINT_LABELS = (r"$\theta_1$ swing", r"$\theta_2$ boom", r"$\theta_3$ arm", r"$\theta_4$ bucket")
# Bodies as chains of pins, for drawing the attachment.
BODIES = (("C", "B", "D", "F"), ("F", "E", "G"), ("G", "H", "K"), ("K", "J"), ("J", "L"), ("G", "L", "tip"))
CYLINDER_PINS = (("A", "B"), ("D", "E"), ("H", "J"))


def plan_figures(plan: Plan, kin: Kinematics, directory: Path, title: str) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    return [
        _joint_angles(plan, directory / "joint_angles.png", title),
        _cylinder_lengths(plan, kin, directory / "cylinder_lengths.png", title),
        _tip_path(plan, kin, directory / "tip_path_xz.png", title),
    ]


def _keypoint_lines(axis, plan: Plan) -> None:
    for t in plan.keypoint_times:
        axis.axvline(t, color="0.8", linewidth=0.8, zorder=0)


def _joint_angles(plan: Plan, path: Path, title: str) -> Path:
    figure, (angles, arm) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, height_ratios=(3, 1))
    for label, column in zip(JOINT_LABELS, (0, 1, 2, 4)):
        angles.plot(plan.time, np.degrees(plan.joints[:, column]), label=label)
    angles.set_ylabel("joint angle [deg]")
    angles.legend(loc="best", fontsize="small")
    arm.plot(plan.time, plan.joints[:, 3] * 1000.0, color="tab:purple", label="$a_3$ arm length")
    arm.set_ylabel("$a_3$ [mm]")
    arm.set_xlabel("time [s]")
    for axis in (angles, arm):
        axis.grid(True, alpha=0.3)
        _keypoint_lines(axis, plan)
    angles.set_title(f"{title}: joint angles")
    return _save(figure, path)


def _cylinder_lengths(plan: Plan, kin: Kinematics, path: Path, title: str) -> Path:
    lo, hi = kin.actuator_limits()
    figure, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for index, (axis, name) in enumerate(zip(axes.flat, CYLINDERS), start=1):
        axis.plot(plan.time, plan.actuators[:, index] * 1000.0, color=f"C{index}")
        axis.axhspan(lo[index] * 1000.0, hi[index] * 1000.0, color="0.93", zorder=0, label="stroke")
        pad = 0.05 * (hi[index] - lo[index]) * 1000.0
        axis.set_ylim(lo[index] * 1000.0 - pad, hi[index] * 1000.0 + pad)
        axis.set_title(f"{name} cylinder", fontsize="medium")
        axis.set_ylabel("length [mm]")
        axis.grid(True, alpha=0.3)
        _keypoint_lines(axis, plan)
    for axis in axes[1]:
        axis.set_xlabel("time [s]")
    figure.suptitle(f"{title}: cylinder lengths (pin to pin; grey band = stroke)")
    return _save(figure, path)


def _tip_path(plan: Plan, kin: Kinematics, path: Path, title: str) -> Path:
    figure, axis = plt.subplots(figsize=(9, 6))
    for index, shade in ((0, "0.55"), (len(plan.time) - 1, "0.2")):
        _draw_machine(axis, kin, plan.joints[index], shade, f"pose at t = {plan.time[index]:.1f} s")
    radius = np.hypot(plan.tip[:, 0], plan.tip[:, 1])
    axis.plot(radius * 1000.0, plan.tip[:, 2] * 1000.0, color="tab:red", linewidth=2, label="planned tip path")
    keys = np.searchsorted(plan.time, plan.keypoint_times).clip(0, len(plan.time) - 1)
    axis.plot(radius[keys] * 1000.0, plan.tip[keys, 2] * 1000.0, "o", color="tab:red", label="key points")
    axis.axhline(0.0, color="saddlebrown", linewidth=1, label="ground (z = 0)")
    axis.set_xlabel("x (radial, in the attachment plane) [mm]")
    axis.set_ylabel("z [mm]")
    axis.set_aspect("equal", adjustable="datalim")
    axis.grid(True, alpha=0.3)
    axis.legend(loc="best", fontsize="small")
    axis.set_title(f"{title}: bucket tip path in the XZ plane")
    return _save(figure, path)


def _draw_machine(axis, kin: Kinematics, q: np.ndarray, shade: str, label: str) -> None:
    pins = {name: point * 1000.0 for name, point in kin.pins(q).items()}
    for number, body in enumerate(BODIES):
        xz = np.array([pins[name] for name in body])
        axis.plot(xz[:, 0], xz[:, 1], "-", color=shade, linewidth=1.5, label=label if number == 0 else None)
    for base, rod in CYLINDER_PINS:
        xz = np.array([pins[base], pins[rod]])
        axis.plot(xz[:, 0], xz[:, 1], "-", color=shade, linewidth=4, alpha=0.5, solid_capstyle="butt")


def _save(figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def run_figures(columns: dict[str, np.ndarray], plan: Plan, directory: Path, title: str,
                kin: Kinematics | None = None, ground: tuple[np.ndarray, np.ndarray] | None = None) -> list[Path]:
    """The co-simulation's figures: tip path against the plan, cylinders against their references,
    joint angles, pressures, pump, soil and payload; with phases, the machine at every phase's end."""
    directory.mkdir(parents=True, exist_ok=True)
    time = columns["time"]
    snapshots = []
    if kin is not None and len(plan.phase_names) > 1:
        snapshots.append(_snapshots(columns, plan, kin, ground, directory / "snapshots.png", title))
    return snapshots + [
        _run_tip_path(columns, plan, directory / "tip_path_xz.png", title),
        _run_cylinders(columns, plan, directory / "cylinder_lengths.png", title),
        _run_joints(columns, plan, directory / "joint_angles.png", title),
        _series(time, [(f"hydraulics.{c}.{side}", f"{c} {side}") for c in CYLINDERS for side in ("pA", "pB")]
                + [("hydraulics.pump.pressure", "pump")], columns, 1e-5, "pressure [bar]",
                directory / "pressures.png", f"{title}: chamber and pump pressures"),
        _pump(columns, directory / "pump.png", title),
        _soil(columns, directory / "soil_payload.png", title),
    ]


def _snapshots(columns, plan: Plan, kin: Kinematics, ground, path: Path, title: str) -> Path:
    """The machine as simulated at the start and at the end of every phase (the paper's Fig. 13),
    in its attachment plane, with the ground."""
    times = plan.keypoint_times
    labels = ["start"] + list(plan.phase_names)
    count = len(times)
    cols = 4
    figure, axes = plt.subplots((count + cols - 1) // cols, cols, figsize=(4 * cols, 3.2 * ((count + cols - 1) // cols)),
                                squeeze=False)
    joints = np.column_stack([columns[f"mechanics.joint.{j}"] for j in ("theta1", "theta2", "theta3", "a3", "theta4")])
    for axis, t, label in zip(axes.flat, times, labels):
        index = min(np.searchsorted(columns["time"], t - 1e-9), len(columns["time"]) - 1)
        if ground is not None:
            axis.fill_between(ground[0] * 1000.0, ground[1] * 1000.0, ground[1].min() * 1000.0 - 1000.0,
                              color="burlywood", alpha=0.5, linewidth=0)
        _draw_machine(axis, kin, joints[index], "0.15", None)
        swing = np.degrees(joints[index, 0])
        axis.set_title(f"t = {columns['time'][index]:.0f} s: {label} (swing {swing:.0f} deg)", fontsize="small")
        axis.set_xlim(-500, 10000)
        axis.set_ylim(-2500, 7000)
        axis.set_aspect("equal")
        axis.grid(True, alpha=0.3)
        axis.set_xlabel("x in the attachment plane [mm]", fontsize="x-small")
        axis.set_ylabel("z [mm]", fontsize="x-small")
    for axis in list(axes.flat)[count:]:
        axis.axis("off")
    figure.suptitle(f"{title}: the machine at the end of each phase")
    return _save(figure, path)


def _run_tip_path(columns, plan: Plan, path: Path, title: str) -> Path:
    figure, (xz, error) = plt.subplots(2, 1, figsize=(9, 7), height_ratios=(2, 1))
    radius = np.hypot(columns["mechanics.tip.x"], columns["mechanics.tip.y"])
    planned = np.hypot(columns["plan.tip.x"], columns["plan.tip.y"])
    xz.plot(planned * 1000.0, columns["plan.tip.z"] * 1000.0, "--", color="tab:red", label="plan")
    xz.plot(radius * 1000.0, columns["mechanics.tip.z"] * 1000.0, color="tab:blue", label="co-simulation")
    targets = np.array([np.interp(plan.keypoint_times, plan.time, plan.tip[:, i]) for i in range(3)])
    xz.plot(np.hypot(targets[0], targets[1]) * 1000.0, targets[2] * 1000.0, "o", color="tab:red", markersize=5,
            markerfacecolor="none", label="targets (key points)")
    xz.set_xlabel("x (radial, in the attachment plane) [mm]")
    xz.set_ylabel("z [mm]")
    xz.set_aspect("equal", adjustable="datalim")
    xz.legend(fontsize="small")
    xz.grid(True, alpha=0.3)
    xz.set_title(f"{title}: bucket tip path")
    for axis, label in (("x", "x"), ("z", "z")):
        error.plot(columns["time"], (columns[f"mechanics.tip.{axis}"] - columns[f"plan.tip.{axis}"]) * 1000.0,
                   label=f"error in {label}")
    error.set_xlabel("time [s]")
    error.set_ylabel("tip error [mm]")
    error.legend(fontsize="small")
    error.grid(True, alpha=0.3)
    return _save(figure, path)


def _run_cylinders(columns, plan: Plan, path: Path, title: str) -> Path:
    figure, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for index, (axis, name) in enumerate(zip(axes.flat, CYLINDERS), start=1):
        axis.plot(plan.time, plan.actuators[:, index] * 1000.0, "--", color="0.4", label="reference")
        axis.plot(columns["time"], columns[f"mechanics.{name}.length"] * 1000.0, color=f"C{index}", label="actual")
        axis.set_title(f"{name} cylinder", fontsize="medium")
        axis.set_ylabel("length [mm]")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize="x-small")
    for axis in axes[1]:
        axis.set_xlabel("time [s]")
    figure.suptitle(f"{title}: cylinder lengths against their references")
    return _save(figure, path)


def _run_joints(columns, plan: Plan, path: Path, title: str) -> Path:
    """The joint angles against the plan's (dashed), the telescope's a3 below."""
    figure, (angles, arm) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, height_ratios=(3, 1))
    for index, (label, column) in enumerate(zip(JOINT_LABELS, (0, 1, 2, 4))):
        name = ("theta1", "theta2", "theta3", "theta4")[index]
        angles.plot(plan.time, np.degrees(plan.joints[:, column]), "--", color=f"C{index}", linewidth=0.9)
        angles.plot(columns["time"], np.degrees(columns[f"mechanics.joint.{name}"]), color=f"C{index}", label=label)
    angles.plot([], [], "--", color="0.4", linewidth=0.9, label="plan")
    angles.set_ylabel("joint angle [deg]")
    angles.legend(fontsize="x-small", ncol=5)
    arm.plot(plan.time, plan.joints[:, 3] * 1000.0, "--", color="tab:purple", linewidth=0.9)
    arm.plot(columns["time"], columns["mechanics.joint.a3"] * 1000.0, color="tab:purple")
    arm.set_ylabel("$a_3$ [mm]")
    arm.set_xlabel("time [s]")
    for axis in (angles, arm):
        axis.grid(True, alpha=0.3)
        _keypoint_lines(axis, plan)
    angles.set_title(f"{title}: joint angles against the plan")
    return _save(figure, path)


def _pump(columns, path: Path, title: str) -> Path:
    return _stacked(columns, [("pump flow [L/min]", [("hydraulics.pump.flow", 60000.0, None)]),
                              ("pump power [kW]", [("hydraulics.pump.power", 1e-3, None)])], path, f"{title}: pump")


def _soil(columns, path: Path, title: str) -> Path:
    forces = [(f"mechanics.soil.force_{axis}", 1e-3, f"force {axis}") for axis in ("x", "z")]
    return _stacked(columns, [("soil force [kN]", forces), ("payload [kg]", [("mechanics.payload.mass", 1.0, None)])],
                    path, f"{title}: soil force on the tip and payload")


def _stacked(columns, panels, path: Path, title: str) -> Path:
    """Panels over a shared time axis; each panel: (y label, [(column, scale, legend label or None)])."""
    figure, axes = plt.subplots(len(panels), 1, figsize=(8, 2.5 * len(panels)), sharex=True)
    for axis, (ylabel, curves) in zip(axes, panels):
        for column, scale, label in curves:
            axis.plot(columns["time"], columns[column] * scale, label=label)
        if any(label for _, _, label in curves):
            axis.legend(fontsize="small")
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title)
    return _save(figure, path)


def _series(time, names, columns, scale: float, ylabel: str, path: Path, title: str) -> Path:
    figure, axis = plt.subplots(figsize=(9, 5))
    for column, label in names:
        axis.plot(time, columns[column] * scale, label=label)
    axis.set_xlabel("time [s]")
    axis.set_ylabel(ylabel)
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize="x-small", ncol=3)
    axis.set_title(title)
    return _save(figure, path)


def reference_figure(time: np.ndarray, tip_distance_mm: np.ndarray, pressure_difference_bar: np.ndarray, plan: Plan,
                     path: Path, title: str) -> Path:
    """The co-simulation against its monolithic reference over time: the tip's distance and the
    largest port-pressure difference of any port (log scales: they span decades)."""
    figure, (tip, pressure) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    tip.semilogy(time, np.maximum(tip_distance_mm, 1e-6), color="tab:blue")
    tip.set_ylabel("tip distance [mm]")
    pressure.semilogy(time, np.maximum(pressure_difference_bar, 1e-6), color="tab:red")
    pressure.set_ylabel("largest port pressure\ndifference [bar]")
    pressure.set_xlabel("time [s]")
    for axis in (tip, pressure):
        axis.grid(True, which="both", alpha=0.3)
        _keypoint_lines(axis, plan)
    for start, name in zip(plan.keypoint_times, plan.phase_names):
        tip.annotate(name, (start, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                     textcoords="offset points", fontsize="x-small", color="0.4")
    tip.set_title(f"{title}: co-simulation against the monolithic reference")
    return _save(figure, path)
