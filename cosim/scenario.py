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

from .schema import Checker, InputError, Number, Table, TableList, Text

PITCH_MODES = ("optimal", "keypoints")
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

KEYPOINT = Table({
    "time_s": Number("s", lo=0.0),
    "tip_mm": Number("mm", length=3, lo=-50_000.0, hi=50_000.0),
    "pitch_deg": Number("deg", lo=-360.0, hi=360.0, required=False),
})

SCHEMA = Table({
    "scenario": Table({
        "name": Text(),
        "description": Text(required=False, default=""),
    }),
    "plan": Table({
        "sample_time_s": Number("s", lo=0.0, lo_open=True, hi=1.0, required=False, default=0.01),
        "tele_length_mm": Number("mm", lo=0.0, lo_open=True),
        "pitch": Text(choices=PITCH_MODES, required=False, default="optimal"),
        "ramp_fraction": Number("1", lo=0.0, lo_open=True, hi=0.5, required=False, default=0.25),
        "keypoints": TableList(KEYPOINT, min_items=2),
    }),
})


@dataclass(frozen=True)
class KeyPoint:
    time: float  # s
    tip: np.ndarray  # (x, y, z) in m
    pitch: float | None  # rad, or None where the optimiser chooses it


@dataclass(frozen=True)
class PlanSpec:
    sample_time: float  # s
    tele_length: float  # m, telescopic cylinder held for the cycle
    pitch_mode: str
    ramp_fraction: float
    keypoints: tuple[KeyPoint, ...]


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    plan: PlanSpec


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
    keypoints = []
    for index, point in enumerate(plan["keypoints"]):
        where = f"plan.keypoints[{index}]"
        if index and point["time_s"] <= keypoints[-1].time:
            raise InputError(path, f"{where}.time_s", f"{point['time_s']} s is not after the previous key point "
                             f"({keypoints[-1].time} s): segment durations must be positive")
        if plan["pitch"] == "keypoints" and point["pitch_deg"] is None:
            raise InputError(path, f"{where}.pitch_deg", "missing (plan.pitch = 'keypoints' needs a pitch at every key point)")
        pitch = None if point["pitch_deg"] is None else float(np.radians(point["pitch_deg"]))
        keypoints.append(KeyPoint(point["time_s"], np.asarray(point["tip_mm"]) / 1000.0, pitch))
    spec = PlanSpec(plan["sample_time_s"], plan["tele_length_mm"] / 1000.0, plan["pitch"], plan["ramp_fraction"],
                    tuple(keypoints))
    return Scenario(path, name, data["scenario"]["description"], spec)
