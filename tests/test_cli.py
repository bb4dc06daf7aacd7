"""The `excavator plan` command: what it writes, and how it refuses bad scenario files."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.project import ROOT
from cosim.results import read_csv

LEVELING = (ROOT / "scenarios" / "leveling.toml").read_text()


def excavator(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_plan_writes_csv_json_and_figures(tmp_path: Path):
    """plan.csv (time + named columns), plan.json (units of every column) and the three figures."""
    out = tmp_path / "leveling"
    result = excavator("plan", str(ROOT / "scenarios" / "leveling.toml"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    columns = read_csv(out / "plan.csv")
    assert list(columns)[0] == "time"
    for name in ("plan.tip.x", "plan.tip.z", "plan.boom.reference", "plan.bucket.reference_rate", "plan.joint.theta2"):
        assert name in columns
    assert len(columns["time"]) == 1001
    assert columns["plan.tip.x"][[0, -1]] == pytest.approx([7.5, 5.5], abs=1e-9)
    assert np.max(np.abs(columns["plan.tip.z"] + 1.0)) < 1e-9
    meta = json.loads((out / "plan.json").read_text())
    assert set(meta["units"]) == set(columns)
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == ["cylinder_lengths.png", "joint_angles.png", "tip_path_xz.png"]
    assert all((out / "figures" / f).stat().st_size > 10_000 for f in figures)
    assert "boom" in result.stdout and "margin" in result.stdout


BAD_SCENARIOS = {
    "unknown key": (LEVELING.replace("ramp_fraction", "ramp_fracton"), "plan.ramp_fracton", "did you mean 'ramp_fraction'"),
    "wrong unit": (LEVELING.replace("tele_length_mm = 2200.0", "tele_length_m = 2.2"), "plan.tele_length_m",
                   "did you mean 'tele_length_mm'"),
    "wrong type": (LEVELING.replace("sample_time_s = 0.01", 'sample_time_s = "fast"'), "plan.sample_time_s",
                   "expected a number in s"),
    "unreachable point": (LEVELING.replace("[7500.0, 0.0, -1000.0]", "[15000.0, 0.0, -1000.0]"),
                          "plan.keypoints[0].tip_mm", "no bucket pitch reaches"),
    "negative duration": (LEVELING.replace("time_s = 10.0", "time_s = -1.0"), "plan.keypoints[1].time_s",
                          "outside the allowed range"),
    "not increasing": (LEVELING.replace("time_s = 10.0", "time_s = 0.0"), "plan.keypoints[1].time_s",
                       "segment durations must be positive"),
    "stroke violated": (LEVELING.replace('pitch = "optimal"', 'pitch = "keypoints"')
                        .replace("tip_mm = [7500.0, 0.0, -1000.0]", "tip_mm = [7500.0, 0.0, -1000.0]\npitch_deg = -80.0")
                        .replace("tip_mm = [5500.0, 0.0, -1000.0]", "tip_mm = [5500.0, 0.0, -1000.0]\npitch_deg = 60.0"),
                        "plan.keypoints[1]", "from key point 0 to key point 1"),
    "bad toml": (LEVELING + "\n[plan\n", "", "not valid TOML"),
    "unsafe name": (LEVELING.replace('name = "leveling"', 'name = "../leveling"'), "scenario.name",
                    "names the output directory"),
}


@pytest.mark.parametrize("case", BAD_SCENARIOS)
def test_bad_scenario_is_one_line_error_and_writes_nothing(tmp_path: Path, case: str):
    """A bad scenario exits 2 with one line naming the file and the key, and writes no output."""
    text, key, words = BAD_SCENARIOS[case]
    scenario = tmp_path / "bad.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    result = excavator("plan", str(scenario), "--out", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"excavator: error: {scenario}: {key}")
    assert words in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [scenario]


def test_failed_plan_keeps_previous_results(tmp_path: Path):
    """A failing run leaves an earlier, complete output directory as it was."""
    out = tmp_path / "out"
    assert excavator("plan", str(ROOT / "scenarios" / "leveling.toml"), "--out", str(out)).returncode == 0
    before = (out / "plan.csv").read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(LEVELING.replace("[7500.0, 0.0, -1000.0]", "[15000.0, 0.0, -1000.0]"))
    assert excavator("plan", str(bad), "--out", str(out)).returncode == 2
    assert (out / "plan.csv").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "out"]


def test_missing_scenario_file(tmp_path: Path):
    """A scenario file that does not exist is a one-line error naming it."""
    result = excavator("plan", str(tmp_path / "nope.toml"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"excavator: error: {tmp_path / 'nope.toml'}: no such file"
