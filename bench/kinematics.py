"""Kinematic maps: accuracy of the round trips and cost per pose, measured side by side in one run.

    .venv/bin/python bench/kinematics.py [--poses N]

Prints the largest round-trip errors over N random poses inside all limits, and the cost per pose
of the C batch call, of one ctypes call per pose and of the CasADi twin (mapped), as ratios to the
C batch call measured in the same run.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from cosim import kinematics as kin
from cosim.machine import load_machine
from cosim.twin import Twin


def random_poses(count: int, seed: int = 7) -> np.ndarray:
    """Joint vectors from uniformly drawn cylinder lengths, tip in front of the swing axis."""
    k = kin.default()
    lo, hi = k.actuator_limits()
    q = k.cylinders_to_joints(np.random.default_rng(seed).uniform(lo, hi, size=(count, 5)))
    x, y, _, _ = k.forward(q)
    return q[x * np.cos(q[:, 0]) + y * np.sin(q[:, 0]) > 0.05]


def best_of(function, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=20000)
    args = parser.parse_args()
    k = kin.default()
    q = random_poses(args.poses)
    n = len(q)

    pose = np.column_stack(k.forward(q))
    q_back = k.inverse(*pose.T, q[:, 3])
    lengths = k.joints_to_cylinders(q)
    angle_error = np.abs((q_back - q + np.pi) % (2 * np.pi) - np.pi)
    angle_error[:, 3] = np.abs(q_back[:, 3] - q[:, 3])
    print(f"round trips over {n} random poses inside all limits (max abs error):")
    print(f"  IK(FK(q)) - q               {angle_error.max():.2e} rad or m")
    print(f"  FK(IK(p)) - p               {np.abs(np.column_stack(k.forward(q_back)) - pose).max():.2e} m or rad")
    print(f"  L(q(L)) - L                 {np.abs(k.joints_to_cylinders(k.cylinders_to_joints(lengths)) - lengths).max():.2e} m")
    twin = Twin.from_machine(load_machine())
    print(f"  C - CasADi twin, lengths    {np.abs(twin.actuators_np(q) - lengths).max():.2e} m")
    print(f"  C - CasADi twin, dL/dq      {np.abs(np.einsum('nii->ni', twin.actuators_jacobian_np(q)) - k.cylinder_derivatives(q)).max():.2e} m/rad")

    twin.actuators_np(q)  # build the mapped function before timing it
    batch = best_of(lambda: k.joints_to_cylinders(q))
    single = best_of(lambda: [k.joints_to_cylinders(row) for row in q[:2000]], repeats=3) * n / min(n, 2000)
    symbolic = best_of(lambda: twin.actuators_np(q))
    print(f"\njoints -> cylinder lengths, cost per pose ({n} poses):")
    print(f"  {'method':<28}{'us/pose':>10}{'ratio':>10}")
    for name, seconds in (("C batch (one ctypes call)", batch), ("C, one ctypes call a pose", single),
                          ("CasADi twin, mapped", symbolic)):
        print(f"  {name:<28}{seconds / n * 1e6:>10.3f}{seconds / batch:>10.1f}")


if __name__ == "__main__":
    main()
