"""The figures' drawing (cosim.plots, cosim.figure_worker): the time series' envelope keeps what a
pixel column shows, and the worker writes the same figures as drawing them in this process, or
raises what went wrong there."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cosim import plots
from cosim.figure_worker import SHARES, FigureWorker
from cosim.kinematics import default
from cosim.planning import plan_scenario
from cosim.png import write_png
from cosim.project import ROOT
from cosim.scenario import load_scenario


def test_envelope_keeps_every_columns_extremes_and_ends():
    """Per pixel column of the x range: the same lowest and highest value, the first and last
    sample, in time order; at most four samples per column; all samples where there are few."""
    rng = np.random.default_rng(7)
    x = np.linspace(0.0, 35.0, 35001)
    y = np.cumsum(rng.normal(size=x.size))
    y[12345] += 500.0  # a one-sample spike must survive
    columns = 800
    kept_x, kept_y = plots.envelope(x, y, columns)
    assert len(kept_x) <= 4 * columns and np.all(np.diff(kept_x) > 0)
    assert 500.0 + y[12344] - 10 < kept_y.max() == y.max()
    bins = np.minimum((x / 35.0 * columns).astype(int), columns - 1)
    kept_bins = np.minimum((kept_x / 35.0 * columns).astype(int), columns - 1)
    for column in (0, 17, 282, 799):
        inside, kept = y[bins == column], kept_y[kept_bins == column]
        assert kept.min() == inside.min() and kept.max() == inside.max()
        assert kept[0] == inside[0] and kept[-1] == inside[-1]
    few = np.linspace(0.0, 1.0, 3000)
    assert plots.envelope(few, few ** 2, 800)[0] is few


def test_png_holds_the_pixels_and_resolution(tmp_path: Path):
    """What Pillow reads back from cosim.png's file: the RGB of an RGBA image (every byte value in
    every channel and row-to-row differences of both signs, which the Up filter wraps modulo
    256) and its resolution."""
    rng = np.random.default_rng(3)
    pixels = rng.integers(0, 256, size=(37, 53, 4), dtype=np.uint8)
    pixels[5] = 255
    pixels[6] = 0
    read = Image.open(write_png(tmp_path / "noise.png", pixels, 120))
    assert read.mode == "RGB" and read.size == (53, 37)
    assert np.array_equal(np.asarray(read), pixels[:, :, :3])
    assert read.info["dpi"] == pytest.approx((120, 120), abs=0.02)


@pytest.fixture(scope="module")
def run_like():
    """A plan and columns shaped like a run's (its outputs made up from the plan)."""
    plan = plan_scenario(load_scenario(ROOT / "scenarios" / "dig_cycle.toml"))
    time = plan.time
    names = ["mechanics.tip.x", "mechanics.tip.y", "mechanics.tip.z", "plan.tip.x", "plan.tip.y", "plan.tip.z"]
    columns = {"time": time, **{name: plan.tip[:, index % 3] for index, name in enumerate(names)}}
    for index, joint in enumerate(("theta1", "theta2", "theta3", "a3", "theta4")):
        columns[f"mechanics.joint.{joint}"] = plan.joints[:, index]
    for index, cylinder in enumerate(("boom", "arm", "tele", "bucket"), start=1):
        columns[f"mechanics.{cylinder}.length"] = plan.actuators[:, index]
        for side in ("pA", "pB"):
            columns[f"hydraulics.{cylinder}.{side}"] = np.full_like(time, 1e7)
    for name in ("hydraulics.pump.pressure", "hydraulics.pump.flow", "hydraulics.pump.power", "mechanics.soil.force_x",
                 "mechanics.soil.force_z", "mechanics.payload.mass"):
        columns[name] = np.sin(time)
    return plan, columns


def test_the_worker_writes_the_figures_drawn_here(run_like, tmp_path: Path):
    plan, columns = run_like
    here = plots.run_figures(columns, plan, tmp_path / "here", "test", default(), None)
    with FigureWorker() as worker:
        worker.prepare(plan, "test")
        with worker.drawing(columns, tmp_path / "worker", None):
            pass
    assert sorted(p.name for p in here) == sorted(f"{name}.png" for share in SHARES for name in share)
    for path in here:
        drawn = tmp_path / "worker" / path.name
        assert np.array_equal(np.asarray(Image.open(path)), np.asarray(Image.open(drawn))), path.name


def test_the_workers_failure_is_raised_here(run_like, tmp_path: Path):
    """A column missing for a figure of either share: its KeyError here, with its name."""
    plan, columns = run_like
    for missing in ("mechanics.soil.force_z", "hydraulics.pump.pressure"):
        with pytest.raises((KeyError, RuntimeError), match=missing):
            with FigureWorker() as worker:
                worker.prepare(plan, "test")
                with worker.drawing({k: v for k, v in columns.items() if k != missing}, tmp_path / missing, None):
                    pass
