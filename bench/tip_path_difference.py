"""The largest distance between the tip paths of two runs of one scenario, per phase: whether a change
to an FMU (a faster build, a new integrator setting) left the motion where it was.

    .venv/bin/python bench/tip_path_difference.py BEFORE/timeseries.csv AFTER/timeseries.csv \
        [--scenario scenarios/dig_cycle.toml] [--limit-mm 0.1] [--except dump,return]

Both files come from `excavator run SCENARIO --out DIR` (the recorded mechanics.tip.x/y/z at the same
times). Prints each phase's largest distance in mm and exits 1 when one outside --except is above
--limit-mm (the phases excepted are reported all the same).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cosim.planning import plan_scenario
from cosim.project import ROOT
from cosim.scenario import load_scenario

TIP = ("mechanics.tip.x", "mechanics.tip.y", "mechanics.tip.z")


def tip_path(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    with path.open(encoding="utf-8") as stream:
        header = stream.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[header.index(n) for n in ("time", *TIP)])
    return data[:, 0], data[:, 1:]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--limit-mm", type=float, default=0.1)
    parser.add_argument("--except", dest="excepted", default="dump,return",
                        help="comma-separated phases not held to the limit (chaotic ones)")
    args = parser.parse_args()
    time_before, before = tip_path(args.before)
    time_after, after = tip_path(args.after)
    if time_before.shape != time_after.shape or not np.array_equal(time_before, time_after):
        print("the two runs are not recorded at the same times", file=sys.stderr)
        return 2
    plan = plan_scenario(load_scenario(args.scenario))
    distance = np.linalg.norm(after - before, axis=1) * 1e3
    excepted = {name for name in args.excepted.split(",") if name}
    failed = False
    print(f"largest tip distance, mm (limit {args.limit_mm:g} outside {', '.join(sorted(excepted)) or 'none'}):")
    for index, name in enumerate(plan.phase_names):
        largest = float(np.max(distance[plan.in_phase(index, time_before)], initial=0.0))
        over = name not in excepted and largest > args.limit_mm
        failed |= over
        print(f"  {name:<24}{largest:>12.3g}{'  over the limit' if over else ''}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
