"""Each FMU's README lists its parameters with the ranges the built FMU declares: the table between
its markers is what fmus/common/gen_parameter_tables.py writes from build/fmus/<FMU>.fmu."""
from __future__ import annotations

import importlib.util
import zipfile
from pathlib import Path

import pytest

from fmu_helpers import fmu_path

GENERATOR = Path(__file__).resolve().parent.parent / "fmus" / "common" / "gen_parameter_tables.py"


def _import_generator():
    spec = importlib.util.spec_from_file_location("gen_parameter_tables", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generator = _import_generator()


@pytest.mark.parametrize("name", sorted(generator.README_OF))
def test_the_readme_lists_the_parameters_the_fmu_declares(name):
    expected = generator.table(fmu_path(name)) + "\n"
    listed = generator.generated(generator.README_OF[name], name)
    assert listed == expected, (f"{generator.README_OF[name]} differs from {fmu_path(name).name}'s parameters: "
                                f"run `python fmus/common/gen_parameter_tables.py {name}` after building")


def test_a_changed_range_changes_the_table(tmp_path: Path):
    """The table follows the XML: a max edited in a copy of the FMU shows in its table, and a README
    without markers is refused with its name."""
    original = fmu_path("Hydraulics")
    copy = tmp_path / "Hydraulics.fmu"
    with zipfile.ZipFile(original) as source, zipfile.ZipFile(copy, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'min="800" max="1100"', b'min="800" max="1234.5"')
            target.writestr(item, data)
    rows = {line.split(" | ")[0]: line for line in generator.table(copy).splitlines()}
    assert rows["| `oil.density`"] == "| `oil.density` | kg/m3 | 800 | 1234.5 | 870 | oil density |"
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    with pytest.raises(SystemExit, match="README.md: no '<!-- parameters"):
        generator.generated(readme, "Hydraulics")
