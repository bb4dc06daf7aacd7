"""How far a change moved the dig cycle's bucket tip: two `excavator run` timeseries of the same
scenario (before and after), the largest tip distance per phase of the scenario's plan.

    .venv/bin/python bench/tip_path_change.py BEFORE/timeseries.csv AFTER/timeseries.csv \
        [--scenario scenarios/dig_cycle.toml] [--limit-mm 0.1] [--outside dump,return]

Prints per phase the largest |tip_after - tip_before| in mm (x, y, z of mechanics.tip) and exits
non-zero when a phase not named in --outside exceeds --limit-mm.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cosim.planning import plan_scenario
from cosim.scenario import load_scenario
from cosim.project import ROOT

TIP = ("mechanics.tip.x", "mechanics.tip.y", "mechanics.tip.z")


def load(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(path) as handle:
        names = handle.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, names.index("time")], data[:, [names.index(n) for n in TIP]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "dig_cycle.toml")
    parser.add_argument("--limit-mm", type=float, default=0.1)
    parser.add_argument("--outside", default="dump,return", help="phases left out of the limit")
    args = parser.parse_args()
    t0, before = load(args.before)
    t1, after = load(args.after)
    if not np.array_equal(t0, t1):
        raise SystemExit("the two runs have different time points")
    distance = 1e3 * np.linalg.norm(after - before, axis=1)
    plan = plan_scenario(load_scenario(args.scenario))
    outside = set(filter(None, args.outside.split(",")))
    failed = False
    for index, name in enumerate(plan.phase_names):
        inside = plan.in_phase(index, t0)
        worst = float(distance[inside].max()) if inside.any() else 0.0
        over = name not in outside and worst > args.limit_mm
        failed |= over
        note = "  (outside the limit)" if name in outside else ("  OVER" if over else "")
        start, end = plan.keypoint_times[index], plan.keypoint_times[index + 1]
        print(f"{name:<12} {start:6.1f}-{end:5.1f} s  max tip distance {worst:9.5f} mm{note}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
