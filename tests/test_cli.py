"""The `excavator plan` command: what it writes, and how it refuses bad scenario files."""
from __future__ import annotations

import filecmp
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import cli
from cosim.project import ROOT
from cosim.results import read_csv

LEVELING = (ROOT / "scenarios" / "leveling.toml").read_text()


def excavator(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def leveling_plan(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """`excavator plan` of the leveling, once for the module: the command and its output directory."""
    out = tmp_path_factory.mktemp("plan") / "leveling"
    return excavator("plan", str(ROOT / "scenarios" / "leveling.toml"), "--out", str(out)), out


def test_plan_writes_csv_json_and_figures(leveling_plan):
    """plan.csv (time + named columns), plan.json (units of every column) and the three figures."""
    result, out = leveling_plan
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
def test_bad_scenario_is_one_line_error_and_writes_nothing(tmp_path: Path, case: str, capsys):
    """A bad scenario exits 2 with one line naming the file and the key, and writes no output.
    (In this process: the exit status through the command itself is test_missing_scenario_file's.)"""
    text, key, words = BAD_SCENARIOS[case]
    scenario = tmp_path / "bad.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["plan", str(scenario), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"excavator: error: {scenario}: {key}")
    assert words in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [scenario]


def test_failed_plan_keeps_previous_results(tmp_path: Path, leveling_plan, capsys):
    """A failing run leaves an earlier, complete output directory as it was (a copy of the
    module's complete plan output)."""
    out = tmp_path / "out"
    completed, complete = leveling_plan
    assert completed.returncode == 0, completed.stderr
    shutil.copytree(complete, out)
    before = (out / "plan.csv").read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(LEVELING.replace("[7500.0, 0.0, -1000.0]", "[15000.0, 0.0, -1000.0]"))
    assert cli.main(["plan", str(bad), "--out", str(out)]) == 2
    assert "no bucket pitch reaches" in capsys.readouterr().err
    assert (out / "plan.csv").read_bytes() == before
    assert not filecmp.dircmp(complete, out).diff_files
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "out"]


def test_missing_scenario_file(tmp_path: Path):
    """A scenario file that does not exist is a one-line error naming it."""
    result = excavator("plan", str(tmp_path / "nope.toml"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"excavator: error: {tmp_path / 'nope.toml'}: no such file"


# `excavator run` under bad input: each refused before anything runs, with one line naming the
# file, the key, the value and what is allowed, exit status 2, nothing written
BAD_RUNS = {
    "zero macro step": (LEVELING.replace("macro_step_s = 0.001", "macro_step_s = 0.0"), [],
                        "{scenario}: run.macro_step_s: 0.0 s is outside the allowed range (0.0, 0.1]"),
    "negative macro step": (LEVELING.replace("macro_step_s = 0.001", "macro_step_s = -0.001"), [],
                            "{scenario}: run.macro_step_s: -0.001 s is outside the allowed range (0.0, 0.1]"),
    "zero output interval": (LEVELING.replace("output_interval_s = 0.01", "output_interval_s = 0.0"), [],
                             "{scenario}: run.output_interval_s: 0.0 s is outside the allowed range (0.0, 10.0]"),
    "negative stop time": (LEVELING.replace("time_s = 10.0", "time_s = -1.0"), [],
                           "{scenario}: plan.keypoints[1].time_s: -1.0 s is outside the allowed range [0.0, inf]"),
    "zero duration": (LEVELING.replace("time_s = 10.0", "time_s = 0.0"), [],
                      "{scenario}: plan.keypoints[1].time_s: 0.0 s is not after the previous key point"),
    "unknown scenario parameter": (LEVELING.replace('"controller.boom.ap"', '"controller.boom.apx"'), [],
                                   '{scenario}: parameters."controller.boom.apx": controller has no parameter '
                                   "'boom.apx'; did you mean controller.boom.ap"),
    "scenario parameter out of range": (LEVELING.replace('"controller.boom.ap" = ', '"controller.boom.ap" = -'), [],
                                        '{scenario}: parameters."controller.boom.ap": -'),
    "scenario parameter not finite": (LEVELING.replace('"controller.boom.ap" = 5.0', '"controller.boom.ap" = nan'), [],
                                      '{scenario}: parameters."controller.boom.ap": nan the parameter\'s unit is not '
                                      "finite"),
    "integer parameter not whole": (LEVELING, ["--set", "boom.count=1.5"],
                                    "boom.count: 1.5: hydraulics.boom.count is an Integer"),
    "--set out of range": (LEVELING, ["--set", "controller.sample_time=-0.005"],
                           "controller.sample_time: -0.005 is outside the range controller.sample_time "
                           "declares, [0.0001, 0.1]"),
    "--set not finite": (LEVELING, ["--set", "controller.boom.ap=inf"], "controller.boom.ap: inf is not finite"),
    "--set unknown": (LEVELING, ["--set", "mechanics.soil.cohesin=1"],
                      "mechanics.soil.cohesin: mechanics has no parameter 'soil.cohesin'; did you mean "
                      "mechanics.soil.cohesion"),
}


@pytest.mark.parametrize("case", BAD_RUNS)
def test_bad_run_input_is_one_line_error_and_writes_nothing(tmp_path: Path, case: str, capsys):
    text, arguments, expected = BAD_RUNS[case]
    for edited in ('"controller.boom.ap" = 5.0', "macro_step_s = 0.001", "output_interval_s = 0.01", "time_s = 10.0"):
        assert edited in LEVELING  # what the cases edit
    scenario = tmp_path / "bad.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["run", str(scenario), "--out", str(out), *arguments]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("excavator: error: " + expected.format(scenario=scenario)), lines[0]
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == [scenario]


def system_with(tmp_path: Path, mechanics: Path) -> Path:
    path = tmp_path / "system.toml"
    path.write_text((ROOT / "scenarios" / "system.toml").read_text().replace('"build/fmus/Mechanics.fmu"',
                                                                             f'"{mechanics}"'))
    return path


def test_missing_or_unreadable_fmu_is_one_line_error(tmp_path: Path, monkeypatch, capsys):
    """The system's FMU missing, not a zip archive, or cut short: exit status 2 with one line naming
    the system file, the key and the FMU; nothing written."""
    from cosim import run as run_module
    from cosim.system import load_system

    truncated = tmp_path / "truncated.fmu"
    truncated.write_bytes((ROOT / "build" / "fmus" / "Mechanics.fmu").read_bytes()[:50_000])
    (tmp_path / "text.fmu").write_text("not an FMU\n")
    scenario = tmp_path / "leveling.toml"
    scenario.write_text(LEVELING)
    for fmu, words in ((tmp_path / "missing.fmu", "is missing"),
                       (tmp_path / "text.fmu", "is not an FMU that can be read"),
                       (truncated, "is not an FMU that can be read: BadZipFile")):
        system = system_with(tmp_path, fmu)
        monkeypatch.setattr(run_module, "load_system", lambda: load_system(system))
        assert cli.main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1
        assert lines[0].startswith(f"excavator: error: {system}: components[3].source: {fmu} {words}")
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            ["leveling.toml", "system.toml", "truncated.fmu", "text.fmu"])


def test_fmu_whose_binary_cannot_be_loaded(tmp_path: Path, monkeypatch, capsys):
    """An FMU whose model description reads but whose binary is not a shared library: exit status
    1, the instance and its FMU named, no traceback, nothing written. (A binary cut short, an ELF
    header with its mapped segments past the end of the file, can make dlopen itself die of
    SIGBUS: no importer survives that.)"""
    import zipfile

    from cosim import run as run_module
    from cosim.system import load_system

    broken = tmp_path / "Mechanics.fmu"
    with zipfile.ZipFile(ROOT / "build" / "fmus" / "Mechanics.fmu") as source, \
            zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            target.writestr(item, b"not a shared library\n" if item.filename.endswith(".so") else data)
    system = system_with(tmp_path, broken)
    monkeypatch.setattr(run_module, "load_system", lambda: load_system(system))
    scenario = tmp_path / "leveling.toml"
    scenario.write_text(LEVELING)
    assert cli.main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 1
    error = capsys.readouterr().err
    assert error.startswith(f"excavator: error: mechanics ({broken}): its binary cannot be loaded")
    assert "Traceback" not in error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Mechanics.fmu", "leveling.toml", "system.toml"]


def test_excavator_sweep_reports_a_failed_point_with_its_settings(tmp_path: Path, capsys):
    """A sweep point the master refuses (a sample time that is no whole multiple of the macro
    step): stored as failed, and `excavator sweep` names it with its settings and the reason."""
    (tmp_path / "short.toml").write_text(LEVELING.replace("time_s = 10.0", "time_s = 1.0")
                                         .replace("[5500.0, 0.0, -1000.0]", "[7400.0, 0.0, -1000.0]"))
    sweep_file = tmp_path / "grid.toml"
    sweep_file.write_text("""
[sweep]
name = "failing"
scenario = "short.toml"
[design]
kind = "grid"
[[parameters]]
name = "controller.sample_time"
values = [0.0025, 0.005]
[kpis]
keep = ["tip_error_mm.max_distance"]
rank_by = "tip_error_mm.max_distance"
""")
    status = cli.main(["sweep", str(sweep_file), "--out", str(tmp_path / "out"), "--workers", "1"])
    result = capsys.readouterr()
    assert status == 0, result.err
    assert "2 points, 2 runs stored (1 failed)" in result.out
    assert ("  failed: point 0 (controller.sample_time=0.0025): controller.sample_time = 0.0025 s must be a whole "
            "multiple of the macro step 0.001 s") in result.out
