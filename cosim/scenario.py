"""Scenario files (scenarios/*.toml): the schema, and loading into typed objects.

Everything is checked before anything runs: unknown keys, types, units (in the key names), ranges,
strictly increasing key-point times. Reachability and stroke limits are checked by the planner,
which names the key point and the time.
"""
from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .machine import ACTUATORS
from .schema import Checker, InputError, Number, NumberMap, Table, TableList, Text

PITCH_MODES = ("optimal", "keypoints")
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

KEYPOINT = Table({
    "time_s": Number("s", lo=0.0),
    "tip_mm": Number("mm", length=3, lo=-50_000.0, hi=50_000.0),
    "pitch_deg": Number("deg", lo=-360.0, hi=360.0, required=False),
})

ACTUATOR_TARGETS = {"swing_deg": ("deg", -180.0, 180.0), "boom_mm": ("mm", 0.0, 10_000.0),
                    "arm_mm": ("mm", 0.0, 10_000.0), "tele_mm": ("mm", 0.0, 10_000.0),
                    "bucket_mm": ("mm", 0.0, 10_000.0)}
MOVES = ("actuators", "line")

VIA = Table({
    "tip_mm": Number("mm", length=3, lo=-50_000.0, hi=50_000.0),
    "pitch_deg": Number("deg", lo=-360.0, hi=360.0),
})

PHASE = Table({
    "name": Text(),
    "duration_s": Number("s", lo=0.0, lo_open=True, hi=3600.0),
    # "actuators": the listed actuators (or the pose of tip_mm + pitch_deg) are reached in actuator
    # space, the others held; "line": the tip moves on a straight line to tip_mm, a3 held
    "move": Text(choices=MOVES),
    "tip_mm": Number("mm", length=3, lo=-50_000.0, hi=50_000.0, required=False),
    "pitch_deg": Number("deg", lo=-360.0, hi=360.0, required=False),
    # a line move may pass through via points (tip and pitch), stopping at each: straight lines
    # between them, the phase's duration shared in proportion to their lengths
    "via": TableList(VIA, min_items=1, required=False),
    **{key: Number(unit, lo=lo, hi=hi, required=False) for key, (unit, lo, hi) in ACTUATOR_TARGETS.items()},
    # whether the tip error KPIs count this phase (not where the bucket is meant to cut soil)
    "tracked": Text(choices=("yes", "no"), required=False, default="yes"),
})

START = Table({
    "tip_mm": Number("mm", length=3, lo=-50_000.0, hi=50_000.0),
    "pitch_deg": Number("deg", lo=-360.0, hi=360.0),
}, required=False)

RUN = Table({
    "macro_step_s": Number("s", lo=0.0, lo_open=True, hi=0.1, required=False, default=1e-3),
    "algorithm": Text(choices=("gauss-seidel", "jacobi", "monolithic"), required=False, default="gauss-seidel"),
    "output_interval_s": Number("s", lo=0.0, lo_open=True, hi=10.0, required=False, default=0.01),
    "extrapolation": Text(choices=("none", "linear"), required=False, default="none"),
    # FMI 2.0's higher-order coupling: the coupled inputs ramp over the macro step (cosim.master)
    "interpolation": Text(choices=("none", "derivatives"), required=False, default="none"),
    # the monolithic reference's relative tolerance (cosim.monolithic)
    "tolerance": Number("1", lo=1e-14, hi=1e-3, required=False, default=1e-8),
}, required=False)

SCHEMA = Table({
    "scenario": Table({
        "name": Text(),
        "description": Text(required=False, default=""),
    }),
    "run": RUN,
    # FMU parameters by "instance.parameter", checked against the FMUs when the run is set up
    "parameters": NumberMap(),
    "plan": Table({
        "sample_time_s": Number("s", lo=0.0, lo_open=True, hi=1.0, required=False, default=0.01),
        "tele_length_mm": Number("mm", lo=0.0, lo_open=True),
        "pitch": Text(choices=PITCH_MODES, required=False, default="optimal"),
        "ramp_fraction": Number("1", lo=0.0, lo_open=True, hi=0.5, required=False, default=0.25),
        # either key points (straight lines of the tip), or a start pose and phases
        "keypoints": TableList(KEYPOINT, min_items=2, required=False),
        "start": START,
        "phases": TableList(PHASE, min_items=1, required=False),
    }),
})


@dataclass(frozen=True)
class KeyPoint:
    time: float  # s
    tip: np.ndarray  # (x, y, z) in m
    pitch: float | None  # rad, or None where the optimiser chooses it


@dataclass(frozen=True)
class Phase:
    name: str
    duration: float  # s
    move: str  # "actuators" or "line"
    tip: np.ndarray | None  # m
    pitch: float | None  # rad
    targets: dict[int, float]  # actuator index -> target (rad or m)
    tracked: bool
    via: tuple[tuple[np.ndarray, float], ...] = ()  # line moves: (tip in m, pitch in rad) on the way


@dataclass(frozen=True)
class PlanSpec:
    sample_time: float  # s
    tele_length: float  # m, telescopic cylinder at the start (held for key-point plans)
    pitch_mode: str
    ramp_fraction: float
    keypoints: tuple[KeyPoint, ...] = ()
    start_tip: np.ndarray | None = None  # m, with phases
    start_pitch: float | None = None  # rad
    phases: tuple[Phase, ...] = ()


@dataclass(frozen=True)
class RunSpec:
    macro_step: float  # s
    algorithm: str
    output_interval: float  # s
    extrapolation: bool
    tolerance: float = 1e-8  # relative, for algorithm = "monolithic"
    interpolation: str = "none"  # "derivatives": FMI 2.0's input derivatives (cosim.master)


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    plan: PlanSpec
    run: RunSpec
    parameters: dict[str, float]


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            raw = tomllib.load(handle)
    except FileNotFoundError:
        raise InputError(path, "", "no such file") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(path, "", f"not valid TOML: {error}") from None
    data = Checker(path).check(SCHEMA, raw)
    name = data["scenario"]["name"]
    if not SAFE_NAME.fullmatch(name):
        raise InputError(path, "scenario.name", f"{name!r} must be letters, digits, '_', '-' or '.' (it names the "
                         "output directory)")
    plan = data["plan"]
    if (plan["keypoints"] is None) == (plan["phases"] is None):
        raise InputError(path, "plan", "give either plan.keypoints or plan.phases (with plan.start), not "
                         + ("both" if plan["keypoints"] else "neither"))
    keypoints = _keypoints(path, plan) if plan["keypoints"] else ()
    phases = _phases(path, plan) if plan["phases"] else ()
    start = plan["start"] or {}
    spec = PlanSpec(plan["sample_time_s"], plan["tele_length_mm"] / 1000.0, plan["pitch"], plan["ramp_fraction"],
                    tuple(keypoints), np.asarray(start["tip_mm"]) / 1000.0 if start else None,
                    float(np.radians(start["pitch_deg"])) if start else None, phases)
    run = data["run"] or Checker(path).check(RUN, {})
    if run["output_interval_s"] < run["macro_step_s"]:
        raise InputError(path, "run.output_interval_s", f"{run['output_interval_s']} s is shorter than the macro "
                         f"step run.macro_step_s = {run['macro_step_s']} s")
    if run["interpolation"] != "none" and run["extrapolation"] != "none":
        raise InputError(path, "run.interpolation", f"\"{run['interpolation']}\" and run.extrapolation = "
                         f"\"{run['extrapolation']}\" exclude each other: set one of them to \"none\"")
    run_spec = RunSpec(run["macro_step_s"], run["algorithm"], run["output_interval_s"], run["extrapolation"] == "linear",
                       run["tolerance"], run["interpolation"])
    return Scenario(path, name, data["scenario"]["description"], spec, run_spec, data["parameters"] or {})


def _keypoints(path: Path, plan: dict) -> list[KeyPoint]:
    keypoints: list[KeyPoint] = []
    for index, point in enumerate(plan["keypoints"]):
        where = f"plan.keypoints[{index}]"
        if index and point["time_s"] <= keypoints[-1].time:
            raise InputError(path, f"{where}.time_s", f"{point['time_s']} s is not after the previous key point "
                             f"({keypoints[-1].time} s): segment durations must be positive")
        if plan["pitch"] == "keypoints" and point["pitch_deg"] is None:
            raise InputError(path, f"{where}.pitch_deg", "missing (plan.pitch = 'keypoints' needs a pitch at every key point)")
        pitch = None if point["pitch_deg"] is None else float(np.radians(point["pitch_deg"]))
        keypoints.append(KeyPoint(point["time_s"], np.asarray(point["tip_mm"]) / 1000.0, pitch))
    return keypoints


def _phases(path: Path, plan: dict) -> tuple[Phase, ...]:
    if plan["start"] is None:
        raise InputError(path, "plan.start", "missing (plan.phases start from plan.start's tip_mm and pitch_deg)")
    phases = []
    for index, entry in enumerate(plan["phases"]):
        where = f"plan.phases[{index}]"
        targets = {}
        for key, (unit, _, _) in ACTUATOR_TARGETS.items():
            if entry[key] is not None:
                actuator = ACTUATORS.index(key.split("_")[0])
                targets[actuator] = float(np.radians(entry[key]) if unit == "deg" else entry[key] / 1000.0)
        tip = None if entry["tip_mm"] is None else np.asarray(entry["tip_mm"]) / 1000.0
        pitch = None if entry["pitch_deg"] is None else float(np.radians(entry["pitch_deg"]))
        if entry["move"] == "line" and (tip is None or targets):
            raise InputError(path, where, "a line move needs tip_mm (and optionally pitch_deg), no actuator targets")
        via = tuple((np.asarray(point["tip_mm"]) / 1000.0, float(np.radians(point["pitch_deg"])))
                    for point in entry["via"] or ())
        if via and entry["move"] != "line":
            raise InputError(path, f"{where}.via", "via points are for line moves")
        if entry["move"] == "actuators":
            if tip is not None and (pitch is None or targets):
                raise InputError(path, where, "an actuators move to a pose needs tip_mm with pitch_deg and no "
                                 "other targets")
            if tip is None and (pitch is not None or not targets):
                raise InputError(path, where, "an actuators move needs actuator targets "
                                 f"({', '.join(ACTUATOR_TARGETS)}) or tip_mm with pitch_deg")
        phases.append(Phase(entry["name"], entry["duration_s"], entry["move"], tip, pitch, targets,
                            entry["tracked"] == "yes", via))
    return tuple(phases)
