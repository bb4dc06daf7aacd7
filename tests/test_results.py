"""The CSV files' writer (cosim.results.write_table): the bytes np.savetxt wrote before it, for
the numbers a run's records and plans hold and for those %g spells apart."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.results import read_csv, write_csv, write_table


@pytest.mark.parametrize("digits", [12, 17])
def test_write_table_writes_what_savetxt_wrote(tmp_path: Path, digits: int):
    rng = np.random.default_rng(11)
    table = rng.normal(size=(40, 6)) * 10.0 ** rng.integers(-20, 20, size=(40, 6))
    table[0] = [0.0, -0.0, np.nan, np.inf, -np.inf, 1e-5]  # spelled 0, -0, nan, inf, -inf, 1e-05
    table[1] = [0.1, 1e-4, 123456789012.0, 1234567890123.0, 5e-324, 1.7976931348623157e308]
    table[2] = np.round(table[2])
    names = [f"c{i}" for i in range(table.shape[1])]
    write_table(tmp_path / "ours.csv", names, table, digits)
    np.savetxt(tmp_path / "savetxt.csv", table, delimiter=",", header=",".join(names), comments="",
               fmt=f"%.{digits}g")
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "savetxt.csv").read_bytes()


def test_a_table_without_rows_is_its_header(tmp_path: Path):
    write_table(tmp_path / "empty.csv", ["time", "x"], np.empty((0, 2)), 12)
    assert (tmp_path / "empty.csv").read_text() == "time,x\n"


def test_write_csv_reads_back_to_twelve_digits(tmp_path: Path):
    columns = {"time": np.linspace(0.0, 1.0, 11), "x": np.exp(np.linspace(-3.0, 3.0, 11))}
    write_csv(tmp_path / "t.csv", columns)
    read = read_csv(tmp_path / "t.csv")
    assert list(read) == ["time", "x"]
    for name, values in columns.items():
        assert np.allclose(read[name], values, rtol=1e-11, atol=0.0)
