"""Sweep files (cosim.sweep_file) and their designs (cosim.designs)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import sobol_indices

from cosim.designs import Axis, grid, latin_hypercube, one_at_a_time, sobol
from cosim.project import ROOT
from cosim.schema import InputError
from cosim.sweep_file import load_sweep, loads_sweep
from cosim.system import load_system

LEVELING = ROOT / "scenarios" / "leveling.toml"


@pytest.fixture(scope="module")
def system():
    return load_system()


def sweep_text(design: str = 'kind = "latin-hypercube"\nsamples = 8\nseed = 3', parameters: str | None = None,
               kpis: str = 'keep = ["tip_error_mm.*", "relief_margin_bar.*"]\nrank_by = "tip_error_mm.max_distance"',
               extra: str = "") -> str:
    parameters = parameters or ('[[parameters]]\nname = "controller.boom.ap"\nlow = 2.5\nhigh = 10.0\nscale = "log"\n'
                                '[[parameters]]\nname = "valves.spool_overlap"\nlow = 0.05\nhigh = 0.2\n')
    return (f'[sweep]\nname = "test"\nscenario = "{LEVELING}"\n[design]\n{design}\n{parameters}\n'
            f'[kpis]\n{kpis}\n{extra}')


# designs

def test_grid_is_the_cartesian_product_last_axis_fastest():
    axes = (Axis("a", 1.0, 3.0, count=3), Axis("b", 0.0, 0.0, values=(10.0, 20.0)))
    points = grid(axes)
    assert points.tolist() == [[1, 10], [1, 20], [2, 10], [2, 20], [3, 10], [3, 20]]


def test_grid_levels_in_log_scale_and_integers():
    assert np.allclose(Axis("a", 1.0, 100.0, log=True, count=3).levels(), [1.0, 10.0, 100.0])
    assert Axis("n", 1.0, 4.0, integer=True, count=4).levels().tolist() == [1.0, 2.0, 3.0, 4.0]


def test_latin_hypercube_one_point_per_stratum_in_log_space_and_deterministic():
    axes = (Axis("a", 1.0, 100.0, log=True), Axis("b", -2.0, 2.0))
    points = latin_hypercube(axes, 16, seed=5)
    assert points.shape == (16, 2)
    assert np.all((points[:, 0] >= 1.0) & (points[:, 0] <= 100.0)) and np.all(np.abs(points[:, 1]) <= 2.0)
    strata_log = np.floor(np.log(points[:, 0]) / np.log(100.0) * 16)
    strata_linear = np.floor((points[:, 1] + 2.0) / 4.0 * 16)
    assert sorted(strata_log) == list(range(16)) and sorted(strata_linear) == list(range(16))
    assert np.array_equal(points, latin_hypercube(axes, 16, seed=5))
    assert not np.array_equal(points, latin_hypercube(axes, 16, seed=6))


def test_integer_axes_take_every_whole_value_in_range():
    points = latin_hypercube((Axis("n", 1.0, 4.0, integer=True),), 400, seed=0)[:, 0]
    assert set(points.tolist()) == {1.0, 2.0, 3.0, 4.0}
    assert np.all(np.bincount(points.astype(int))[1:] == 100)  # a Latin hypercube: equal shares


def test_sobol_rows_are_a_b_and_ab_i():
    axes = (Axis("a", 0.0, 1.0), Axis("b", 0.0, 1.0), Axis("c", 0.0, 1.0))
    points, layout = sobol(axes, 8, seed=2)
    assert points.shape == (8 * 5, 3) and layout.runs == 40
    a, b = points[:8], points[8:16]
    for i in range(3):
        ab = points[(2 + i) * 8:(3 + i) * 8]
        expected = a.copy()
        expected[:, i] = b[:, i]
        assert np.array_equal(ab, expected)
    with pytest.raises(ValueError, match="power of 2"):
        sobol(axes, 12, seed=2)


def ishigami(x: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_sobol_design_gives_scipy_the_ishigami_indices():
    axes = tuple(Axis(name, -np.pi, np.pi) for name in ("x1", "x2", "x3"))
    points, layout = sobol(axes, 4096, seed=1)
    result = sobol_indices(func=layout.split(ishigami(points)), n=layout.n)
    a, b = 7.0, 0.1  # closed form (Ishigami and Homma 1990)
    variance = 0.5 + a ** 2 / 8 + b * np.pi ** 4 / 5 + b ** 2 * np.pi ** 8 / 18
    v1, v2, v13 = 0.5 * (1 + b * np.pi ** 4 / 5) ** 2, a ** 2 / 8, b ** 2 * np.pi ** 8 * (1 / 18 - 1 / 50)
    assert np.allclose(result.first_order, [v1 / variance, v2 / variance, 0.0], atol=0.03)
    assert np.allclose(result.total_order, [(v1 + v13) / variance, v2 / variance, v13 / variance], atol=0.03)


def test_sobol_design_on_a_linear_function():
    axes = (Axis("x1", 0.0, 1.0), Axis("x2", 0.0, 1.0))
    points, layout = sobol(axes, 1024, seed=4)
    result = sobol_indices(func=layout.split(points[:, 0] + 2.0 * points[:, 1]), n=layout.n)
    assert np.allclose(result.first_order, [0.2, 0.8], atol=0.02)
    assert np.allclose(result.total_order, [0.2, 0.8], atol=0.02)


def test_one_at_a_time_moves_one_parameter_per_block():
    axes = (Axis("a", 1.0, 3.0, count=3, nominal=2.0), Axis("b", 10.0, 20.0, count=2, nominal=15.0))
    points, blocks = one_at_a_time(axes)
    assert points.tolist() == [[2, 15], [1, 15], [2, 15], [3, 15], [2, 10], [2, 20]]
    assert blocks == (slice(1, 4), slice(4, 6))


# sweep files

def test_loads_a_sweep_and_its_points(tmp_path: Path, system):
    path = tmp_path / "s.toml"
    path.write_text(sweep_text(), encoding="utf-8")
    sweep = load_sweep(path, system)
    assert (sweep.name, sweep.kind, sweep.names, sweep.runs) == ("test", "latin-hypercube",
                                                                 ("controller.boom.ap", "valves.spool_overlap"), 8)
    assert sweep.text == path.read_text() and sweep.scenario_path == LEVELING
    assert [p.unit for p in sweep.parameters] == ["1/m", "1"]
    assert sweep.parameters[0].nominal == 5.0  # the scenario's value
    assert sweep.parameters[1].nominal == 0.1  # the FMUs' default
    points = sweep.points()
    assert points == load_sweep(path, system).points() and len(points) == 8
    assert all(2.5 <= p["controller.boom.ap"] <= 10.0 and 0.05 <= p["valves.spool_overlap"] <= 0.2 for p in points)
    assert sweep.run_parameters(points[0])["controller.boom.ai"] == 60.0  # the scenario's, kept
    command = sweep.command(points[0])
    assert command.startswith("excavator run scenarios/leveling.toml --set controller.boom.ap=")
    assert "controller.boom.ai" not in command  # the scenario sets it itself


def test_integer_parameters_give_ints(tmp_path: Path, system):
    path = tmp_path / "s.toml"
    path.write_text(sweep_text(parameters='[[parameters]]\nname = "boom.count"\nlow = 1\nhigh = 3\n'), encoding="utf-8")
    points = load_sweep(path, system).points()
    assert all(type(p["boom.count"]) is int and 1 <= p["boom.count"] <= 3 for p in points)


@pytest.mark.parametrize("text, key, words", [
    (sweep_text(design='kind = "latin-hypercube"\nsampels = 8'), "design.sampels", ["did you mean 'samples'"]),
    (sweep_text(parameters='[[parameters]]\nname = "controller.boom.aq"\nlow = 1.0\nhigh = 2.0\n'),
     "parameters[0].name", ["controller.boom.ap"]),
    (sweep_text(parameters='[[parameters]]\nname = "valves.spool_overlapp"\nlow = 0.1\nhigh = 0.2\n'),
     "parameters[0].name", ["valves.spool_overlap"]),
    (sweep_text(parameters='[[parameters]]\nname = "hydraulics.valves.spool_overlap"\nlow = 0.1\nhigh = 0.2\n'),
     "parameters[0].name", ["bound to the system parameter valves.spool_overlap"]),
    (sweep_text(parameters='[[parameters]]\nname = "valves.spool_overlap"\nlow = 0.1\nhigh = 1.5\n'),
     "parameters[0].high", ["1.5", "[0, 0.4]"]),
    (sweep_text(parameters='[[parameters]]\nname = "controller.boom.ap"\nlow = -1.0\nhigh = 2.0\n'),
     "parameters[0].low", ["-1", "[0, 1000]"]),
    (sweep_text(parameters='[[parameters]]\nname = "boom.count"\nlow = 1.5\nhigh = 3\n'),
     "parameters[0]", ["Integer"]),
    (sweep_text(design='kind = "sobol"\nsamples = 100'), "design.samples", ["power of 2", "128"]),
    (sweep_text(design='kind = "latin-hypercube"'), "design.samples", ["missing"]),
    (sweep_text(design='kind = "grid"\nsamples = 4'), "design.samples", ["no samples"]),
    (sweep_text(design='kind = "grid"'), "parameters[0].count", ["missing"]),
    (sweep_text(design='kind = "factorial"'), "design.kind", ["'grid'"]),
    (sweep_text(parameters='[[parameters]]\nname = "controller.boom.ap"\nlow = 0.0\nhigh = 2.0\nscale = "log"\n'),
     "parameters[0].low", ["above 0"]),
    (sweep_text(kpis='keep = ["tip_error_mm.*"]\nrank_by = "pump_energy_kJ"'), "kpis.rank_by", ["among kpis.keep"]),
    (sweep_text(kpis='keep = ["tip_eror_mm.*"]\nrank_by = "tip_eror_mm.rms"'), "kpis.keep[0]", ["tip_error_mm"]),
    (sweep_text(kpis='keep = ["tip_error_mm.*"]\nrank_by = "tip_error_mm.max_dist"'), "kpis.rank_by",
     ["tip_error_mm.max_distance"]),
    (sweep_text(extra='[[constraints]]\nkpi = "relief_margin_bar.swing.pA"\nat_least = 0.0\n'), "constraints[0].kpi",
     ["no figure of summary.json"]),
    (sweep_text(extra='[[constraints]]\nkpi = "relief_margin_bar.*"\n'), "constraints[0]", ["at_least"]),
    (sweep_text(extra='[[constraints]]\nkpi = "payload_max_kg"\nat_least = 900.0\n'), "constraints[0].kpi",
     ["payload_max_kg is not kept"]),
])
def test_refusals_are_one_line_naming_file_and_key(tmp_path: Path, system, text: str, key: str, words: list[str]):
    path = tmp_path / "bad.toml"
    with pytest.raises(InputError) as caught:
        loads_sweep(text, path, system)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path}: {key}: "), message
    assert caught.value.key == key
    for word in words:
        assert word in message, message


def test_kpi_names_of_phases_and_patterns_load(tmp_path: Path, system):
    kpis = ('keep = ["phase_tip_error_mm.lift.max_distance", "peak_pressure_bar.*.pA", "payload_max_kg"]\n'
            'rank_by = "phase_tip_error_mm.lift.max_distance"')
    assert loads_sweep(sweep_text(kpis=kpis), tmp_path / "s.toml", system).keep[1] == "peak_pressure_bar.*.pA"


def test_kpis_of_a_summary_are_its_kept_numbers_flattened(tmp_path: Path, system):
    sweep = loads_sweep(sweep_text(), tmp_path / "s.toml", system)
    summary = {"name": "leveling", "tip_error_mm": {"max_x": 1.0, "max_distance": 2.5},
               "phase_tip_error_mm": {"p0": {"tracked": True, "rms": 1.0}},
               "relief_margin_bar": {"boom.pA": -3.0, "pump": 20.0}, "pump_energy_kJ": 7.0, "real_time_factor": None}
    assert sweep.kpis(summary) == {"tip_error_mm.max_x": 1.0, "tip_error_mm.max_distance": 2.5,
                                   "relief_margin_bar.boom.pA": -3.0, "relief_margin_bar.pump": 20.0}


def test_without_the_fmus_a_sweep_still_loads_unchecked(tmp_path: Path):
    text = sweep_text(parameters='[[parameters]]\nname = "no.such"\nlow = 1.0\nhigh = 2.0\n')
    sweep = loads_sweep(text, tmp_path / "s.toml", check_fmus=False)
    assert sweep.names == ("no.such",) and sweep.parameters[0].unit is None and len(sweep.points()) == 8


@pytest.mark.parametrize("name, runs", [("leveling_lhs.toml", 64), ("after_dig_valves_grid.toml", 16)])
def test_the_example_sweeps_load(system, name: str, runs: int):
    sweep = load_sweep(ROOT / "scenarios" / "sweeps" / name, system)
    assert sweep.scenario_path.is_file() and len(sweep.points()) == sweep.runs == runs
