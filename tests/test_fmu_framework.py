"""The FMI 2.0 framework of fmus/common (fmu_fmi2.c, fmu_describe.c, add_fmu in CMake), through the
FMUs it builds: self-contained binaries, a valid and complete modelDescription.xml with a content
GUID, the FMI state machine, exact FMU states across processes, refusals with a logged reason,
memory only through the importer's callbacks, and doStep's time handling.

The static checks run on every FMU in build/fmus and on the framework's test model FmuFrameworkTest
(fmus/common/fmu_framework_test.c: a first-order lag with periodic jumps, closed-form in both
interfaces); the behavioural ones on the Controller (a sampled model without continuous states) and
on FmuFrameworkTest (continuous states, derivatives, advance() and its failure).
"""
from __future__ import annotations

import ctypes
import io
import json
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave, fmi2LastSuccessfulTime, fmi2Terminated

from fmu_helpers import FMU_DIR, ROOT, Instance, Memory, extracted, fails, fmu_path, model_description

BUILT = sorted(p.stem for p in FMU_DIR.glob("*.fmu")) or ["Controller"]
ALL_BUILT = BUILT + ["FmuFrameworkTest"]
FMI2_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2EnterEventMode", "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetEventIndicators", "fmi2GetContinuousStates", "fmi2GetDerivatives",
    "fmi2GetNominalsOfContinuousStates", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}
H = 1e-3


def binary(name: str) -> Path:
    return extracted(name) / "binaries" / "linux64" / f"{name}.so"


def xml_root(name: str) -> ET.Element:
    return ET.fromstring((extracted(name) / "modelDescription.xml").read_bytes())


# ---- the binary ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL_BUILT)
def test_binary_depends_only_on_libc_and_libm(name):
    out = subprocess.run(["ldd", str(binary(name))], capture_output=True, text=True, check=True).stdout
    libraries = {line.split()[0] for line in out.splitlines() if line.strip()}
    allowed = re.compile(r"^(linux-vdso\.so\.1|libc\.so\.6|libm\.so\.6|/lib64/ld-linux-x86-64\.so\.2)$")
    assert libraries and all(allowed.match(lib) for lib in libraries), libraries


def dynamic_symbols(name: str, kind: str) -> set[str]:
    out = subprocess.run(["nm", "-D", kind, str(binary(name))], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}


@pytest.mark.parametrize("name", ALL_BUILT)
def test_binary_exports_exactly_the_fmi2_functions(name):
    assert dynamic_symbols(name, "--defined-only") == FMI2_FUNCTIONS


@pytest.mark.parametrize("name", ALL_BUILT)
def test_binary_neither_allocates_nor_opens_files_itself(name):
    """Memory comes from the importer's callbacks, and nothing is read from the working directory:
    only an FMU whose model has a table (it ships resources/) opens a file, its own resource, by the
    absolute path of fmuResourceLocation."""
    forbidden = {"malloc", "calloc", "realloc", "free", "fopen", "open", "openat", "getcwd", "getenv", "chdir",
                 "printf", "fprintf", "puts", "exit", "abort"}
    with zipfile.ZipFile(fmu_path(name)) as archive:
        has_table = any(f.startswith("resources/") for f in archive.namelist())
    undefined = dynamic_symbols(name, "--undefined-only")
    assert not undefined & (forbidden - {"fopen"} if has_table else forbidden)
    assert ("fopen" in undefined) == has_table


# ---- the package and its description -----------------------------------------------------------------

@pytest.mark.parametrize("name", ALL_BUILT)
def test_archive_layout_and_source_files(name):
    with zipfile.ZipFile(fmu_path(name)) as archive:
        files = set(archive.namelist())
    assert {"modelDescription.xml", f"binaries/linux64/{name}.so", "documentation/index.html"} <= files
    for interface in ("ModelExchange", "CoSimulation"):
        listed = [f.get("name") for f in xml_root(name).find(interface).find("SourceFiles")]
        assert listed[0] == "fmu_fmi2.c" and all(f"sources/{f}" in files for f in listed)
    for header in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmu_model.h",
                   "fmu_guid.h", "machine_defaults.h"):
        assert f"sources/{header}" in files
    assert all(not f.startswith("/") and "\\" not in f for f in files)


def test_fmpy_finds_no_problem_in_any_fmu():
    sys.path.insert(0, str(ROOT))
    from cosim.fmu_validate import print_table, validate_all

    rows = validate_all(ROOT / "build")
    assert {row.fmu.stem for row in rows} == set(BUILT)
    assert all(problems == [] for _, problems in rows), [row for row in rows if row.problems]
    missing = validate_all(ROOT / "no-such-build")
    assert len(missing) == 1 and missing[0].problems
    text = io.StringIO()
    print_table(rows + missing, text)
    assert re.search(r"Controller\.fmu +ok", text.getvalue()) and "1 problem" in text.getvalue()


def test_fmpy_finds_no_problem_in_the_framework_test_model():
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_path("FmuFrameworkTest"))) == []


@pytest.mark.parametrize("name", ALL_BUILT)
def test_model_description_is_complete_and_honest(name):
    root = xml_root(name)
    assert root.get("fmiVersion") == "2.0" and root.get("variableNamingConvention") == "structured"
    me, cs = root.find("ModelExchange"), root.find("CoSimulation")
    for interface in (me, cs):
        assert interface.get("modelIdentifier") == name
        assert interface.get("canGetAndSetFMUstate") == interface.get("canSerializeFMUstate") == "true"
        # the models with partial derivatives (tests/test_directional_derivatives.py) say so
        provides = name in ("Hydraulics", "Mechanics", "FmuFrameworkTest")
        assert interface.get("providesDirectionalDerivative") == ("true" if provides else "false")
        assert "needsExecutionTool" not in interface.attrib
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    # first-order coupling where the models declare it (tests/test_higher_order_coupling.py)
    coupled = name in ("Hydraulics", "Mechanics")
    assert cs.get("canInterpolateInputs") == ("true" if coupled else "false")
    assert cs.get("maxOutputDerivativeOrder") == ("1" if coupled else "0")
    experiment = root.find("DefaultExperiment")
    assert all(experiment.get(k) for k in ("startTime", "stopTime", "tolerance", "stepSize"))
    defined = {u.get("name") for u in root.find("UnitDefinitions")}
    variables = list(root.find("ModelVariables"))
    used = {v[0].get("unit") for v in variables if v[0].get("unit")}
    assert used == defined, "every unit used is defined, and only those"
    assert all(v.get("description") for v in variables)
    structure = root.find("ModelStructure")
    outputs = [int(u.get("index")) for u in structure.find("Outputs")]
    assert outputs == [i + 1 for i, v in enumerate(variables) if v.get("causality") == "output"]
    for unknown in structure.iter("Unknown"):
        deps = [int(d) for d in unknown.get("dependencies", "").split()]
        assert deps == sorted(set(deps)) and all(1 <= d <= len(variables) for d in deps)


def fnv1a_128(data: bytes) -> int:
    h, prime = 0x6C62272E07BB014262B821756295C58D, (1 << 88) + 0x13B
    for byte in data:
        h = ((h ^ byte) * prime) % (1 << 128)
    return h


@pytest.mark.parametrize("name", ALL_BUILT)
def test_guid_is_the_hash_of_the_description(name):
    text = (extracted(name) / "modelDescription.xml").read_bytes()
    guid = model_description(name).guid
    digest = f"{fnv1a_128(text.replace(guid.encode(), b'')):032x}"
    assert guid == f"{{{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:]}}}"
    assert f'"{guid}"' in (extracted(name) / "sources" / "fmu_guid.h").read_text()


def compile_sources(name: str, target: Path) -> Path:
    """gcc on sources/ alone, with the files the XML's SourceFiles lists (flat include directory),
    linked with no symbol left undefined (a source missing from the list fails here). Without
    optimisation, a third of the time of -O2: the warnings that need the optimiser's analyses
    are the build's, which compiles these same files at -O3 with -Werror (fmus/CMakeLists.txt)."""
    sources = extracted(name) / "sources"
    listed = [f.get("name") for f in xml_root(name).find("CoSimulation").find("SourceFiles")]
    library = target / f"{name}.so"
    run = subprocess.run(["gcc", "-std=c99", "-O0", "-shared", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra",
                          "-Werror", "-pedantic", f"-I{sources}", *(str(sources / f) for f in listed), "-lm",
                          "-Wl,--no-undefined", "-o", str(library)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return library


@pytest.mark.parametrize("name", ALL_BUILT)
def test_compiles_from_its_sources_alone(name, tmp_path):
    compile_sources(name, tmp_path)


def test_compiled_from_sources_it_behaves_the_same(tmp_path):
    library = compile_sources("Controller", tmp_path)

    def run(library_path=None):
        md = model_description("Controller")
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(extracted("Controller")), modelIdentifier="Controller",
                        instanceName="compiled", libraryPath=library_path)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        out = []
        for n in range(60):
            fmu.setReal([vr["boom.reference"], vr["boom.length"]], [2.6, 2.5 + 0.001 * n])
            fmu.doStep(n * H, H)
            out.append(fmu.getReal([vr["boom.command"]])[0])
        fmu.terminate()
        fmu.freeInstance()
        return out

    assert run(str(library)) == run()


# ---- FMU states ---------------------------------------------------------------------------------------

def drive(inst: Instance, first: int, count: int) -> list[float]:
    """count steps from step number first, with inputs that depend on the step number only."""
    vr_in = inst.vr("boom.reference", "boom.length", "swing.reference", "swing.angle")
    vr_out = inst.vr("boom.command", "swing.command")
    out = []
    for n in range(first, first + count):
        inst.fmu.setReal(vr_in, [2.55 + 0.03 * math.sin(7.0 * n * H), 2.5375 + 0.01 * math.sin(5.0 * n * H),
                                 0.3, 0.2 * math.cos(3.0 * n * H)])
        inst.fmu.doStep(n * H, H)
        out.extend(inst.fmu.getReal(vr_out))
    return out


def test_state_get_and_set_round_trip_exactly():
    inst = Instance()
    inst.start()
    drive(inst, 0, 103)
    state = inst.fmu.getFMUstate()
    first = drive(inst, 103, 250)
    inst.fmu.setFMUstate(state)
    assert drive(inst, 103, 250) == first
    copy = inst.fmu.deSerializeFMUstate(inst.fmu.serializeFMUstate(state))
    inst.fmu.setFMUstate(copy)
    assert drive(inst, 103, 250) == first
    inst.fmu.freeFMUstate(state)
    inst.fmu.freeFMUstate(copy)
    inst.free()


def test_serialized_state_restores_in_another_process(tmp_path):
    inst = Instance()
    inst.start()
    drive(inst, 0, 77)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    (tmp_path / "state.bin").write_bytes(blob)
    here = drive(inst, 77, 200)
    script = f"""
import json, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from fmu_helpers import Instance
from test_fmu_framework import drive
inst = Instance(instance_name="elsewhere")
inst.start()
state = inst.fmu.deSerializeFMUstate(open({str(tmp_path / "state.bin")!r}, "rb").read())
inst.fmu.setFMUstate(state)
print(json.dumps(drive(inst, 77, 200)))
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout.strip().splitlines()[-1]) == here
    inst.free()


def corrupt(blob: bytes, offset: int, value: bytes) -> bytes:
    return blob[:offset] + value + blob[offset + len(value):]


@pytest.mark.parametrize("damage, reason", [
    (lambda b: corrupt(b, 0, b"XXXX"), "magic"),
    (lambda b: corrupt(b, 4, (99).to_bytes(4, "little")), "version"),
    (lambda b: b[:-8], "size"),
    (lambda b: b[:10], "too few"),
    (lambda b: corrupt(b, 8, (len(b) + 8).to_bytes(8, "little")), "size"),
    (lambda b: corrupt(b, 24, b"{0"), "another FMU or build"),
])
def test_foreign_or_damaged_state_is_refused_with_the_reason(damage, reason):
    inst = Instance()
    inst.start()
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    assert fails(inst.fmu.deSerializeFMUstate, damage(blob)) == 3
    assert reason in inst.errors()
    inst.free()


def test_model_exchange_state_is_refused_by_a_co_simulation_instance():
    me = Instance(kind="ME")
    me.start()
    blob = me.fmu.serializeFMUstate(me.fmu.getFMUstate())
    cs = Instance()
    cs.start()
    assert fails(cs.fmu.deSerializeFMUstate, blob) == 3
    assert "Model Exchange instance" in cs.errors()
    me.free()
    cs.free()


# ---- instances, memory -----------------------------------------------------------------------------------

def test_instances_in_one_process_are_independent():
    alone = Instance(instance_name="alone")
    alone.set(boom_ap=12.0)
    alone.start()
    expected = drive(alone, 0, 100)
    a, b = Instance(instance_name="a"), Instance(instance_name="b")
    a.set(boom_ap=12.0)
    a.start()
    b.start()
    out_a = []
    for n in range(0, 100, 10):  # interleaved, b with other gains and inputs
        out_a += drive(a, n, 10)
        b.fmu.setReal(b.vr("boom.length"), [1.9])
        b.fmu.doStep(n * H, 10 * H)
    assert out_a == expected
    for inst in (alone, a, b):
        inst.free()


def test_memory_comes_from_the_callbacks_none_while_stepping_and_all_is_returned():
    memory = Memory()
    inst = Instance(memory=memory)
    assert memory.allocations > 0 and memory.live
    inst.start()
    drive(inst, 0, 5)
    before = memory.allocations
    drive(inst, 5, 300)
    assert memory.allocations == before, "no allocation in the step path"
    state = inst.fmu.getFMUstate()
    assert memory.allocations == before + 1
    inst.fmu.freeFMUstate(state)
    inst.fmu.terminate()
    inst.free()
    assert memory.live == set(), "everything allocated was freed"


# ---- the state machine and refusals ----------------------------------------------------------------------

def test_call_sequence_is_enforced_with_a_logged_reason():
    inst = Instance()
    assert fails(inst.fmu.doStep, 0.0, H) == 3
    assert "fmi2DoStep: not allowed in the instantiated state" in inst.errors()
    inst.fmu.reset()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    assert fails(inst.fmu.doStep, 0.0, H) == 3
    assert "not allowed in Initialization Mode" in inst.errors()
    inst.fmu.reset()
    inst.start()
    new_discrete_states = inst.fmu.dll.fmi2NewDiscreteStates  # FMPy's slave class has no ME functions
    new_discrete_states.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    assert new_discrete_states(inst.fmu.component, None) == 3
    assert "instantiated for Co-Simulation" in inst.errors()
    inst.free()


def test_after_an_error_only_reset_or_a_saved_state_lead_on():
    inst = Instance()
    inst.start()
    drive(inst, 0, 10)
    state = inst.fmu.getFMUstate()
    assert fails(inst.fmu.setReal, inst.vr("arm.length"), [math.nan]) == 3
    assert fails(inst.fmu.doStep, 10 * H, H) == 3
    assert "error state" in inst.errors()
    inst.fmu.setFMUstate(state)  # restores the phase too
    drive(inst, 10, 5)
    inst.fmu.reset()
    inst.start()
    drive(inst, 0, 5)
    inst.free()


def test_do_step_lands_on_the_communication_point_and_tolerates_drift():
    inst = Instance()
    inst.start()
    t = 0.0
    for _ in range(1000):  # a master accumulating t += h drifts from n*h
        inst.fmu.doStep(t, H)
        t += H
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t
    assert t != 1.0
    inst.fmu.doStep(t * (1.0 + 3e-12), H)  # round-off in the master's time is accepted
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t * (1.0 + 3e-12) + H
    assert not inst.fmu.getBooleanStatus(fmi2Terminated)
    inst.free()


@pytest.mark.parametrize("t, h, reason", [(0.0, 0.0, "must be finite and > 0"), (0.0, -H, "must be finite and > 0"),
                                          (0.0, math.nan, "must be finite and > 0"),
                                          (1e-6, H, "differs from the FMU's time")])
def test_bad_steps_are_refused(t, h, reason):
    inst = Instance()
    inst.start()
    assert fails(inst.fmu.doStep, t, h) == 3
    assert reason in inst.errors()
    inst.free()


def test_steps_past_the_stop_time_are_refused():
    inst = Instance()
    inst.start(stop_time=0.01)
    for n in range(10):
        inst.fmu.doStep(n * H, H)
    assert fails(inst.fmu.doStep, 10 * H, H) == 3
    assert "after the stop time" in inst.errors()
    inst.free()


def test_wrong_guid_is_refused_at_instantiation():
    with pytest.raises(Exception, match="Failed to instantiate"):
        Instance(guid="{00000000-0000-0000-0000-000000000000}")


def test_unsupported_functions_say_why():
    inst = Instance()
    inst.start()
    assert fails(inst.fmu.getDirectionalDerivative, inst.vr("boom.command"), inst.vr("boom.length"), [1.0]) == 3
    assert "providesDirectionalDerivative" in inst.errors()
    inst.fmu.reset()
    inst.start()
    assert fails(inst.fmu.setRealInputDerivatives, inst.vr("boom.length"), [1], [0.1]) == 3
    assert "canInterpolateInputs" in inst.errors()
    inst.fmu.reset()
    inst.start()
    assert fails(inst.fmu.getString, [0]) == 3
    assert "not a String variable" in inst.errors()
    inst.free()


def test_log_categories_filter_the_messages():
    def categories(inst):
        return [c for _, c, _ in inst.log]

    inst = Instance()  # default: every category on, debug logging (events) off
    inst.start()
    inst.fmu.doStep(0.0, 0.0125)
    fails(inst.fmu.doStep, 0.0125, -1.0)
    assert categories(inst) == ["logStatusError"]
    inst.free()
    inst = Instance(logging_on=True)
    inst.fmu.setDebugLogging(True, ["logEvents"])
    inst.start()
    inst.fmu.doStep(0.0, 0.0125)
    events = [m for _, c, m in inst.log if c == "logEvents"]
    assert len(events) == 2 and "time event at 0.0050000000000000001 s" in events[0]
    fails(inst.fmu.doStep, 0.0125, -1.0)
    assert categories(inst) == ["logEvents"] * 2, "errors filtered out: only logEvents was asked for"
    inst.free()
    inst = Instance()
    inst.fmu.setDebugLogging(True, ["logAll"])
    inst.start()
    inst.fmu.doStep(0.0, 0.0125)
    fails(inst.fmu.doStep, 0.0125, -1.0)
    assert categories(inst) == ["logEvents"] * 2 + ["logStatusError"]
    inst.free()
    inst = Instance()
    assert fails(inst.fmu.setDebugLogging, True, ["logNoSuchThing"]) == 3
    assert "unknown log category logNoSuchThing" in inst.errors()
    inst.free()


def test_reset_then_rerun_is_bit_identical():
    inst = Instance()
    inst.start()
    first = drive(inst, 0, 300)
    inst.fmu.reset()
    inst.start()
    assert drive(inst, 0, 300) == first
    inst.free()


def test_model_exchange_has_no_states_and_announces_the_samples():
    inst = Instance(kind="ME")
    inst.start()
    fmu = inst.fmu
    assert fmu.fmi2GetContinuousStates(fmu.component, None, 0) == 0
    assert fmu.fmi2GetDerivatives(fmu.component, None, 0) == 0
    assert fmu.fmi2GetEventIndicators(fmu.component, None, 0) == 0
    info = inst.event_info
    assert info[4] and info[5] == pytest.approx(0.005, abs=1e-15)
    before = inst.get("boom.command")
    fmu.setTime(0.003)  # an event that is not a sample: nothing changes
    inst.set(boom_length=1.9)
    fmu.enterEventMode()
    assert fmu.newDiscreteStates()[5] == info[5]
    assert inst.get("boom.command") == before
    inst.free()


def test_variable_and_long_steps_take_every_sample_inside():
    """Steps of any length (canHandleVariableCommunicationStepSize): every sample t_k in [t, t + h)
    is taken, with the inputs set for that step; the command read at t + h is the last one (a
    sample at t + h is the next step's)."""
    from test_controller import Law, gains_of

    rng = np.random.default_rng(7)
    inst = Instance()
    inst.start(boom_reference=2.6, boom_length=2.5)
    stepper = Law(gains_of(inst, "boom"))
    expected = stepper.sample(2.6, 0.0, 2.5)
    assert inst.get("boom.command")[0] == expected
    vr = inst.vr("boom.length", "boom.command")
    t, k = 0.0, 1
    for _ in range(150):
        h = float(rng.choice([0.0003, 0.001, 0.0049, 0.005, 0.0125, 0.017]))
        y = 2.5 + 0.1 * math.sin(t)
        inst.fmu.setReal(vr[:1], [y])
        inst.fmu.doStep(t, h)
        t += h
        while k * 0.005 < t - 1e-9 * max(1.0, t):
            expected = stepper.sample(2.6, 0.0, y)
            k += 1
        assert inst.fmu.getReal(vr[1:])[0] == pytest.approx(expected, abs=1e-12)
    assert k > 200
    inst.free()


# ---- continuous states: the framework's test model ---------------------------------------------------------

LAG = {"T": 0.5, "period": 0.25, "jump": 0.1}


def lag_exact(t: float, u: float, x0: float = 0.0, left: bool = False) -> float:
    """x(t) of FmuFrameworkTest for a constant input: the lag between jumps, + jump at k*period.
    left: the value just before a jump at t (what Co-Simulation reads after a step ending on it)."""
    x, t0 = x0, 0.0
    k = 1
    while (k * LAG["period"] < t - 1e-12) if left else (k * LAG["period"] <= t + 1e-12):
        x = u + (x - u) * math.exp(-(k * LAG["period"] - t0) / LAG["T"]) + LAG["jump"]
        t0 = k * LAG["period"]
        k += 1
    return u + (x - u) * math.exp(-(t - t0) / LAG["T"])


def reals(n: int):
    return (ctypes.c_double * n)()


def test_me_states_derivatives_nominals_and_a_state_changing_event():
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start(u=1.0)
    fmu, c = inst.fmu, inst.fmu.component
    x, dx, nominal = reals(1), reals(1), reals(1)
    fmu.fmi2GetContinuousStates(c, x, 1)
    fmu.fmi2GetDerivatives(c, dx, 1)
    fmu.fmi2GetNominalsOfContinuousStates(c, nominal, 1)
    assert (x[0], dx[0], nominal[0]) == (0.0, 1.0 / LAG["T"], 2.0)
    x[0] = 0.3
    fmu.fmi2SetContinuousStates(c, x, 1)
    fmu.fmi2GetDerivatives(c, dx, 1)
    assert dx[0] == pytest.approx((1.0 - 0.3) / LAG["T"], abs=1e-15) and inst.get("y") == [0.3]
    assert fails(fmu.fmi2SetContinuousStates, c, x, 2) == 3 and "2 states passed" in inst.errors()
    inst.free()
    inst = Instance("FmuFrameworkTest", kind="ME")
    inst.start(u=1.0)
    assert inst.event_info[5] == LAG["period"]
    fmu, c = inst.fmu, inst.fmu.component
    fmu.setTime(LAG["period"])
    fmu.enterEventMode()
    info = fmu.newDiscreteStates()
    assert info[3] == 1 and info[5] == 2 * LAG["period"], "the jump changed the state; next event announced"
    fmu.fmi2GetContinuousStates(c, x, 1)
    assert x[0] == LAG["jump"]
    inst.free()


def test_me_in_simulate_fmu_matches_the_closed_form():
    from fmpy import simulate_fmu

    r = simulate_fmu(str(fmu_path("FmuFrameworkTest")), fmi_type="ModelExchange", stop_time=1.0,
                     relative_tolerance=1e-9, output_interval=0.01, start_values={"u": 1.0}, output=["y"],
                     record_events=False)
    expected = [lag_exact(t, 1.0) for t in r["time"]]
    np.testing.assert_allclose(r["y"], expected, rtol=0, atol=1e-6)


def test_cs_advances_exactly_across_events_with_any_step():
    rng = np.random.default_rng(3)
    inst = Instance("FmuFrameworkTest")
    inst.start(u=1.0)
    t = 0.0
    for _ in range(60):
        h = float(rng.choice([0.001, 0.01, 0.0625, 0.25, 0.3]))
        inst.fmu.doStep(t, h)
        t += h
        assert inst.get("y")[0] == pytest.approx(lag_exact(t, 1.0, left=True), abs=1e-12)
    inst.free()


def test_cs_takes_an_event_at_the_step_start_and_leaves_one_at_its_end():
    """doStep(t, h) takes the events with t <= t_e < t + h, each within the time tolerance: a step
    that ends on the jump at 0.25 s (or 1e-12 s short of it) reads x before it; the next step takes
    it at its start, before its input acts (also when the master's time is 1e-12 s past it)."""
    period = LAG["period"]
    for end, start in ((period, period), (period - 1e-12, period - 1e-12), (period, period + 1e-12)):
        inst = Instance("FmuFrameworkTest")
        inst.start(u=1.0)
        inst.fmu.doStep(0.0, end)
        before = 1.0 - math.exp(-end / LAG["T"])
        assert inst.get("y")[0] == pytest.approx(before, abs=1e-15)
        inst.set(u=3.0)  # the input of the next step, after the jump
        inst.fmu.doStep(start, 0.01)
        expected = 3.0 + (before + LAG["jump"] - 3.0) * math.exp(-0.01 / LAG["T"])
        assert inst.get("y")[0] == pytest.approx(expected, abs=1e-12)
        inst.free()
    inst = Instance("FmuFrameworkTest")  # an event strictly inside a step: taken at its instant
    inst.start(u=1.0)
    inst.fmu.doStep(0.0, 0.2)
    inst.set(u=3.0)
    inst.fmu.doStep(0.2, 0.1)
    x = 3.0 + (lag_exact(0.2, 1.0) - 3.0) * math.exp(-0.05 / LAG["T"]) + LAG["jump"]
    assert inst.get("y")[0] == pytest.approx(3.0 + (x - 3.0) * math.exp(-0.05 / LAG["T"]), abs=1e-12)
    inst.free()


def test_a_failing_advance_discards_the_step_and_restores_the_state():
    inst = Instance("FmuFrameworkTest")
    inst.start(u=1.0, x_limit=0.5)
    t, last = 0.0, None
    while True:
        state = inst.fmu.getFMUstate()
        try:
            inst.fmu.doStep(t, 0.1)
        except Exception as error:
            assert getattr(error, "status", None) == 2  # fmi2Discard
            break
        t += 0.1
        last = inst.get("y")[0]
    assert "would pass x_limit = 0.5" in inst.errors()
    # The step went through the event at 0.25 s (x jumps), then failed: the FMU stands at the event.
    stood = inst.fmu.getRealStatus(fmi2LastSuccessfulTime)
    assert t <= stood < t + 0.1
    assert inst.get("y")[0] == pytest.approx(lag_exact(stood, 1.0), abs=1e-12)
    assert fails(inst.fmu.doStep, stood, 0.1) == 3 and "step-failed state" in inst.errors()
    inst.fmu.setFMUstate(state)  # the master's rollback: back to t, with a higher limit
    inst.set_named({"x_limit": 5.0})
    inst.fmu.doStep(t, 0.1)
    assert inst.get("y")[0] == pytest.approx(lag_exact(t + 0.1, 1.0, left=True), abs=1e-12) and last is not None
    inst.fmu.terminate()
    inst.free()


def test_cross_parameter_check_at_initialization_and_while_running():
    inst = Instance("FmuFrameworkTest")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set_named({"x_start": 20.0})
    assert fails(inst.fmu.exitInitializationMode) == 3
    assert "x_start = 20 must lie below x_limit = 10" in inst.errors()
    inst.fmu.reset()
    inst.start()
    assert fails(inst.fmu.setReal, inst.vr("x_limit"), [-1.0]) == 3
    assert "must lie below x_limit = -1" in inst.errors()
    inst.free()
