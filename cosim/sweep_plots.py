"""Figures of a sweep (cosim.sweep_report): a KPI against each varied parameter, a KPI over a
two-parameter grid, and the sensitivity indices; in the style of cosim.plots and laid out as it is
(cosim.figure_canvas: drawn once, axes at fixed margins). The panels have a fixed size, made larger
where a text of the sweep would not fit (a parameter's name under its panel, a KPI's along it, a
grid's cell values); the margins are what the texts in them measure: tick labels of the data,
parameter names (rotated under the sensitivity bars), the colour bar's labels, the titles."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from matplotlib.transforms import blended_transform_factory
from numpy.typing import NDArray

from .figure_canvas import XLABEL_BELOW, LogInView, Margins, new_figure, refit, save, text_size

# rho in Unicode, as the symbols of cosim.plots (mathtext's parser takes 0.4 s to build in a process);
# Unicode has no subscript T for S_Ti
INDEX_LABELS = {"first_order": "first order $S_i$", "total_order": "total $S_{Ti}$", "spearman_rho": "Spearman \u03c1"}
PAD = 0.1  # inches: between a text and the figure's edge or the next text
TICK_LABEL_OFFSET = (3.5 + 3.5) / 72.0  # inches from the axes to its tick labels: tick length and pad, default 3.5 pt
LABEL_PAD = 4.0 / 72.0  # inches from the tick labels to the axis label (axes.labelpad)
TITLE_PAD = 6.0 / 72.0  # inches from the axes to its title (axes.titlepad)
XLABEL_SPACE = XLABEL_BELOW / 72.0  # inches from the axes to the top of its x label (cosim.figure_canvas)
NAME_ROTATION = 30.0  # degrees: the sensitivity figure's parameter names under its bars


def tick_label_width(axis: Axis, size: str | float = "medium") -> float:
    """Inches: the widest of the major tick labels the axis will draw at its view and size in the
    figure (its locator and formatter asked as a draw asks them; nothing drawn)."""
    locations = axis.get_majorticklocs()
    labels = axis.get_major_formatter().format_ticks(locations)
    return max((text_size(label, size)[0] for label in labels), default=0.0)


def _y_space(axis: Axis, label: str) -> float:
    """Inches left of an axes for its y tick labels and its y label."""
    return TICK_LABEL_OFFSET + tick_label_width(axis) + LABEL_PAD + text_size(label)[1]


def _centred(margins: Margins, width: float, needed: float) -> Margins:
    """margins with the panels centred in a figure widened to needed inches, if it is narrower."""
    extra = max(0.0, needed - width) / 2.0
    return dataclasses.replace(margins, left=margins.left + extra, right=margins.right + extra)


def _suptitle(figure: Figure, title: str) -> None:
    figure.suptitle(title, y=1.0 - PAD / figure.get_figheight())


def kpi_figures(x: NDArray[np.float64], y: NDArray[np.float64], ok: NDArray[np.bool_], labels: list[str],
                logs: list[bool], ylabels: list[str], paths: list[Path], titles: list[str]) -> list[Path]:
    """Per KPI (the columns of y) a figure of one panel per parameter: the KPI of each ok run
    against it; failed runs as red crosses on the panel's lower edge. One figure drawn for every
    KPI in turn, its data, y label, title and margins replaced: the panels, their x axes and the
    ticks made once (a new figure per KPI spent half its time making them again)."""
    columns = min(3, len(labels))
    rows = math.ceil(len(labels) / columns)
    width = max([3.3] + [text_size(label)[0] + PAD for label in labels])  # no x label wider than its panel
    figure, axes = new_figure(*Margins().figure_size(width, 2.5, rows, columns), rows, columns, sharey=True)
    used = list(axes.flat)[:len(labels)]
    runs = []
    for i, (axis, label) in enumerate(zip(used, labels)):
        runs.append(axis.plot([], [], "o", markersize=4, alpha=0.7, color="tab:blue", label="run")[0])
        if np.any(~ok):
            edge = blended_transform_factory(axis.transData, axis.transAxes)
            axis.plot(x[~ok, i], np.full(int((~ok).sum()), 0.02), "x", color="tab:red", transform=edge,
                      label="failed run")
        if logs[i]:
            axis.set_xscale("log")
            axis.xaxis.set_major_locator(LogInView())
            axis.xaxis.set_minor_locator(LogInView(subs="auto"))
            axis.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.xaxis.set_minor_formatter(FuncFormatter(_minor_label))
        axis.set_xlabel(label)
        axis.grid(True, alpha=0.3)
    for axis in list(axes.flat)[len(labels):]:
        axis.set_visible(False)
    used[0].legend(loc="best", fontsize="small")
    written = []
    for k, (ylabel, path, title) in enumerate(zip(ylabels, paths, titles)):
        good = ok & np.isfinite(y[:, k])
        for i, (axis, run) in enumerate(zip(used, runs)):
            run.set_data(x[good, i], y[good, k])
            axis.relim()
        for axis in used:
            axis.autoscale_view()
        for axis in axes[:, 0]:
            axis.set_ylabel(ylabel)
        written.append(_kpi_layout(figure, axes, width, ylabel, title, path))
    return written


def _kpi_layout(figure: Figure, axes: np.ndarray, width: float, ylabel: str, title: str, path: Path) -> Path:
    """The KPI figure's panels made as tall as its y label, its margins measured, and it written."""
    rows, columns = axes.shape
    line = text_size(ylabel)[1]
    height = max(2.5, text_size(ylabel)[0] + PAD)  # no y label longer than its panel
    below = XLABEL_SPACE + line + PAD  # the x labels
    margins = Margins(left=1.0, right=0.3, bottom=below, top=2 * PAD + text_size(title, "large")[1], width_gap=0.3,
                      height_gap=below)
    refit(figure, axes, margins, width, height)  # the panels' size, which their ticks depend on
    shared = axes[0, 0].yaxis
    left = _y_space(shared, ylabel) + PAD
    offset = line if shared.get_major_formatter().get_offset() else 0.0  # "1e6" above the axes
    margins = dataclasses.replace(margins, left=left, top=margins.top + offset, height_gap=margins.height_gap + offset)
    margins = _centred(margins, margins.figure_size(width, height, rows, columns)[0],
                       text_size(title, "large")[0] + 2 * PAD)
    refit(figure, axes, margins, width, height)
    _suptitle(figure, title)
    return save(figure, path)


def _minor_label(value: float, _position) -> str:
    """Log axes: plain numbers at 2, 3 and 5 times a power of ten, as 2.5 or 30 (not 3 x 10^1)."""
    leading = value / 10.0 ** np.floor(np.log10(value) + 1e-9)
    return f"{value:g}" if np.any(np.isclose(leading, (2.0, 3.0, 5.0))) else ""


def grid_cells(x: NDArray[np.float64], y: NDArray[np.float64], ok: NDArray[np.bool_]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """A two-parameter grid's levels (first, second) and its cells [second, first]: the KPI (NaN
    where failed or missing), and which cells failed."""
    known = np.all(np.isfinite(x[:, :2]), axis=1)
    first, second = np.unique(x[known, 0]), np.unique(x[known, 1])
    cells = np.full((len(second), len(first)), np.nan)
    failed = np.zeros(cells.shape, dtype=bool)
    rows, columns = np.searchsorted(second, x[known, 1]), np.searchsorted(first, x[known, 0])
    cells[rows, columns] = np.where(ok[known], y[known], np.nan)
    failed[rows, columns] = ~ok[known]
    return first, second, cells, failed


COLOUR_BAR_GAP, COLOUR_BAR_WIDTH = 0.25, 0.25  # inches right of the heat map


def heat_maps(x: NDArray[np.float64], y: NDArray[np.float64], ok: NDArray[np.bool_], labels: list[str],
              colour_labels: list[str], paths: list[Path], titles: list[str]) -> list[Path]:
    """Per KPI (the columns of y) its heat map over a two-parameter grid, one cell per level pair,
    the value written in it; cells of failed or missing runs blank and marked. One figure drawn
    for every KPI in turn, its cells, texts, colour bar and margins replaced."""
    first, second, cells, _ = grid_cells(x, y[:, 0], ok)  # the grid's levels, the same for every KPI
    first_ticks, second_ticks = [f"{v:.4g}" for v in first], [f"{v:.4g}" for v in second]
    figure, ((axis,),) = new_figure(*Margins().figure_size(4.6, 4.2), 1, 1)
    image = axis.imshow(np.ma.masked_invalid(cells), origin="lower", aspect="auto", cmap="viridis")
    bar = figure.colorbar(image, cax=figure.add_axes((0.0, 0.0, 0.1, 0.5)))
    texts = [[axis.text(j, i, "", ha="center", va="center", fontsize="small") for j in range(len(first))]
             for i in range(len(second))]
    axis.set_xticks(range(len(first)), first_ticks)
    axis.set_yticks(range(len(second)), second_ticks)
    axis.set_xlabel(labels[0])
    axis.set_ylabel(labels[1])
    written = []
    for k, (colour_label, path, title) in enumerate(zip(colour_labels, paths, titles)):
        _, _, cells, failed = grid_cells(x, y[:, k], ok)
        image.set_data(np.ma.masked_invalid(cells))
        image.autoscale()
        bar.set_label(colour_label)
        axis.set_title(title)
        shown = [["failed" if failed[i, j] else ("" if np.isnan(cells[i, j]) else f"{cells[i, j]:.3g}")
                  for j in range(cells.shape[1])] for i in range(cells.shape[0])]
        for i in range(cells.shape[0]):
            for j in range(cells.shape[1]):
                bright = np.isfinite(cells[i, j]) and image.norm(cells[i, j]) > 0.6  # viridis turns yellow
                texts[i][j].set_text(shown[i][j])
                texts[i][j].set_color("tab:red" if failed[i, j] else "black" if bright else "white")
        cell_width = max(text_size(text, "small")[0] for row in shown + [first_ticks] for text in row) + PAD
        line = text_size(colour_label)[1]
        width = max(4.6, len(first) * cell_width, text_size(title, "large")[0])  # the title not over the colour bar
        height = max(4.2, len(second) * (text_size("0", "small")[1] + PAD), text_size(labels[1])[0] + PAD,
                     text_size(colour_label)[0] + PAD)
        left = TICK_LABEL_OFFSET + max(text_size(t)[0] for t in second_ticks) + LABEL_PAD + line + PAD
        margins = Margins(left=left, right=2.0, bottom=XLABEL_SPACE + line + PAD,
                          top=TITLE_PAD + text_size(title, "large")[1] + PAD)
        _place_colour_bar(figure, axis, bar.ax, margins, width, height)  # its height, which its ticks depend on
        right = COLOUR_BAR_GAP + COLOUR_BAR_WIDTH + _y_space(bar.ax.yaxis, colour_label) + PAD
        _place_colour_bar(figure, axis, bar.ax, dataclasses.replace(margins, right=right), width, height)
        written.append(save(figure, path))
    return written


def _place_colour_bar(figure: Figure, axis, bar, margins: Margins, width: float, height: float) -> None:
    """The heat map's axes (width x height inches) at these margins, its colour bar right of it."""
    refit(figure, np.array([[axis]]), margins, width, height)
    figure_width, figure_height = figure.get_size_inches()
    bar.set_position(((margins.left + width + COLOUR_BAR_GAP) / figure_width, margins.bottom / figure_height,
                      COLOUR_BAR_WIDTH / figure_width, height / figure_height))


def _bars_view(count: int) -> tuple[float, float]:
    """A sensitivity panel's x view: its bars, 0.8 wide at 0 to count - 1, with matplotlib's margins about them."""
    return -0.6, count - 0.4


def sensitivity_figure(table: list[tuple[str, str, str, float]], kpis: tuple[str, ...], names: tuple[str, ...],
                       path: Path, title: str) -> Path:
    """Per KPI a panel of bars per parameter: first-order and total Sobol' indices, or Spearman's
    rho, whichever the table holds."""
    kinds = list(dict.fromkeys(kind for _, _, kind, _ in table))
    values = {(kpi, name, kind): value for kpi, name, kind, value in table}
    columns = min(3, len(kpis))
    rows = math.ceil(len(kpis) / columns)
    kind_text = "Sobol' indices" if "first_order" in kinds else "Spearman rank correlations"
    suptitle = f"{title}: {kind_text} of each KPI with each parameter"
    name_sizes = [text_size(name, "small") for name in names]
    name_height = max(h for _, h in name_sizes)
    # each name's box, rotated, its top right corner at its tick
    cos, sin = math.cos(math.radians(NAME_ROTATION)), math.sin(math.radians(NAME_ROTATION))
    name_left = [w * cos + h * sin for w, h in name_sizes]
    name_below = TICK_LABEL_OFFSET + max(w * sin + h * cos for w, h in name_sizes)
    panel_title = TITLE_PAD + text_size("Ag", "medium")[1]
    width = max([3.4, len(names) * (name_height / sin + PAD)]  # names side by side, apart
                + [text_size(kpi, "medium")[0] for kpi in kpis])
    height = 2.4
    margins = Margins(left=1.0, right=2 * PAD, bottom=name_below + PAD,
                      top=2 * PAD + text_size(suptitle, "large")[1] + panel_title,
                      height_gap=name_below + PAD + panel_title)
    figure, axes = new_figure(*margins.figure_size(width, height, rows, columns), rows, columns, margins)
    bar_width = 0.8 / len(kinds)
    place = np.arange(len(names))
    for axis, kpi in zip(axes.flat, kpis):
        for k, kind in enumerate(kinds):
            heights = [values.get((kpi, name, kind), np.nan) for name in names]
            axis.bar(place + (k - (len(kinds) - 1) / 2) * bar_width, heights, bar_width,
                     label=INDEX_LABELS.get(kind, kind))
        axis.axhline(0.0, color="0.5", linewidth=0.8)
        axis.set_xlim(*_bars_view(len(names)))  # every panel's, with or without bars
        axis.set_xticks(place, names, rotation=NAME_ROTATION, ha="right", fontsize="small")
        axis.set_ylabel("index [1]")
        axis.set_ylim(-1.05 if "spearman_rho" in kinds else min(0.0, axis.get_ylim()[0]), 1.05)
        axis.set_title(kpi, fontsize="medium")
        axis.grid(True, axis="y", alpha=0.3)
    for axis in list(axes.flat)[len(kpis):]:
        axis.set_visible(False)
    axes.flat[0].legend(loc="best", fontsize="small")
    used = list(axes.flat)[:len(kpis)]
    low, high = _bars_view(len(names))
    overhang = max(left - width * (tick - low) / (high - low) for left, tick in zip(name_left, place))
    beside = max([overhang] + [_y_space(axis.yaxis, "index [1]") for axis in used]) + PAD
    margins = dataclasses.replace(margins, left=beside, width_gap=beside + PAD)  # apart from the panel before
    margins = _centred(margins, margins.figure_size(width, height, rows, columns)[0],
                       text_size(suptitle, "large")[0] + 2 * PAD)
    refit(figure, axes, margins, width, height)
    _suptitle(figure, suptitle)
    return save(figure, path)
