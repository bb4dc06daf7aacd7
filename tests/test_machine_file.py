"""The machine file (scenarios/machine.toml) is the single source of the numbers: the values compiled
into the kinematics library and the generated C header must equal it, and nothing derived may be
written in it twice.
"""
from __future__ import annotations

import ctypes
import importlib.util
import math
import re
import tomllib

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.machine import load_machine
from cosim.project import MACHINE_FILE, ROOT, build_dir
from cosim.twin import Twin

GEN_MACHINE = ROOT / "fmus" / "common" / "gen_machine.py"
DEFINE = re.compile(r"^\s*#define\s+(EXC_MACHINE_\w+)\s+\((.*)\)\s*$")


def _import_gen_machine():
    spec = importlib.util.spec_from_file_location("gen_machine", GEN_MACHINE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen_machine = _import_gen_machine()


@pytest.fixture(scope="module")
def machine() -> dict:
    with open(MACHINE_FILE, "rb") as handle:
        return tomllib.load(handle)


@pytest.fixture(scope="module")
def leaves(machine) -> dict[str, float]:
    items = list(gen_machine.numeric_leaves(machine))
    names = [name for name, _ in items]
    assert len(set(names)) == len(names)
    return dict(items)


def test_library_parameters_equal_machine_file(leaves):
    """Every value compiled into the library equals the machine file's (degrees converted), 1e-12 rel."""
    params = kin.default().parameters()
    assert params, "the library reports no parameters"
    missing = sorted(set(params) - set(leaves))
    assert not missing, f"library parameters not in the machine file: {missing}"
    wrong = []
    for key, value in params.items():
        expected = math.radians(leaves[key]) if "_deg" in key else leaves[key]
        if not math.isclose(value, expected, rel_tol=1e-12, abs_tol=0.0):
            wrong.append(f"{key}: library {value!r}, machine file {expected!r}")
    assert not wrong, "stale build? library values differ from scenarios/machine.toml:\n" + "\n".join(wrong)


def test_geometry_inputs_all_compiled_in(leaves):
    """Every geometric input of the kinematics ([dh] lengths, [limits], strokes, [points]) reaches the library."""
    params = kin.default().parameters()
    geometric = [key for key in leaves
                 if key.startswith(("dh.", "limits.", "points."))
                 or re.fullmatch(r"cylinders\.\w+\.(Lmin|stroke)", key)]
    # alpha1 = 90 deg is the D-H twist that makes the attachment plane vertical; the C code has it
    # built into its equations rather than as a parameter.
    not_in_library = sorted(set(geometric) - set(params) - {"dh.alpha1_deg"})
    assert not not_in_library, f"machine-file geometry the library does not take: {not_in_library}"
    assert leaves["dh.alpha1_deg"] == 90.0


@pytest.mark.parametrize(
    "key", ["points.C_in_upper", "points.F_in_boom", "points.tip_in_bucket", "limits.a3", "limits.theta4_deg"]
)
def test_derived_quantities_not_in_file(machine, leaves, key):
    """A quantity that follows from others (C, F, tip, a3 and theta4 ranges) is not written in the file."""
    section, name = key.split(".")
    assert name not in machine[section], f"{key} is derived and must not be given in the machine file"
    assert not any(leaf == key or leaf.startswith(key + "[") for leaf in leaves)
    assert key not in kin.default().parameters()


def test_derived_a3_range(leaves):
    """The a3 range is [a3_retracted, a3_retracted + tele stroke]: the tele cylinder slides the arm 1:1."""
    lo, hi = kin.default().joint_limits()
    a3_retracted, stroke = leaves["dh.a3_retracted"], leaves["cylinders.tele.stroke"]
    assert lo[3] == pytest.approx(a3_retracted, rel=1e-12, abs=0)
    assert hi[3] == pytest.approx(a3_retracted + stroke, rel=1e-12, abs=0)


def test_derived_theta4_range(leaves):
    """The theta4 range is the bucket four-bar's image of the stroke ends (Lmin -> max, Lmax -> min)."""
    k = kin.default()
    jlo, jhi = k.joint_limits()
    alo, ahi = k.actuator_limits()
    lmin = leaves["cylinders.bucket.Lmin"]
    lmax = lmin + leaves["cylinders.bucket.stroke"]
    assert alo[4] == pytest.approx(lmin, rel=1e-12, abs=0)
    assert ahi[4] == pytest.approx(lmax, rel=1e-12, abs=0)
    act = np.tile(0.5 * (alo + ahi), (2, 1))
    act[:, 4] = [lmin, lmax]
    theta4 = k.cylinders_to_joints(act)[:, 4]
    assert jhi[4] == pytest.approx(theta4[0], abs=1e-12)
    assert jlo[4] == pytest.approx(theta4[1], abs=1e-12)
    # The independent twin maps the limits back onto the stroke ends.
    twin = Twin.from_machine(load_machine())
    q = k.cylinders_to_joints(act)
    q[:, 4] = [jhi[4], jlo[4]]
    np.testing.assert_allclose(twin.actuators_np(q)[:, 4], [lmin, lmax], rtol=0, atol=1e-9)


def test_actuator_limits_from_file(leaves):
    """Cylinder ranges are [Lmin, Lmin + stroke] and the swing range is theta1's, as in the file."""
    lo, hi = kin.default().actuator_limits()
    for c, name in enumerate(["boom", "arm", "tele", "bucket"], start=1):
        lmin, stroke = leaves[f"cylinders.{name}.Lmin"], leaves[f"cylinders.{name}.stroke"]
        assert lo[c] == pytest.approx(lmin, rel=1e-12, abs=0), name
        assert hi[c] == pytest.approx(lmin + stroke, rel=1e-12, abs=0), name
    assert lo[0] == pytest.approx(math.radians(leaves["limits.theta1_deg[0]"]), rel=1e-12, abs=0)
    assert hi[0] == pytest.approx(math.radians(leaves["limits.theta1_deg[1]"]), rel=1e-12, abs=0)


def test_generated_header_matches_machine_file(leaves):
    """The generated header defines one macro per numeric leaf of the file, with the file's value."""
    header = build_dir() / "generated" / "machine_defaults.h"
    assert header.is_file(), f"{header} is missing: build the C code"
    macros: dict[str, float] = {}
    for line in header.read_text(encoding="utf-8").splitlines():
        match = DEFINE.match(line)
        if match:
            assert match.group(1) not in macros, f"{match.group(1)} defined twice"
            macros[match.group(1)] = float(match.group(2))
    expected = {gen_machine.macro_name(key): value for key, value in leaves.items()}
    assert len(expected) == len(leaves), "two machine-file keys map to the same macro name"
    missing = sorted(set(expected) - set(macros))
    assert not missing, f"stale header? no macro for: {missing}"
    extra = sorted(set(macros) - set(expected))
    assert not extra, f"stale header? macros for keys no longer in the file: {extra}"
    wrong = [f"{name}: header {macros[name]!r}, file {value!r}" for name, value in expected.items()
             if not math.isclose(macros[name], value, rel_tol=1e-12, abs_tol=0.0)]
    assert not wrong, "stale header? values differ:\n" + "\n".join(wrong)


def test_macro_names_follow_dotted_keys():
    """macro_name spells the dotted key as EXC_MACHINE_ + upper-case words (the documented examples)."""
    assert gen_machine.macro_name("dh.a2") == "EXC_MACHINE_DH_A2"
    assert gen_machine.macro_name("points.B_in_boom[1]") == "EXC_MACHINE_POINTS_B_IN_BOOM_1"


def _derived_with(changes: dict[str, float]) -> tuple[int, float]:
    """Apply SI values to the compiled geometry by dotted key, derive again: (status, value found)."""
    library = kin.default()._lib
    geometry = ctypes.create_string_buffer(library.exc_geometry_size())
    why = kin._Violation()
    assert library.exc_geometry_default(geometry, ctypes.byref(why)) == 0
    names = {library.exc_geometry_param_name(i).decode(): i for i in range(library.exc_geometry_param_count())}
    library.exc_geometry_param_set.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double]
    library.exc_geometry_derive.argtypes = [ctypes.c_void_p, ctypes.POINTER(kin._Violation)]
    for key, value in changes.items():
        library.exc_geometry_param_set(geometry, names[key], value)
    return library.exc_geometry_derive(geometry, ctypes.byref(why)), why.value


def test_inconsistent_machine_files_are_refused():
    """The library refuses a stroke that maps past its joint limit, and a four-bar that cannot work."""
    assert _derived_with({})[0] == 0
    # the reference's theta2 limit of 60.0 deg cut the boom stroke end (60.012 deg): refused as theta2
    status, value = _derived_with({"limits.theta2_deg[1]": math.radians(60.0)})
    assert status == 2 and math.degrees(value) == pytest.approx(60.0116, abs=1e-3)
    status, _ = _derived_with({"limits.theta3_deg[0]": math.radians(-140.0)})
    assert status == 3
    # a rocker too short to reach: the bucket four-bar cannot be assembled at the stroke start
    assert _derived_with({"points.rocker_KJ": 0.2}) == (12, pytest.approx(1.57))
    # J on the other side of H->K: the linkage folds back and stops curling the bucket within the stroke
    status, length = _derived_with({"points.fourbar_side_J": -1.0})
    assert status == 12 and 1.57 < length < 2.69
