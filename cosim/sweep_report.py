"""The report of a sweep (docs/sweeps.md), from its database alone: directory/sweep.sqlite as the
sweep engine writes it (tables runs and meta). Writes into the directory, all or nothing:
figures/, sensitivity.csv, best.md and summary.md. Failed runs are counted and marked, a sweep
still running is reported on the runs it has."""
from __future__ import annotations

import collections
import contextlib
import csv
import fnmatch
import json
import math
import re
import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .designs import SobolLayout
from .project import ROOT
from .results import interrupts_held, remove_stale, replace_directory, staging_directory
from .schema import InputError
from .sweep_file import Sweep, kpi_unit, loads_sweep
from .sweep_store import DATABASE

BEST = 10  # rows of best.md


@dataclass(frozen=True)
class Runs:
    """The database's runs as arrays, rows by design index."""
    index: NDArray[np.int64]  # design index
    x: NDArray[np.float64]  # (runs, parameters), NaN where not stored
    y: NDArray[np.float64]  # (runs, kpis), NaN where failed or not stored
    ok: NDArray[np.bool_]
    kpis: tuple[str, ...]
    points: tuple[dict[str, float], ...]
    values: tuple[dict[str, float], ...]  # every stored KPI of each run
    reasons: tuple[str | None, ...]


def read_database(path: Path) -> tuple[dict[str, str], list[sqlite3.Row]]:
    """meta as a dict and the rows of runs by design index, read-only."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such database (run the sweep first)")
    with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as connection:
        connection.row_factory = sqlite3.Row
        meta = {row["name"]: row["value"] for row in connection.execute("SELECT name, value FROM meta")}
        rows = connection.execute("SELECT * FROM runs ORDER BY design_index").fetchall()
    return meta, rows


def sweep_of(meta: dict[str, str], database: Path) -> Sweep:
    """The sweep the database ran, from its stored text: checked against the FMUs when they are
    there, else without them (units and types unknown)."""
    if "sweep_file" not in meta:
        raise InputError(database, "meta.sweep_file", "missing: not a sweep database")
    path = Path(meta.get("sweep_path", str(database)))
    if not path.is_absolute() and not path.exists() and (ROOT / path).exists():
        path = ROOT / path  # stored relative to the project's root, reported from elsewhere
    try:
        return loads_sweep(meta["sweep_file"], path)
    except (InputError, OSError):
        return loads_sweep(meta["sweep_file"], path, check_fmus=False)


def collect(sweep: Sweep, rows: list[sqlite3.Row]) -> Runs:
    points = tuple(json.loads(row["parameters"]) for row in rows)
    values = tuple(json.loads(row["kpis"]) for row in rows)
    ok = np.array([row["status"] == "ok" for row in rows], dtype=bool)
    stored = sorted({k for v in values for k in v})
    kpis = tuple(dict.fromkeys(k for p in sweep.keep for k in stored if fnmatch.fnmatchcase(k, p)))  # keep's order
    x = np.array([[float(p.get(n, math.nan)) for n in sweep.names] for p in points],
                 dtype=float).reshape(-1, len(sweep.names))
    y = np.array([[float(v.get(k, math.nan)) if good else math.nan for k in kpis] for v, good in zip(values, ok)],
                 dtype=float).reshape(-1, len(kpis))
    return Runs(np.array([row["design_index"] for row in rows], dtype=np.int64), x, y, ok, kpis, points, values,
                tuple(row["reason"] for row in rows))


def spearman(x: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    """Spearman's rank correlation over the finite pairs; NaN below 3 of them or for a constant."""
    keep = np.isfinite(x) & np.isfinite(y)
    if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
        return math.nan
    return float(stats.spearmanr(x[keep], y[keep]).statistic)


def sobol_indices(layout: SobolLayout, index: NDArray[np.int64], y: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """First-order and total indices per parameter of one KPI, and how many of the n base rows
    they use: scipy.stats.sobol_indices when every run is there, else Saltelli 2010's estimators
    (the same as scipy's, centred on the mean) over the base rows whose A, B and every AB_i ran."""
    full = np.full(layout.runs, math.nan)
    inside = (index >= 0) & (index < layout.runs)
    full[index[inside]] = y[inside]
    parts = layout.split(full)
    f_a, f_b, f_ab = parts["f_A"][0], parts["f_B"][0], parts["f_AB"][:, 0]
    complete = np.isfinite(f_a) & np.isfinite(f_b) & np.all(np.isfinite(f_ab), axis=0)
    used = int(complete.sum())
    if used == layout.n:
        result = stats.sobol_indices(func=parts, n=layout.n)
        return np.atleast_1d(result.first_order), np.atleast_1d(result.total_order), used
    if used < 2:
        return np.full(layout.d, math.nan), np.full(layout.d, math.nan), used
    f_a, f_b, f_ab = f_a[complete], f_b[complete], f_ab[:, complete]
    mean = np.mean(np.concatenate([f_a, f_b]))
    f_a, f_b, f_ab = f_a - mean, f_b - mean, f_ab - mean
    variance = np.var(np.concatenate([f_a, f_b]))
    if variance == 0:
        return np.zeros(layout.d), np.zeros(layout.d), used
    first = np.mean(f_b * (f_ab - f_a), axis=-1) / variance
    total = 0.5 * np.mean((f_a - f_ab) ** 2, axis=-1) / variance
    return first, total, used


def sensitivity(sweep: Sweep, runs: Runs) -> list[tuple[str, str, str, float]]:
    """(KPI, parameter, index kind, value): Sobol' first-order and total indices for a sobol
    design, else Spearman's rho (one-at-a-time: over each parameter's block and the nominal)."""
    table = []
    layout, blocks = sweep.sobol_layout(), sweep.one_at_a_time_blocks()
    for k, kpi in enumerate(runs.kpis):
        y = runs.y[:, k]
        if layout is not None:
            first, total, _ = sobol_indices(layout, runs.index, y)
            for i, name in enumerate(sweep.names):
                table += [(kpi, name, "first_order", float(first[i])), (kpi, name, "total_order", float(total[i]))]
            continue
        for i, name in enumerate(sweep.names):
            rows = np.ones(len(y), dtype=bool)
            if blocks is not None:
                rows = (runs.index == 0) | ((runs.index >= blocks[i].start) & (runs.index < blocks[i].stop))
            table.append((kpi, name, "spearman_rho", spearman(runs.x[rows, i], y[rows])))
    return table


def ranked(sweep: Sweep, runs: Runs) -> list[int]:
    """Rows of the ok runs that meet every constraint and have rank_by, smallest rank_by first
    (ties by design index)."""
    rows = [r for r in range(len(runs.index)) if runs.ok[r]
            and math.isfinite(runs.values[r].get(sweep.rank_by, math.nan))
            and all(c.holds(runs.values[r]) for c in sweep.constraints)]
    return sorted(rows, key=lambda r: (runs.values[r][sweep.rank_by], runs.index[r]))


def report(directory: Path) -> list[Path]:
    """Figures and tables of the sweep in directory (its sweep.sqlite) written into it, all or
    nothing; returns the paths written."""
    directory = Path(directory)
    database = directory / DATABASE
    meta, rows = read_database(database)
    sweep = sweep_of(meta, database)
    runs = collect(sweep, rows)
    table = sensitivity(sweep, runs)
    remove_stale(directory / "figures")
    staging: Path | None = None
    try:
        with interrupts_held():  # a Ctrl-C while it is made comes once it has a name, to remove
            staging = staging_directory(directory / "report")
        figures = staging / "figures"
        figures.mkdir()
        write_figures(sweep, runs, table, figures)
        _write_sensitivity(staging / "sensitivity.csv", table)
        _write_best(staging / "best.md", sweep, runs)
        _write_summary(staging / "summary.md", sweep, runs, meta)
        with interrupts_held():  # the tables and figures replaced together
            written = _move_in(staging, directory)
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    return written


def write_figures(sweep: Sweep, runs: Runs, table: list[tuple[str, str, str, float]], figures: Path) -> None:
    """The report's figures into the directory figures: per KPI its figure against the parameters (and its
    heat map, a grid of two), and the sensitivity indices'."""
    if not runs.kpis:
        return
    from .sweep_plots import heat_maps, kpi_figures, sensitivity_figure  # matplotlib's import: for figures alone

    labels = [_parameter_label(p.name, p.unit) for p in sweep.parameters]
    logs = [p.log for p in sweep.parameters]
    units = [f"{kpi} [{kpi_unit(kpi)}]" for kpi in runs.kpis]
    titles = [f"{sweep.name}: {kpi}" for kpi in runs.kpis]
    kpi_figures(runs.x, runs.y, runs.ok, labels, logs, units, [figures / f"kpi_{_file_name(k)}.png" for k in runs.kpis],
                titles)
    if sweep.kind == "grid" and len(sweep.parameters) == 2:
        heat_maps(runs.x, runs.y, runs.ok, labels, units, [figures / f"heatmap_{_file_name(k)}.png" for k in runs.kpis],
                  titles)
    sensitivity_figure(table, runs.kpis, sweep.names, figures / "sensitivity.png", sweep.name)


def _write_sensitivity(path: Path, table: list[tuple[str, str, str, float]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(("kpi", "parameter", "index", "value"))
        writer.writerows((kpi, name, kind, f"{value:.6g}") for kpi, name, kind, value in table)


def _write_best(path: Path, sweep: Sweep, runs: Runs) -> None:
    meeting = ranked(sweep, runs)
    best = meeting[:BEST]
    rules = "; ".join(str(c) for c in sweep.constraints) or "none"
    lines = [f"# {sweep.name}: the best runs by {sweep.rank_by} (smaller is better)", "",
             f"Constraints, every one met: {rules}. {len(meeting)} of {len(runs.index)} runs meet them.", ""]
    if best:
        units = {p.name: p.unit for p in sweep.parameters}
        head = ["rank", "design index"] + [_parameter_label(n, units[n]) for n in sweep.names] + \
               [f"{k} [{kpi_unit(k)}]" for k in runs.kpis]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for rank, r in enumerate(best, start=1):
            cells = [str(rank), str(runs.index[r])] + [_shown(runs.points[r].get(n, math.nan)) for n in sweep.names] + \
                    [_shown(runs.values[r].get(k, math.nan)) for k in runs.kpis]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "To reproduce:", ""]
        lines += [f"{rank}. `{sweep.command(runs.points[r])}`" for rank, r in enumerate(best, start=1)]
    else:
        lines.append("No run meets every constraint.")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_summary(path: Path, sweep: Sweep, runs: Runs, meta: dict[str, str]) -> None:
    failed = collections.Counter(reason or "(no reason given)" for reason, good in zip(runs.reasons, runs.ok)
                                 if not good)
    present = len(runs.index)
    lines = [f"# {sweep.name}", "", sweep.description, "" if sweep.description else None,
             f"- sweep file: {meta.get('sweep_path', sweep.path)}", f"- scenario: {sweep.scenario_path}",
             f"- design: {sweep.kind} over {', '.join(sweep.names)}",
             f"- runs: {present} of {sweep.runs}" + (" (incomplete)" if present < sweep.runs else ""),
             f"- ok: {int(runs.ok.sum())}", f"- failed: {present - int(runs.ok.sum())}"]
    lines += [f"  - {count} x {reason}" for reason, count in failed.most_common()]
    path.write_text("\n".join(line for line in lines if line is not None) + "\n", encoding="utf-8")


def _move_in(staging: Path, directory: Path) -> list[Path]:
    """The staged figures/ and tables into directory, replacing the previous report's."""
    written = []
    for item in sorted(staging.iterdir()):
        target = directory / item.name
        if item.is_dir():
            replace_directory(item, target)
            written += sorted(target.iterdir())
        else:
            item.replace(target)
            written.append(target)
    return written


def _parameter_label(name: str, unit: str | None) -> str:
    """name [unit]; [-] where the FMU declares no unit (or was not read)."""
    return f"{name} [{unit or '-'}]"


def _file_name(kpi: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", kpi)


def _shown(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.4g}"
