"""Figures drawn once, at the resolution they are written in, on an Agg canvas (no pyplot), with
their axes placed when they are made (fixed margins in inches), written by cosim.png: the layout
of cosim.plots and cosim.sweep_plots. tight_layout measured every text by drawing the figure once
more, and a figure made at another resolution than it was saved at laid out its text twice. Where
a margin depends on texts that vary (names, units, tick labels of the data), `text_size` measures
them with the canvas's renderer, without drawing."""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.ticker import AutoLocator, LogLocator
from matplotlib.transforms import ScaledTranslation

from .png import write_png

DPI = 120  # the figures' resolution, dots per inch
# An x axis's label, points below its axes: where matplotlib put it under tick labels of 10 pt
# DejaVu Sans (tick 3.5 + pad 3.5 + the labels' line + label pad 4), for every axes of these
# figures; placed there, the axis does not lay its tick labels out twice more to find it.
XLABEL_BELOW = 21.0


@dataclass(frozen=True)
class Margins:
    """Where a figure's axes go, inches: the margins around the panels and the gaps between them
    (room for the tick labels, the axis labels and the titles at the default font sizes)."""
    left: float = 0.85
    right: float = 0.25
    bottom: float = 0.6
    top: float = 0.4
    width_gap: float = 0.85
    height_gap: float = 0.6

    def figure_size(self, axes_width: float, axes_height: float, rows: int = 1, cols: int = 1) -> tuple[float, float]:
        """(width, height) inches of a figure of rows x cols axes of this size, these margins around."""
        return (self.left + self.right + cols * axes_width + (cols - 1) * self.width_gap,
                self.bottom + self.top + rows * axes_height + (rows - 1) * self.height_gap)


def new_figure(width: float, height: float, rows: int = 1, cols: int = 1, margins: Margins = Margins(),
               **grid) -> tuple[Figure, np.ndarray]:
    """A figure of rows x cols axes in fixed places (grid: height_ratios, sharex, sharey); titles at
    the top of their axes (no search for tick labels above them: no axes here has any)."""
    figure = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(figure)
    ratios = grid.pop("height_ratios", None)
    axes_width = (width - margins.left - margins.right - (cols - 1) * margins.width_gap) / cols
    axes_height = (height - margins.bottom - margins.top - (rows - 1) * margins.height_gap) / rows
    spec = figure.add_gridspec(rows, cols, left=margins.left / width, right=1.0 - margins.right / width,
                               bottom=margins.bottom / height, top=1.0 - margins.top / height,
                               wspace=margins.width_gap / axes_width, hspace=margins.height_gap / axes_height,
                               height_ratios=ratios)
    with matplotlib.rc_context({"axes.titley": 1.0}):  # a title's place fixed, not searched at every draw
        axes = spec.subplots(squeeze=False, **grid)
    below = ScaledTranslation(0.0, -XLABEL_BELOW / 72.0, figure.dpi_scale_trans)
    for axis in axes.flat:
        axis.xaxis.set_major_locator(InView())
        axis.yaxis.set_major_locator(InView())
        axis.xaxis.set_label_coords(0.5, 0.0, transform=axis.transAxes + below)
    return figure, axes


class InView(AutoLocator):
    """matplotlib's default ticks, those within the view alone: AutoLocator gives one more on each
    side, which the axis made, labelled and then did not draw."""

    def __call__(self) -> np.ndarray:
        return _within_view(super().__call__(), self.axis)


class LogInView(LogLocator):
    """A log axis's ticks (LogLocator's: subs="auto" for the minor ones), those within the view
    alone: LogLocator gives every decade and its subdivisions about the view, two to three times
    the ticks drawn."""

    def __call__(self) -> np.ndarray:
        return _within_view(super().__call__(), self.axis)


def _within_view(ticks, axis: Axis) -> np.ndarray:
    ticks = np.asarray(ticks)
    low, high = sorted(axis.get_view_interval())
    slack = 1e-10 * (high - low)  # the axis draws a tick this close outside (transforms._interval_contains_close)
    return ticks[(ticks >= low - slack) & (ticks <= high + slack)]


def refit(figure: Figure, axes: np.ndarray, margins: Margins, axes_width: float, axes_height: float) -> None:
    """A figure of new_figure resized to its axes (rows x cols, all of one size) at these sizes and
    margins, inches, and its axes moved there: for margins known once the axes hold their data."""
    rows, cols = axes.shape
    width, height = margins.figure_size(axes_width, axes_height, rows, cols)
    figure.set_size_inches(width, height)
    axes.flat[0].get_subplotspec().get_gridspec().update(
        left=margins.left / width, right=1.0 - margins.right / width, bottom=margins.bottom / height,
        top=1.0 - margins.top / height, wspace=margins.width_gap / axes_width, hspace=margins.height_gap / axes_height)
    for axis in axes.flat:  # GridSpec.update moves the axes of pyplot's figures alone
        axis.set_position(axis.get_subplotspec().get_position(figure))


@functools.lru_cache(maxsize=4096)
def text_size(text: str, size: str | float = "medium") -> tuple[float, float]:
    """(width, height) in inches of one line of text at a font size (points or "small", ...), as
    an Agg canvas at DPI draws it (mathtext not parsed). Kept: a sweep's figures measure the same
    names, labels and tick labels for every KPI (a layout takes about 1 ms)."""
    if not text:
        return 0.0, 0.0
    width, height, _ = _measuring().get_text_width_height_descent(text, FontProperties(size=size), ismath=False)
    return width / DPI, height / DPI


@functools.cache
def _measuring() -> RendererAgg:
    """A renderer to measure texts with: one pixel, DPI (the text's size is all it is asked)."""
    return RendererAgg(1, 1, DPI)


def save(figure: Figure, path: Path) -> Path:
    """The figure drawn once on its Agg canvas and written as an RGB PNG (cosim.png: the background
    is opaque, so the alpha channel carried nothing)."""
    canvas = figure.canvas
    canvas.draw()
    return write_png(path, np.asarray(canvas.buffer_rgba()), DPI)
