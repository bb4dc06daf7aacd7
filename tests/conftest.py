"""The order of the test modules: those with the longest single tests first (`make test` runs the
suite on one pytest-xdist worker per core, each taking its share of the collection in order and
stealing from the end of another's queue when it runs out; a long test left for the end keeps one
core busy while the other has nothing left to do). Each module stays in one piece, in its own
order, so that its module fixtures are made once per worker."""
from __future__ import annotations

import pytest

# by their longest test or module fixture, as measured with --durations (FMPy's SSP master over
# the whole leveling; wine's prefix and runs; the figure worker; `excavator sweep` on a local
# cluster; the reference run through the CLI; the sweep and plan commands; the CVODE reference of
# the hydraulics; the fuzzer's shrinking; `excavator run` itself; the interrupted runs; the sweep
# reports' figures; `excavator run --fmi 3`)
LONGEST_FIRST = ("test_ssp.py", "test_win64.py", "test_plots.py", "test_sweep_engine.py", "test_monolithic.py",
                 "test_cli.py", "test_hydraulics_reference.py", "test_fmi_fuzz.py", "test_master.py",
                 "test_cli_interrupted.py", "test_sweep_report.py", "test_fmi3.py")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each module's own order kept
