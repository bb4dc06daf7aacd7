"""What `excavator run` spends beside the co-simulation, measured side by side in one run:

1. The run's figures (cosim.plots.run_figures into a scratch directory), in units of a plain
   matplotlib figure drawn the way every figure was before: pyplot, one line of the run's time
   series with labels, grid, legend and title, tight_layout, savefig at 120 dpi. Beside it the two
   steps of cosim.plots.RunFigures apart (prepared from the plan, written with the run's columns),
   the same figures at full resolution (every sample drawn: cosim.plots.envelope off), the wall
   time of the figures as `excavator run` draws them (cosim.figure_worker, the figures prepared,
   as they are by the end of the co-simulation when the worker keeps up), and each figure's share
   of both steps. CPU time of this process and wall time, best of --repeats, interleaved.
2. The whole command, `excavator run SCENARIO` in a child process: wall and CPU time, best of
   --repeats, with the co-simulation's own wall time (summary.json's wall_time) beside it; with
   --against TREE, interleaved with the same command of another checkout (built, e.g. a `git
   worktree` of the commit before), and the ratio of the two.

    .venv/bin/python bench/figures.py [--scenario scenarios/dig_cycle.toml] [--repeats 3]
                                      [--output-interval 0.001] [--no-command] [--against TREE]

--output-interval records the run more densely than its scenario does (the dig cycle: 10 ms), to
see what the envelope saves where samples outnumber pixels.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim import plots  # noqa: E402
from cosim.figure_worker import FigureWorker  # noqa: E402
from cosim.kinematics import default as default_kinematics  # noqa: E402
from cosim.planning import plan_scenario  # noqa: E402
from cosim.project import ROOT  # noqa: E402
from cosim.run import MECHANICS, checked_parameters, ground_profile, simulate, timeseries_columns  # noqa: E402
from cosim.scenario import load_scenario  # noqa: E402
from cosim.system import load_system  # noqa: E402


def plain_figure(columns: dict[str, np.ndarray], path: Path) -> None:
    """The unit: one line plot as the figures were drawn before."""
    figure, axis = plt.subplots(figsize=(9, 5))
    axis.plot(columns["time"], columns["mechanics.tip.x"] * 1000.0, label="tip x")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("tip x [mm]")
    axis.grid(True, alpha=0.3)
    axis.legend()
    axis.set_title("one line")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def full_resolution(draw: Callable[[], object]) -> Callable[[], object]:
    """draw with every sample of every time series drawn."""
    def drawn() -> object:
        envelope = plots.envelope
        plots.envelope = lambda x, y, columns: (x, y)
        try:
            return draw()
        finally:
            plots.envelope = envelope
    return drawn


def timed(work: Callable[[], object]) -> tuple[float, float]:
    """(CPU seconds of this process, wall seconds) of one call."""
    cpu, wall = time.process_time(), time.perf_counter()
    work()
    return time.process_time() - cpu, time.perf_counter() - wall


def in_worker(columns, plan, directory: Path, title: str, ground) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the busier of its two processes) of the figures drawn by a
    FigureWorker that has prepared them: on two idle cores its wall time is about the latter."""
    with FigureWorker() as worker:
        worker.prepare(plan, title)
        worker.ready()
        started = time.perf_counter()
        with worker.drawing(columns, directory, ground):
            pass
        return time.perf_counter() - started, max(worker.drawing_cpu)


def per_figure(draw: Callable[[], object]) -> dict[str, tuple[float, float]]:
    """CPU seconds of each figure prepared (from the end of one figure's preparation to the end of
    the next) and written (likewise, from one written figure to the next)."""
    prepared: list[float] = []
    written: dict[str, float] = {}
    ready, save = plots._ready, plots.save
    last = [time.process_time()]

    def lap() -> float:
        now = time.process_time()
        elapsed, last[0] = now - last[0], now
        return elapsed

    def readying(*prepared_figure):
        made = ready(*prepared_figure)
        prepared.append(lap())
        return made

    def saving(figure, path: Path) -> Path:
        made = save(figure, path)
        written[path.stem] = lap()
        return made
    plots._ready, plots.save = readying, saving
    try:
        lap()
        draw()
    finally:
        plots._ready, plots.save = ready, save
    return {name: (preparing, writing) for preparing, (name, writing) in zip(prepared, written.items())}


def whole_command(scenario: Path, out: Path, tree: Path = ROOT) -> tuple[float, float, float]:
    """(wall, CPU of the child, the co-simulation's own wall time) of `excavator run` of the
    checkout tree (its cosim package imported: the child runs in it)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario.resolve()), "--out", str(out)], check=True,
                   cwd=tree, stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(tree)})
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads((out / "summary.json").read_text())["wall_time_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output-interval", type=float, help="record every S seconds (default: the scenario's)")
    parser.add_argument("--no-command", action="store_true", help="the figures only, not the whole command")
    parser.add_argument("--against", type=Path, metavar="TREE", help="another checkout's whole command beside it")
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    if args.output_interval:
        scenario = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run,
                                                                         output_interval=args.output_interval))
    system = load_system()
    parameters = checked_parameters(scenario, system, [])
    plan = plan_scenario(scenario)
    result = simulate(scenario, plan, system, parameters)
    columns = timeseries_columns(result, plan)
    kin, ground = default_kinematics(), ground_profile(result.parameters[system.instance_of(MECHANICS)])

    with tempfile.TemporaryDirectory(prefix="bench_figures_") as scratch:
        directory = Path(scratch)

        def figures() -> object:
            return plots.run_figures(columns, plan, directory / "figures", scenario.name, kin, ground)

        prepared: list[plots.RunFigures] = []
        work = {"figures": figures,
                "prepared": lambda: prepared.append(plots.RunFigures(plan, scenario.name, kin)),
                "written": lambda: prepared.pop().write(columns, directory / "written", ground),
                "full resolution": full_resolution(figures),
                "plain figure": lambda: plain_figure(columns, directory / "plain.png")}
        for draw in work.values():  # fonts, text layouts and first-use imports out of the timings
            draw()
        best = {name: (np.inf, np.inf) for name in work}
        worker = (np.inf, np.inf)
        for _ in range(args.repeats):
            for name, draw in work.items():
                cpu, wall = timed(draw)
                best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
            wall, busier = in_worker(columns, plan, directory / "worker", scenario.name, ground)
            worker = (min(worker[0], busier), min(worker[1], wall))
        shares = per_figure(figures)
        unit_cpu, unit_wall = best["plain figure"]
        print(f"{scenario.name}: {len(columns['time'])} samples; best of {args.repeats}, CPU / wall seconds, "
              f"and in plain figures (one line, pyplot, tight_layout, savefig 120 dpi: "
              f"{unit_cpu:.3f} / {unit_wall:.3f} s)")
        for name in ("figures", "prepared", "written", "full resolution"):
            cpu, wall = best[name]
            print(f"  {name:<16} {cpu:6.2f} / {wall:6.2f} s   {cpu / unit_cpu:5.1f} / {wall / unit_wall:5.1f} plain figures")
        print(f"  {'in the worker':<16} {worker[0]:6.2f} / {worker[1]:6.2f} s   {worker[0] / unit_cpu:5.1f} / "
              f"{worker[1] / unit_wall:5.1f} plain figures (cosim.figure_worker, two processes: CPU of the busier)")
        print("  per figure (CPU s, prepared + written): "
              + ", ".join(f"{name} {preparing:.2f} + {writing:.2f}" for name, (preparing, writing) in shares.items()))

        if not args.no_command:
            trees = {"this tree": ROOT} | ({str(args.against): args.against} if args.against else {})
            runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name in trees}
            for i in range(args.repeats):
                for name, tree in trees.items():
                    runs[name].append(whole_command(args.scenario, directory / f"run{i}", tree))
            for name in trees:
                wall, cpu, cosim = min(runs[name])
                print(f"  excavator run {args.scenario.name} ({name}): {wall:.2f} s wall, {cpu:.2f} s CPU (best of "
                      f"{args.repeats}); the co-simulation's own wall time in that run {cosim:.2f} s, everything else "
                      f"{wall - cosim:.2f} s")
            if args.against:
                ratio = min(runs["this tree"])[0] / min(runs[str(args.against)])[0]
                print(f"  this tree / {args.against}: {ratio:.2f} (wall, best against best)")


if __name__ == "__main__":
    main()
