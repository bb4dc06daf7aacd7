"""`excavator run` killed (SIGKILL) or interrupted (Ctrl-C, SIGINT) during the simulation, the
writes and the figures: its results directory is the previous complete one, or absent when there
was none, never partial; Ctrl-C ends it with one line and exit status 130; what a killed run
leaves beside it is hidden and removed by the next writer (cosim.results)."""
from __future__ import annotations

import filecmp
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

from cosim import cli, results
from cosim.interrupted import Interrupted
from cosim.project import ROOT
from cosim.results import output_directory, read_csv, remove_stale

LEVELING = ROOT / "scenarios" / "leveling.toml"
FIGURES = ["cylinder_lengths.png", "joint_angles.png", "pressures.png", "pump.png", "soil_payload.png",
           "tip_path_xz.png"]


def short_scenario(directory: Path) -> Path:
    """The leveling's first 0.1 m in 1 s, the bucket's pitch given at both key points (the optimal
    plan's, rounded): without the pitch optimisation's imports and solve, a second less a run."""
    text = (LEVELING.read_text().replace("time_s = 10.0", "time_s = 1.0")
            .replace('pitch = "optimal"', 'pitch = "keypoints"')
            .replace("tip_mm = [7500.0, 0.0, -1000.0]", "tip_mm = [7500.0, 0.0, -1000.0]\npitch_deg = -74.4")
            .replace("tip_mm = [5500.0, 0.0, -1000.0]", "tip_mm = [7400.0, 0.0, -1000.0]\npitch_deg = -77.1"))
    assert text.count("pitch_deg") == 2
    path = directory / "short.toml"
    path.write_text(text)
    return path


def start(scenario: Path, out: Path, scratch: Path) -> subprocess.Popen:
    """`excavator run`, its temporary files (the unpacked FMUs) in scratch."""
    scratch.mkdir(exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--out", str(out)],
                            cwd=ROOT, env={**os.environ, "TMPDIR": str(scratch)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def assert_complete(directory: Path) -> None:
    """Every file a run writes, each one whole."""
    assert sorted(p.name for p in directory.iterdir()) == ["figures", "summary.json", "timeseries.csv"]
    columns = read_csv(directory / "timeseries.csv")
    assert columns["time"][-1] == pytest.approx(1.0) and len(columns["time"]) == 101
    assert set(json.loads((directory / "summary.json").read_text())["tip_error_mm"]) >= {"max_x", "max_z"}
    assert sorted(p.name for p in (directory / "figures").iterdir()) == FIGURES
    for figure in FIGURES:
        data = (directory / "figures" / figure).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")


@pytest.fixture(autouse=True)
def ctrl_c_as_a_shell_delivers_it() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt here and is at its default in the runs started from here, as
    from a user's shell, whatever the test runner left: a pytest-xdist worker process was found with
    SIGINT ignored after other modules' tests, and an ignored signal stays ignored across exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory) -> tuple[Path, Path]:
    """A scenario and the results directory of its uninterrupted run."""
    directory = tmp_path_factory.mktemp("complete")
    scenario = short_scenario(directory)
    out = directory / "results" / "short"
    process = start(scenario, out, directory / "scratch")
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    assert_complete(out)
    assert sorted(p.name for p in out.parent.iterdir()) == ["short"]
    return scenario, out


def staging(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f".{out.name}.staging.*"))


# the moments, each seen from outside: the FMUs unpacked for the simulation, the staging directory
# made (the time series being written), the first figure in it
MOMENTS: dict[str, Callable[[Path, Path], bool]] = {
    "simulation": lambda out, scratch: any(p.name.startswith("cosim_") for p in scratch.iterdir()),
    "writes": lambda out, scratch: bool(staging(out)),
    "figures": lambda out, scratch: any(any((s / "figures").glob("*.png")) for s in staging(out)),
}


def stop_at(process: subprocess.Popen, reached: Callable[[], bool], number: int) -> None:
    """The signal sent once the moment is seen, looked for every 2 ms: the shortest moment, the
    simulation's temporary directory, lasts about 0.1 s (0.11-0.31 s measured with other jobs
    running); looking every 0.5 ms took up to a second of CPU per run, from the run itself."""
    deadline = time.monotonic() + 300
    while not reached():
        assert process.poll() is None, f"the run ended before the moment: {process.communicate()}"
        assert time.monotonic() < deadline
        time.sleep(0.002)
    process.send_signal(number)


def hidden(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("moment", MOMENTS)
@pytest.mark.parametrize("number", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_a_stopped_run_leaves_the_previous_results(complete_run, tmp_path, moment, number):
    scenario, complete = complete_run
    out = tmp_path / "results" / "short"
    out.parent.mkdir()
    previous = not (number == signal.SIGINT and moment == "writes")  # one case without earlier results
    if previous:
        subprocess.run(["cp", "-a", str(complete), str(out)], check=True)
    scratch = tmp_path / "scratch"
    process = start(scenario, out, scratch)
    stop_at(process, lambda: MOMENTS[moment](out, scratch), number)
    _, stderr = process.communicate(timeout=120)
    if previous:
        assert not filecmp.dircmp(complete, out).diff_files
        assert_complete(out)
    else:
        assert not out.exists()
    if number == signal.SIGINT:
        assert (process.returncode, stderr.strip()) == (130, "excavator: interrupted"), stderr
        assert hidden(out) == [] and list(scratch.iterdir()) == [], (hidden(out), list(scratch.iterdir()))
    else:
        assert process.returncode == -signal.SIGKILL
        left = hidden(out)
        assert all(name.startswith(".short.staging.") for name in left)
        assert remove_stale(out) == [out.parent / name for name in left]
        assert hidden(out) == []


def dead_pid() -> int:
    process = subprocess.Popen(["true"])
    process.wait()
    return process.pid


def test_the_next_writer_removes_and_restores_what_killed_ones_left(tmp_path):
    """A staging directory of a process of this host that is gone is removed; one of a live
    process, of another host or of another target kept; a previous directory left without its
    target (the fallback's window) is restored, one left beside its target removed."""
    target = tmp_path / "out"
    dead, host = dead_pid(), results._host()
    stale = [f".out.previous.{host}.{dead}", f".out.staging.{host}.{dead}.x1_y"]
    kept = [f".out.staging.{host}.{os.getpid()}.abc", f".out.staging.otherhost.{dead}.abc",
            f".other.staging.{host}.{dead}.abc"]
    for name in stale + kept:
        (tmp_path / name).mkdir()
        (tmp_path / name / "file").write_text(name)
    assert remove_stale(target) == [tmp_path / name for name in stale]
    assert (target / "file").read_text() == stale[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept + ["out"])
    (tmp_path / stale[0]).mkdir()
    assert remove_stale(target) == [tmp_path / stale[0]]
    assert (target / "file").read_text() == stale[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept + ["out"])


@pytest.mark.parametrize("exchange", [True, False], ids=["exchange", "renames"])
def test_the_new_directory_takes_the_place_of_the_old(tmp_path, monkeypatch, exchange):
    """With the atomic exchange and with the fallback's two renames: the new directory in place,
    nothing else left."""
    if not exchange:
        monkeypatch.setattr(results, "_exchange", lambda a, b: False)
    target = tmp_path / "out"
    for text in ("first", "second"):
        with output_directory(target) as directory:
            (directory / "file").write_text(text)
        assert (target / "file").read_text() == text
        assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_ctrl_c_while_the_directory_is_replaced_waits_for_it(tmp_path, monkeypatch):
    """SIGINT arriving during the replacement: the new directory in place and the old removed
    first, then KeyboardInterrupt."""
    target = tmp_path / "out"
    target.mkdir()
    (target / "file").write_text("old")
    replace = results.replace_directory

    def interrupted(new: Path, old: Path) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        replace(new, old)

    monkeypatch.setattr(results, "replace_directory", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with output_directory(target) as directory:
            (directory / "file").write_text("new")
    assert (target / "file").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_ctrl_c_inside_cvode_is_a_keyboard_interrupt(monkeypatch):
    """SIGINT while CVODE evaluates the monolithic reference's right-hand side (a callback from C):
    KeyboardInterrupt out of the run (an exception left pending in scikits.odes' callback came
    out as a SystemError, and CVODE printed its own error on stderr)."""
    import dataclasses

    import numpy as np

    from cosim import kinematics as kin
    from cosim import monolithic
    from cosim.master import Settings
    from cosim.planning import plan_path
    from cosim.scenario import KeyPoint, load_scenario
    from cosim.system import load_system

    scenario = load_scenario(LEVELING)
    start = scenario.plan.keypoints[0].tip
    points = (KeyPoint(0.0, start, None), KeyPoint(1.0, start + np.array([-0.1, 0.0, 0.0]), None))
    plan = plan_path(dataclasses.replace(scenario.plan, keypoints=points), str(LEVELING), kin.default())
    made = monolithic._CoupledODE.__init__
    calls = []

    def interrupting(self, *arguments) -> None:
        made(self, *arguments)
        rates = self._rates

        def evaluate(*values):
            calls.append(1)
            if len(calls) == 200:
                os.kill(os.getpid(), signal.SIGINT)
            return rates(*values)

        self._rates = evaluate

    monkeypatch.setattr(monolithic._CoupledODE, "__init__", interrupting)
    simulation = monolithic.Monolithic(load_system(), plan, Settings(algorithm="monolithic"),
                                       {"mechanics.soil.profile_z[0]": -5.0})
    try:
        with pytest.raises(KeyboardInterrupt):
            simulation.run()
    finally:
        simulation.free()
    assert 200 <= len(calls) < 300


@pytest.mark.parametrize("interrupt, line", [
    # what Python made of a Ctrl-C that hit zipfile's name decoding while the FMUs were unpacked
    (KeyboardInterrupt("decoding with 'cp437' codec failed (KeyboardInterrupt: )"), "excavator: interrupted"),
    (KeyboardInterrupt(), "excavator: interrupted"),
    (Interrupted("interrupted: 3 runs kept in x.sqlite (0 failed); the same command runs the rest"),
     "excavator: interrupted: 3 runs kept in x.sqlite (0 failed); the same command runs the rest"),
])
def test_ctrl_c_is_one_line_whatever_its_text(monkeypatch, capsys, interrupt, line):
    def interrupted(_argv):
        raise interrupt

    monkeypatch.setattr(cli, "_main", interrupted)
    assert cli.main([]) == 130
    assert capsys.readouterr().err == line + "\n"
