"""Figures of a plan: joint angles, cylinder lengths, the tip path in the XZ plane (the paper's
Figs. 7-9), with the machine drawn at the first and last pose; and of a run.

Each figure is drawn once, at the resolution it is written in, with its axes placed when it is
made (cosim.figure_canvas: fixed margins in inches, an axis makes only the ticks within its view,
an x label goes where matplotlib's search put it). Time series longer than four samples per pixel
column are drawn through the samples that cover the same pixels (`envelope`). A run's figures are prepared from the plan before the
run's columns exist (`RunFigures`), so that the figure worker does that while the FMUs step.
bench/figures.py measures all of it."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.text import Text
from numpy.typing import NDArray

from .figure_canvas import Margins, new_figure, save
from .kinematics import Kinematics
from .machine import CYLINDERS
from .planning import Plan

# Symbols in Unicode (DejaVu Sans has them), not mathtext: its parser takes 0.4 s to build in every
# process that draws one.
JOINT_LABELS = ("\u03b8\u2081 swing", "\u03b8\u2082 boom", "\u03b8\u2083 arm", "\u03b8\u2084 bucket")
ARM_LENGTH = "a\u2083"
# Bodies as chains of pins, for drawing the attachment.
BODIES = (("C", "B", "D", "F"), ("F", "E", "G"), ("G", "H", "K"), ("K", "J"), ("J", "L"), ("G", "L", "tip"))
CYLINDER_PINS = (("A", "B"), ("D", "E"), ("H", "J"))


def envelope(x: NDArray[np.float64], y: NDArray[np.float64], columns: int
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The samples of the line (x increasing) that a plot `columns` pixels wide needs: in each
    pixel column of x's range its first, lowest, highest and last sample, in order (M4, Jugel et
    al., VLDB 2014): the line through them covers the pixels of the line through all samples, so
    every peak stays. All samples when there are at most four per column."""
    count = len(x)
    if count <= 4 * columns or not x[-1] > x[0]:
        return x, y
    bins = np.minimum(((x - x[0]) * (columns / (x[-1] - x[0]))).astype(np.intp), columns - 1)
    first = np.flatnonzero(np.diff(bins, prepend=-1))
    last = np.append(first[1:] - 1, count - 1)
    by_value = np.lexsort((y, bins))  # within each column from the lowest sample to the highest
    keep = np.unique(np.concatenate([first, last, by_value[first], by_value[last]]))
    return x[keep], y[keep]


def _series(axis, x: NDArray[np.float64], y: NDArray[np.float64], *args, **kwargs) -> None:
    """axis.plot of a time series, through the samples its width in pixels needs (envelope)."""
    axis.plot(*envelope(np.asarray(x), np.asarray(y), max(1, int(axis.bbox.width))), *args, **kwargs)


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
    figure, ((angles,), (arm,)) = new_figure(8, 6, 2, 1, Margins(height_gap=0.25), sharex=True, height_ratios=(3, 1))
    for label, column in zip(JOINT_LABELS, (0, 1, 2, 4)):
        _series(angles, plan.time, np.degrees(plan.joints[:, column]), label=label)
    angles.set_ylabel("joint angle [deg]")
    angles.legend(loc="best", fontsize="small")
    _series(arm, plan.time, plan.joints[:, 3] * 1000.0, color="tab:purple", label=f"{ARM_LENGTH} arm length")
    arm.set_ylabel(f"{ARM_LENGTH} [mm]")
    arm.set_xlabel("time [s]")
    for axis in (angles, arm):
        axis.grid(True, alpha=0.3)
        _keypoint_lines(axis, plan)
    angles.set_title(f"{title}: joint angles")
    return save(figure, path)


def _cylinder_lengths(plan: Plan, kin: Kinematics, path: Path, title: str) -> Path:
    lo, hi = kin.actuator_limits()
    figure, axes = new_figure(9, 6, 2, 2, Margins(top=0.75, height_gap=0.45), sharex=True)
    for index, (axis, name) in enumerate(zip(axes.flat, CYLINDERS), start=1):
        _series(axis, plan.time, plan.actuators[:, index] * 1000.0, color=f"C{index}")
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
    return save(figure, path)


def _tip_path(plan: Plan, kin: Kinematics, path: Path, title: str) -> Path:
    figure, ((axis,),) = new_figure(9, 6)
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
    return save(figure, path)


def _draw_machine(axis, kin: Kinematics, q: np.ndarray, shade: str, label: str | None) -> None:
    """The attachment in one pose: its bodies as one line (the chains apart), its cylinders as
    another, thicker and lighter."""
    pins = {name: point * 1000.0 for name, point in kin.pins(q).items()}
    gap = np.full((1, 2), np.nan)
    bodies = np.concatenate([row for body in BODIES for row in (np.array([pins[name] for name in body]), gap)])
    cylinders = np.concatenate([row for ends in CYLINDER_PINS for row in (np.array([pins[name] for name in ends]), gap)])
    axis.plot(bodies[:, 0], bodies[:, 1], "-", color=shade, linewidth=1.5, label=label)
    axis.plot(cylinders[:, 0], cylinders[:, 1], "-", color=shade, linewidth=4, alpha=0.5, solid_capstyle="butt")


RUN_FIGURES = ("snapshots", "tip_path_xz", "cylinder_lengths", "joint_angles", "pressures", "pump", "soil_payload")
Columns = dict[str, np.ndarray]
Ground = tuple[np.ndarray, np.ndarray] | None
Finish = Callable[[Columns, Ground], None]  # a prepared figure's curves of the run's columns
TICKS_MADE = 5  # per axis when prepared: the dig cycle's axes draw 2 to 8, most 5 to 8; the rest made as drawn


class RunFigures:
    """The co-simulation's figures: tip path against the plan, cylinders against their references,
    joint angles, pressures, pump, soil and payload; with phases and kin, the machine at every
    phase's end. Made in two steps: prepared from the plan (figures, axes, their labels and
    titles, the plan's curves, the ticks their axes will draw, the texts laid out: what does not
    depend on the run, about a third of the figures' cost, which cosim.figure_worker spends while
    the FMUs step), then finished with the run's columns and written, each figure once."""

    def __init__(self, plan: Plan, title: str, kin: Kinematics | None = None, names: tuple[str, ...] = RUN_FIGURES):
        pressures = [(f"hydraulics.{c}.{side}", f"{c} {side}") for c in CYLINDERS for side in ("pA", "pB")]
        prepare: dict[str, Callable[[], tuple[Figure, Finish]]] = {
            "snapshots": lambda: _snapshots(plan, kin, title),
            "tip_path_xz": lambda: _run_tip_path(plan, title),
            "cylinder_lengths": lambda: _run_cylinders(plan, title),
            "joint_angles": lambda: _run_joints(plan, title),
            "pressures": lambda: _curves(pressures + [("hydraulics.pump.pressure", "pump")], 1e-5, "pressure [bar]",
                                         f"{title}: chamber and pump pressures"),
            "pump": lambda: _pump(title),
            "soil_payload": lambda: _soil(title),
        }
        unknown = set(names) - set(prepare)
        if unknown:
            raise ValueError(f"no run figure named {sorted(unknown)[0]!r}: one of {', '.join(RUN_FIGURES)}")
        with_snapshots = kin is not None and len(plan.phase_names) > 1
        self._prepared = {name: _ready(*prepare[name]()) for name in RUN_FIGURES
                          if name in names and (name != "snapshots" or with_snapshots)}

    def write(self, columns: Columns, directory: Path, ground: Ground = None,
              names: tuple[str, ...] = RUN_FIGURES) -> list[Path]:
        """The prepared figures among names finished and written into directory, in RUN_FIGURES' order."""
        directory.mkdir(parents=True, exist_ok=True)
        written = []
        for name in [name for name in self._prepared if name in names]:
            figure, finish = self._prepared.pop(name)
            finish(columns, ground)
            written.append(save(figure, directory / f"{name}.png"))
        return written


def run_figures(columns: Columns, plan: Plan, directory: Path, title: str, kin: Kinematics | None = None,
                ground: Ground = None, names: tuple[str, ...] = RUN_FIGURES) -> list[Path]:
    """RunFigures prepared and written at once (names: those of RUN_FIGURES to draw)."""
    return RunFigures(plan, title, kin, names).write(columns, directory, ground)


def _ready(figure: Figure, finish: Finish) -> tuple[Figure, Finish]:
    """The figure's ticks made and its texts laid out (the layouts are cached per text and
    renderer, and the renderer is the one its canvas draws with): what its drawing would do first."""
    renderer = figure.canvas.get_renderer()
    for axes in figure.axes:
        axes.xaxis.get_major_ticks(TICKS_MADE)
        axes.yaxis.get_major_ticks(TICKS_MADE)
        if not axes.yaxis.label.get_text():  # nothing to place
            axes.yaxis.set_label_coords(0.0, 0.5)
    for text in figure.findobj(lambda artist: isinstance(artist, Text) and artist.get_visible() and artist.get_text()):
        text.get_window_extent(renderer)
    return figure, finish


def _snapshots(plan: Plan, kin: Kinematics, title: str) -> tuple[Figure, Finish]:
    """The machine as simulated at the start and at the end of every phase (the paper's Fig. 13),
    in its attachment plane, with the ground: panels of one scale, so their axes are shared and
    labelled at the figure's edges."""
    times = plan.keypoint_times
    labels = ["start"] + list(plan.phase_names)
    count = len(times)
    cols = 4
    rows = (count + cols - 1) // cols
    figure, axes = new_figure(4 * cols, 3.2 * rows, rows, cols, Margins(left=0.75, bottom=0.5, top=0.6, width_gap=0.2,
                                                                        height_gap=0.35), sharex=True, sharey=True)
    for axis in axes.flat[:count]:
        axis.set_xlim(-500, 10000)
        axis.set_ylim(-2500, 7000)
        axis.set_aspect("equal")
        axis.grid(True, alpha=0.3)
    for column in range(cols):
        lowest = axes[(count - 1 - column) // cols, column] if column < count else None
        if lowest is not None:
            lowest.xaxis.set_tick_params(labelbottom=True)  # a panel above an empty place shows the scale
            lowest.set_xlabel("x in the attachment plane [mm]", fontsize="x-small")
    for axis in axes[:, 0]:
        axis.set_ylabel("z [mm]", fontsize="x-small")
    for axis in list(axes.flat)[count:]:
        axis.axis("off")
    figure.suptitle(f"{title}: the machine at the end of each phase")

    def finish(columns: Columns, ground: Ground) -> None:
        joints = np.column_stack([columns[f"mechanics.joint.{joint}"]
                                  for joint in ("theta1", "theta2", "theta3", "a3", "theta4")])
        for axis, t, label in zip(axes.flat, times, labels):
            index = min(np.searchsorted(columns["time"], t - 1e-9), len(columns["time"]) - 1)
            if ground is not None:
                axis.fill_between(ground[0] * 1000.0, ground[1] * 1000.0, ground[1].min() * 1000.0 - 1000.0,
                                  color="burlywood", alpha=0.5, linewidth=0)
            _draw_machine(axis, kin, joints[index], "0.15", None)
            swing = np.degrees(joints[index, 0])
            axis.set_title(f"t = {columns['time'][index]:.0f} s: {label} (swing {swing:.0f} deg)", fontsize="small")
    return figure, finish


def _run_tip_path(plan: Plan, title: str) -> tuple[Figure, Finish]:
    figure, ((xz,), (error,)) = new_figure(9, 7, 2, 1, height_ratios=(2, 1))
    xz.set_xlabel("x (radial, in the attachment plane) [mm]")
    xz.set_ylabel("z [mm]")
    xz.set_aspect("equal", adjustable="datalim")
    xz.grid(True, alpha=0.3)
    xz.set_title(f"{title}: bucket tip path")
    error.set_xlabel("time [s]")
    error.set_ylabel("tip error [mm]")
    error.grid(True, alpha=0.3)

    def finish(columns: Columns, ground: Ground) -> None:
        radius = np.hypot(columns["mechanics.tip.x"], columns["mechanics.tip.y"])
        planned = np.hypot(columns["plan.tip.x"], columns["plan.tip.y"])
        xz.plot(planned * 1000.0, columns["plan.tip.z"] * 1000.0, "--", color="tab:red", label="plan")
        xz.plot(radius * 1000.0, columns["mechanics.tip.z"] * 1000.0, color="tab:blue", label="co-simulation")
        targets = np.array([np.interp(plan.keypoint_times, plan.time, plan.tip[:, i]) for i in range(3)])
        xz.plot(np.hypot(targets[0], targets[1]) * 1000.0, targets[2] * 1000.0, "o", color="tab:red", markersize=5,
                markerfacecolor="none", label="targets (key points)")
        xz.legend(fontsize="small")
        for axis, label in (("x", "x"), ("z", "z")):
            _series(error, columns["time"], (columns[f"mechanics.tip.{axis}"] - columns[f"plan.tip.{axis}"]) * 1000.0,
                    label=f"error in {label}")
        error.legend(fontsize="small")
    return figure, finish


def _run_cylinders(plan: Plan, title: str) -> tuple[Figure, Finish]:
    figure, axes = new_figure(9, 6, 2, 2, Margins(top=0.75, height_gap=0.45), sharex=True)
    for index, (axis, name) in enumerate(zip(axes.flat, CYLINDERS), start=1):
        _series(axis, plan.time, plan.actuators[:, index] * 1000.0, "--", color="0.4", label="reference")
        axis.set_title(f"{name} cylinder", fontsize="medium")
        axis.set_ylabel("length [mm]")
        axis.grid(True, alpha=0.3)
    for axis in axes[1]:
        axis.set_xlabel("time [s]")
    figure.suptitle(f"{title}: cylinder lengths against their references")

    def finish(columns: Columns, ground: Ground) -> None:
        for index, (axis, name) in enumerate(zip(axes.flat, CYLINDERS), start=1):
            _series(axis, columns["time"], columns[f"mechanics.{name}.length"] * 1000.0, color=f"C{index}",
                    label="actual")
            axis.legend(fontsize="x-small")
    return figure, finish


def _run_joints(plan: Plan, title: str) -> tuple[Figure, Finish]:
    """The joint angles against the plan's (dashed), the telescope's a3 below."""
    figure, ((angles,), (arm,)) = new_figure(9, 6, 2, 1, Margins(height_gap=0.25), sharex=True, height_ratios=(3, 1))
    names = ("theta1", "theta2", "theta3", "theta4")
    angles.set_ylabel("joint angle [deg]")
    arm.set_ylabel(f"{ARM_LENGTH} [mm]")
    arm.set_xlabel("time [s]")
    for axis in (angles, arm):
        axis.grid(True, alpha=0.3)
        _keypoint_lines(axis, plan)
    angles.set_title(f"{title}: joint angles against the plan")

    def finish(columns: Columns, ground: Ground) -> None:
        for index, (label, column) in enumerate(zip(JOINT_LABELS, (0, 1, 2, 4))):
            _series(angles, plan.time, np.degrees(plan.joints[:, column]), "--", color=f"C{index}", linewidth=0.9)
            _series(angles, columns["time"], np.degrees(columns[f"mechanics.joint.{names[index]}"]), color=f"C{index}",
                    label=label)
        angles.plot([], [], "--", color="0.4", linewidth=0.9, label="plan")
        angles.legend(fontsize="x-small", ncol=5)
        _series(arm, plan.time, plan.joints[:, 3] * 1000.0, "--", color="tab:purple", linewidth=0.9)
        _series(arm, columns["time"], columns["mechanics.joint.a3"] * 1000.0, color="tab:purple")
    return figure, finish


def _pump(title: str) -> tuple[Figure, Finish]:
    return _stacked([("pump flow [L/min]", [("hydraulics.pump.flow", 60000.0, None)]),
                     ("pump power [kW]", [("hydraulics.pump.power", 1e-3, None)])], f"{title}: pump")


def _soil(title: str) -> tuple[Figure, Finish]:
    forces = [(f"mechanics.soil.force_{axis}", 1e-3, f"force {axis}") for axis in ("x", "z")]
    return _stacked([("soil force [kN]", forces), ("payload [kg]", [("mechanics.payload.mass", 1.0, None)])],
                    f"{title}: soil force on the tip and payload")


def _stacked(panels, title: str) -> tuple[Figure, Finish]:
    """Panels over a shared time axis; each panel: (y label, [(column, scale, legend label or None)])."""
    figure, axes = new_figure(8, 2.5 * len(panels), len(panels), 1, Margins(height_gap=0.2), sharex=True)
    for (axis,), (ylabel, curves) in zip(axes, panels):
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)

    def finish(columns: Columns, ground: Ground) -> None:
        for (axis,), (ylabel, curves) in zip(axes, panels):
            for column, scale, label in curves:
                _series(axis, columns["time"], columns[column] * scale, label=label)
            if any(label for _, _, label in curves):
                axis.legend(fontsize="small")
    return figure, finish


def _curves(names, scale: float, ylabel: str, title: str) -> tuple[Figure, Finish]:
    figure, ((axis,),) = new_figure(9, 5)
    axis.set_xlabel("time [s]")
    axis.set_ylabel(ylabel)
    axis.grid(True, alpha=0.3)
    axis.set_title(title)

    def finish(columns: Columns, ground: Ground) -> None:
        for column, label in names:
            _series(axis, columns["time"], columns[column] * scale, label=label)
        axis.legend(fontsize="x-small", ncol=3)
    return figure, finish


def reference_figure(time: np.ndarray, tip_distance_mm: np.ndarray, pressure_difference_bar: np.ndarray, plan: Plan,
                     path: Path, title: str) -> Path:
    """The co-simulation against its monolithic reference over time: the tip's distance and the
    largest port-pressure difference of any port (log scales: they span decades)."""
    figure, ((tip,), (pressure,)) = new_figure(9, 5.5, 2, 1, Margins(left=1.0, height_gap=0.2), sharex=True)
    _series(tip, time, np.maximum(tip_distance_mm, 1e-6), color="tab:blue")
    tip.set_yscale("log")
    tip.set_ylabel("tip distance [mm]")
    _series(pressure, time, np.maximum(pressure_difference_bar, 1e-6), color="tab:red")
    pressure.set_yscale("log")
    pressure.set_ylabel("largest port pressure\ndifference [bar]")
    pressure.set_xlabel("time [s]")
    for axis in (tip, pressure):
        axis.grid(True, which="both", alpha=0.3)
        _keypoint_lines(axis, plan)
    for start, name in zip(plan.keypoint_times, plan.phase_names):
        tip.annotate(name, (start, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                     textcoords="offset points", fontsize="x-small", color="0.4")
    tip.set_title(f"{title}: co-simulation against the monolithic reference")
    return save(figure, path)
