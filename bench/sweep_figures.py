"""The sweep report's figures (cosim.sweep_report.write_figures: per KPI its figure against the
parameters and, for a grid of two, its heat map; the sensitivity figure) of sweep databases, drawn
by this tree's cosim.sweep_plots and, with --against TREE, interleaved with another checkout's
(e.g. `git archive <commit> cosim | tar -x -C TREE`): CPU time of this process and wall time, best
of --repeats, and the ratio of the two.

    .venv/bin/python bench/sweep_figures.py [DIR ...] [--against TREE] [--repeats 3]

DIR: a sweep's directory with its sweep.sqlite, read-only (default: results/leveling_lhs and
results/after_dig_valves_grid, written by `excavator sweep scenarios/sweeps/<name>.toml`); the
figures go to a scratch directory.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Callable

import numpy as np

from cosim import sweep_plots, sweep_report
from cosim.project import ROOT
from cosim.sweep_store import DATABASE

DEFAULT = (ROOT / "results" / "leveling_lhs", ROOT / "results" / "after_dig_valves_grid")


def plots_of(tree: Path) -> ModuleType:
    """The cosim.sweep_plots of another checkout, loaded beside this tree's."""
    spec = importlib.util.spec_from_file_location("cosim.sweep_plots", tree / "cosim" / "sweep_plots.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def drawing(directory: Path, plots: ModuleType, scratch: Path) -> Callable[[], int]:
    """write_figures of the sweep in directory with the plots module given; returns how many it wrote."""
    meta, rows = sweep_report.read_database(directory / DATABASE)
    sweep = sweep_report.sweep_of(meta, directory / DATABASE)
    runs = sweep_report.collect(sweep, rows)
    table = sweep_report.sensitivity(sweep, runs)

    def draw() -> int:
        shown = sys.modules["cosim.sweep_plots"]
        sys.modules["cosim.sweep_plots"] = plots  # what write_figures imports
        try:
            target = scratch / f"{directory.name}_{id(plots)}_{time.perf_counter_ns()}"
            target.mkdir()
            sweep_report.write_figures(sweep, runs, table, target)
            return len(list(target.iterdir()))
        finally:
            sys.modules["cosim.sweep_plots"] = shown
    return draw


def timed(work: Callable[[], object]) -> tuple[float, float]:
    """(CPU seconds of this process, wall seconds) of one call."""
    cpu, wall = time.process_time(), time.perf_counter()
    work()
    return time.process_time() - cpu, time.perf_counter() - wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directories", nargs="*", type=Path, default=list(DEFAULT), metavar="DIR")
    parser.add_argument("--against", type=Path, metavar="TREE", help="another checkout's cosim.sweep_plots beside it")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    missing = [d for d in args.directories if not (d / DATABASE).is_file()]
    if missing:
        parser.error(f"{missing[0]}: no {DATABASE} (run `excavator sweep scenarios/sweeps/{missing[0].name}.toml`)")
    variants = {"this tree": sweep_plots} | ({str(args.against): plots_of(args.against)} if args.against else {})

    with tempfile.TemporaryDirectory(prefix="bench_sweep_figures_") as scratch:
        for directory in args.directories:
            work = {name: drawing(directory, plots, Path(scratch)) for name, plots in variants.items()}
            count = {name: draw() for name, draw in work.items()}  # fonts and first-use imports out of the timings
            best = {name: (np.inf, np.inf) for name in work}
            for _ in range(args.repeats):
                for name, draw in work.items():
                    cpu, wall = timed(draw)
                    best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
            print(f"{directory.name}: best of {args.repeats}, CPU / wall seconds")
            for name, (cpu, wall) in best.items():
                print(f"  {name:<24} {count[name]:3d} figures  {cpu:6.2f} / {wall:6.2f} s")
            if args.against:
                mine, theirs = best["this tree"], best[str(args.against)]
                print(f"  this tree / {args.against}: {mine[0] / theirs[0]:.2f} CPU, {mine[1] / theirs[1]:.2f} wall")


if __name__ == "__main__":
    main()
