"""The sweep report's figures (cosim.sweep_report.write_figures: per KPI its figure against the
parameters and, for a grid of two, its heat map; the sensitivity figure) of sweep databases, drawn
by this tree's cosim and, with --against TREE, interleaved with another checkout's (e.g. `git
archive <commit> cosim | tar -x -C TREE`, with the rest of this tree linked beside it): CPU and
wall time of the drawing alone, in a child process per drawing that has drawn the figures once
before (fonts, imports and first-use caches out of the timing), best of --repeats, and the ratio.

    .venv/bin/python bench/sweep_figures.py [DIR ...] [--against TREE] [--repeats 3]

DIR: a sweep's directory with its sweep.sqlite, read-only (default: results/leveling_lhs and
results/after_dig_valves_grid, written by `excavator sweep scenarios/sweeps/<name>.toml`); the
figures go to a scratch directory.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.project import ROOT

DATABASE = "sweep.sqlite"  # cosim.sweep_store.DATABASE, not imported: the parent imports no cosim but ROOT's
DEFAULT = (ROOT / "results" / "leveling_lhs", ROOT / "results" / "after_dig_valves_grid")


def child(directory: Path, scratch: Path) -> None:
    """In the child: the figures of the sweep in directory drawn twice into scratch, the second
    time timed; prints {"cpu", "wall", "figures"}."""
    from cosim import sweep_report

    meta, rows = sweep_report.read_database(directory / DATABASE)
    sweep = sweep_report.sweep_of(meta, directory / DATABASE)
    runs = sweep_report.collect(sweep, rows)
    table = sweep_report.sensitivity(sweep, runs)
    draw = getattr(sweep_report, "write_figures", None) or sweep_report._figures  # its name before 2026-12-17
    for attempt in ("warm", "timed"):
        target = scratch / attempt
        target.mkdir()
        cpu, wall = time.process_time(), time.perf_counter()
        draw(sweep, runs, table, target)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    print(json.dumps({"cpu": cpu, "wall": wall, "figures": len(list(target.iterdir()))}))


def drawn(tree: Path, directory: Path, scratch: Path) -> dict[str, float]:
    """One child of tree (its cosim imported) drawing the sweep's figures."""
    target = Path(tempfile.mkdtemp(dir=scratch))
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", str(directory.resolve()),
                           str(target)], check=True, capture_output=True, text=True, cwd=tree,
                          env={**os.environ, "PYTHONPATH": str(tree)})
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    if sys.argv[1:2] == ["--child"]:
        child(Path(sys.argv[2]), Path(sys.argv[3]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directories", nargs="*", type=Path, default=list(DEFAULT), metavar="DIR")
    parser.add_argument("--against", type=Path, metavar="TREE", help="another checkout's cosim beside this tree's")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    missing = [d for d in args.directories if not (d / DATABASE).is_file()]
    if missing:
        parser.error(f"{missing[0]}: no {DATABASE} (run `excavator sweep scenarios/sweeps/{missing[0].name}.toml`)")
    trees = {"this tree": ROOT} | ({str(args.against): args.against.resolve()} if args.against else {})

    with tempfile.TemporaryDirectory(prefix="bench_sweep_figures_") as scratch:
        for directory in args.directories:
            runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
            for _ in range(args.repeats):
                for name, tree in trees.items():
                    runs[name].append(drawn(tree, directory, Path(scratch)))
            print(f"{directory.name}: best of {args.repeats}, CPU / wall seconds of the figures' drawing")
            best = {name: (min(r["cpu"] for r in made), min(r["wall"] for r in made)) for name, made in runs.items()}
            for name, (cpu, wall) in best.items():
                print(f"  {name:<24} {runs[name][0]['figures']:3.0f} figures  {cpu:6.2f} / {wall:6.2f} s")
            if args.against:
                mine, theirs = best["this tree"], best[str(args.against)]
                print(f"  this tree / {args.against}: {mine[0] / theirs[0]:.2f} CPU, {mine[1] / theirs[1]:.2f} wall")


if __name__ == "__main__":
    main()
