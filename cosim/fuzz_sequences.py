"""The fuzzer's call sequences: random and directed blocks of FMI 2.0 calls on one FMU, chosen by a
seeded random generator and steered by the statuses the FMU returns (so that a sequence gets past
initialization as often as it stays out of order). The FMU is deterministic, so a seed gives the
same sequence every time; the executor records it, and the record replays without this module.

Instance slots: 0 a Co-Simulation instance of the FMU under test, 1 a Model Exchange one, 2 a
second Co-Simulation one (states from another instance, instances disturbing each other), 3 an
instance of another FMU (its states must be refused).
"""
from __future__ import annotations

import math
import random
from typing import Any, Callable

from cosim.fuzz_calls import CO_SIMULATION, FMI2_FUNCTIONS, MODEL_EXCHANGE, Executor, FmuInfo, Instance, Variable

SPECIAL_REALS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-310,
                 0.0, -0.0, -1.0, 1e-12, 1e6)
SPECIAL_INTEGERS = (0, -1, 1, 2, 1000, 2**31 - 1, -2**31)
STEPS = (0.0, -0.0, -1e-3, 1e-300, 5e-324, 1e-12, 1e-9, 1e-6, 1e-2, 0.1, 1.0, 10.0, 1e3, 1e6, 1e9, 1e300,
         math.inf, -math.inf, math.nan)
START_TIMES = (0.0, 0.0, 1e6, 1e9, -1.0, 123.456)
CATEGORIES = ("logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError", "logAll", "noSuchCategory")
SLOT_KINDS = {0: CO_SIMULATION, 1: MODEL_EXCHANGE, 2: CO_SIMULATION}


class Generator:
    """Blocks of calls on `target` (with `other` another FMU), until `calls` FMI calls are made."""

    def __init__(self, rng: random.Random, executor: Executor, target: str, other: str,
                 longest_step: float = math.inf):
        """longest_step: leave out finite steps longer than this (to look past a known hang)."""
        self.rng, self.ex, self.other = rng, executor, other
        self.steps = tuple(h for h in STEPS if not abs(h) > longest_step or not math.isfinite(h))
        self.fmu: FmuInfo = executor.fmus[target]
        self._variables: dict[tuple[tuple[str, ...], str | None], tuple[Variable, ...]] = {}  # asked often
        self.keys = 0
        self.blocks: list[tuple[Callable[[int], None], float]] = [
            (self.start, 3.0), (self.run, 6.0), (self.extreme, 2.0), (self.parameter_extreme, 2.0),
            (self.round_trip, 1.5),
            (self.foreign_state, 1.0), (self.corrupted_state, 1.0), (self.isolation, 1.0), (self.getters, 1.5),
            (self.random_call, 3.0), (self.recover, 1.0), (self.logging, 0.3),
        ]

    # ---- choices ----------------------------------------------------------------------------------

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def value(self, v: Variable, sane: bool) -> float | int:
        """A value for v: inside its range and near its start (sane), else anything an importer
        might pass by mistake."""
        rng = self.rng
        start = v.start if v.start is not None and math.isfinite(v.start) else 0.0
        if v.type == "Integer":
            if sane:
                low, high = max(v.min, start - 2), min(v.max, start + 2)
                return int(rng.randint(int(math.ceil(low)), int(math.floor(high)))) if low <= high else int(start)
            return rng.choice(SPECIAL_INTEGERS + tuple(int(b) + d for b in (v.min, v.max) if math.isfinite(b)
                                                        for d in (-1, 0, 1)))
        if sane:
            if math.isfinite(v.min) and math.isfinite(v.max):
                return rng.choice((v.min, v.max, start, rng.uniform(v.min, v.max), rng.uniform(v.min, v.max)))
            return start * (1.0 + 0.3 * rng.gauss(0.0, 1.0)) if start else 0.1 * rng.gauss(0.0, 1.0)
        edges = tuple(x for b in (v.min, v.max) if math.isfinite(b)
                      for x in (b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf)))
        magnitude = rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(-12.0, 12.0)
        return rng.choice(SPECIAL_REALS + edges + (magnitude, start))

    def step(self) -> float:
        return 1e-3 if self.chance(0.75) else self.rng.choice(self.steps)

    def variables(self, *causalities: str, kind: str | None = None) -> tuple[Variable, ...]:
        key = (causalities, kind)
        if key not in self._variables:
            self._variables[key] = tuple(v for v in self.fmu.of(*causalities) if kind is None or v.type == kind)
        return self._variables[key]

    def instance(self, slot: int) -> Instance | None:
        return self.ex.instances.get(slot)

    def do(self, op: dict[str, Any]) -> int:
        status = self.ex.run(op)
        return 3 if status is None else status

    def key(self) -> str:
        self.keys += 1
        return f"K{self.keys}"

    # ---- the sequence -----------------------------------------------------------------------------

    def generate(self, calls: int) -> None:
        """Every FMI function once on a fresh instance (in whatever order it comes), then blocks."""
        for name in self.rng.sample(FMI2_FUNCTIONS, len(FMI2_FUNCTIONS)):
            self.random_call(self.rng.choice((0, 1)), name)
        blocks, weights = zip(*self.blocks)
        while self.ex.calls < calls:
            slot = self.rng.choice((0, 0, 0, 1, 1, 2))
            self.ex.block += 1
            self.rng.choices(blocks, weights)[0](slot)
        self.ex.free_all()

    def ensure(self, slot: int, fmu: str | None = None, kind: int | None = None) -> Instance | None:
        if slot not in self.ex.instances:
            name = fmu or self.fmu.name
            kind = SLOT_KINDS.get(slot, CO_SIMULATION) if kind is None else kind
            if self.chance(0.1):
                bad = self.rng.choice(({"guid": "bad"}, {"guid": "null"}, {"name": ""}, {"resources": "bad"},
                                       {"resources": "null"}, {"kind": 7}))
                self.do({"f": "fmi2Instantiate", "i": slot, "fmu": name, "kind": kind, "name": f"i{slot}",
                         "guid": "ok", "resources": "ok", "logging": 0, **bad})
            if slot not in self.ex.instances:
                self.do({"f": "fmi2Instantiate", "i": slot, "fmu": name, "kind": kind, "name": f"i{slot}",
                         "guid": "ok", "resources": "ok", "logging": int(self.chance(0.3))})
        return self.instance(slot)

    def start(self, slot: int) -> None:
        """Set-up, initialization with a few parameters and inputs set, Event then Continuous-Time Mode."""
        instance = self.ensure(slot)
        if instance is None:
            return
        if instance.phase != "instantiated":
            self.do({"f": "fmi2Reset", "i": slot})
        rng = self.rng
        start = rng.choice(START_TIMES)
        tolerance = None if self.chance(0.7) else rng.choice((1e-6, 1e-4, 0.0, -1.0, 2.0, math.nan))
        stop = None if self.chance(0.7) else rng.choice((start + 10.0, start + 1e-3, start - 1.0, math.inf))
        self.do({"f": "fmi2SetupExperiment", "i": slot, "start": start, "tolerance": tolerance, "stop": stop})
        self.do({"f": "fmi2EnterInitializationMode", "i": slot})
        sane, settable = self.chance(0.8), self.variables("parameter", "input")
        for _ in range(rng.randint(0, 3) if settable else 0):
            self.set_one(slot, rng.choice(settable), sane)
        if self.chance(0.3):
            self.do({"f": "fingerprint", "i": slot, "key": None})
        self.do({"f": "fmi2ExitInitializationMode", "i": slot})
        if instance.kind == MODEL_EXCHANGE:
            self.do({"f": "fmi2NewDiscreteStates", "i": slot})
            self.do({"f": "fmi2EnterContinuousTimeMode", "i": slot})
        self.do({"f": "fmi2GetReal", "i": slot, "vrs": "all"})

    def set_one(self, slot: int, v: Variable, sane: bool) -> int:
        f = "fmi2SetReal" if v.type == "Real" else "fmi2SetInteger"
        return self.do({"f": f, "i": slot, "vrs": [v.vr], "values": [self.value(v, sane)]})

    def run(self, slot: int) -> None:
        """Steps with inputs changing in their ranges; ME: an explicit Euler integrator's calls."""
        instance = self.instance(slot)
        if instance is None or instance.phase not in ("step", "continuous", "event"):
            self.start(slot)
            instance = self.instance(slot)
            if instance is None:
                return
        inputs = self.variables("input")
        for _ in range(self.rng.randint(1, 40)):
            if inputs and self.chance(0.3):
                self.set_one(slot, self.rng.choice(inputs), True)
            if instance.kind == CO_SIMULATION:
                status = self.do({"f": "fmi2DoStep", "i": slot, "dt": 0.0, "h": self.step()})
            else:
                status = self.me_step(slot, instance)
            if status > 1:
                return
            if self.chance(0.3):
                self.do({"f": "fmi2GetReal", "i": slot, "vrs": "all"})
        self.do({"f": "fmi2GetReal", "i": slot, "vrs": "all"})

    def me_step(self, slot: int, instance: Instance) -> int:
        h = self.step()
        if instance.phase == "event":
            self.do({"f": "fmi2NewDiscreteStates", "i": slot})
            self.do({"f": "fmi2EnterContinuousTimeMode", "i": slot})
        self.do({"f": "fmi2GetContinuousStates", "i": slot})
        if self.do({"f": "fmi2GetDerivatives", "i": slot}) > 1:
            return 2
        event = instance.next_event <= instance.time + h
        dt = instance.next_event - instance.time if event and math.isfinite(h) else h
        status = self.do({"f": "fmi2SetTime", "i": slot, "dt": dt})
        status = max(status, self.do({"f": "fmi2SetContinuousStates", "i": slot, "x": "euler", "h": dt}))
        status = max(status, self.do({"f": "fmi2CompletedIntegratorStep", "i": slot, "no_prior": 1}))
        if event and status <= 1:
            self.do({"f": "fmi2EnterEventMode", "i": slot})
            self.do({"f": "fmi2NewDiscreteStates", "i": slot})
            status = self.do({"f": "fmi2EnterContinuousTimeMode", "i": slot})
        return status

    def extreme(self, slot: int) -> None:
        """One variable of any kind set to a value an importer should not pass, then a step."""
        instance = self.ensure(slot)
        if instance is None:
            return
        if instance.kind == MODEL_EXCHANGE and self.fmu.state_vrs and self.chance(0.4):
            self.do({"f": "fmi2SetContinuousStates", "i": slot, "x": "replace", "k": self.rng.randrange(64),
                     "v": self.rng.choice(SPECIAL_REALS)})
            self.do({"f": "fmi2GetDerivatives", "i": slot})
        else:
            self.set_one(slot, self.rng.choice(self.fmu.variables), False)
        self.do({"f": "fmi2GetReal", "i": slot, "vrs": "all"})
        self.run(slot)

    def parameter_extreme(self, slot: int) -> None:
        """One parameter (fixed ones too) set to a value an importer should not pass, in
        Initialization Mode, then steps: accepted values must give finite outputs in bounded time."""
        parameters = self.variables("parameter")
        instance = self.ensure(slot)
        if instance is None or not parameters:
            return
        self.do({"f": "fmi2Reset", "i": slot})
        self.do({"f": "fmi2SetupExperiment", "i": slot, "start": self.rng.choice(START_TIMES), "tolerance": None,
                 "stop": None})
        self.do({"f": "fmi2EnterInitializationMode", "i": slot})
        self.set_one(slot, self.rng.choice(parameters), False)
        self.do({"f": "fmi2ExitInitializationMode", "i": slot})
        if instance.kind == MODEL_EXCHANGE:
            self.do({"f": "fmi2NewDiscreteStates", "i": slot})
            self.do({"f": "fmi2EnterContinuousTimeMode", "i": slot})
        self.run(slot)

    def round_trip(self, slot: int) -> None:
        """A state taken, the instance moved on, the state set back: every value as it was; the
        state serialized, deserialized (in this instance or another of its kind) and set."""
        instance = self.ensure(slot)
        if instance is None:
            return
        s, b = self.rng.randrange(4), self.rng.randrange(4)
        if self.do({"f": "fmi2GetFMUstate", "i": slot, "s": s}) > 1:
            return
        self.do({"f": "fingerprint", "i": slot, "key": None})
        if self.chance(0.7):
            self.run(slot)
        self.do({"f": "fmi2SetFMUstate", "i": slot, "s": s})
        self.do({"f": "fingerprint", "i": slot, "key": None})
        self.do({"f": "fmi2SerializeFMUstate", "i": slot, "s": s, "b": b})
        target = self.rng.choice((slot, 2 if instance.kind == CO_SIMULATION else slot))
        if self.ensure(target) is None:
            return
        s2 = 4 + self.rng.randrange(2)
        self.do({"f": "fmi2DeSerializeFMUstate", "i": target, "b": b, "s": s2})
        self.do({"f": "fmi2SetFMUstate", "i": target, "s": s2})
        self.do({"f": "fingerprint", "i": target, "key": None})
        self.do({"f": "fmi2SerializeFMUstate", "i": target, "s": s2, "b": 4 + b})
        if self.chance(0.5):
            self.do({"f": "fmi2FreeFMUstate", "i": target, "s": s2})
        self.run(target)

    def foreign_state(self, slot: int) -> None:
        """States of the other interface, of another FMU, the bytes passed as a state: refused."""
        other = self.ensure(3, self.other, self.rng.choice((CO_SIMULATION, MODEL_EXCHANGE)))
        instance = self.ensure(slot)
        if other is None or instance is None:
            return
        source, sink = (3, slot) if self.chance(0.5) else (slot, 3)
        if self.chance(0.3):
            source = 1 if slot != 1 else 0
            self.ensure(source)
        self.do({"f": "fmi2GetFMUstate", "i": source, "s": 6})
        self.do({"f": "fmi2SetFMUstate", "i": sink, "s": 6})
        self.do({"f": "fmi2SerializeFMUstate", "i": source, "s": 6, "b": 6, "short": self.chance(0.2)})
        self.do({"f": "fmi2DeSerializeFMUstate", "i": sink, "b": 6, "s": 7})
        if self.chance(0.3):
            self.do({"f": "fmi2SetFMUstate", "i": sink, "raw": 6})
        self.do({"f": "fmi2FreeFMUstate", "i": sink, "s": 6})
        self.do({"f": "fmi2GetReal", "i": sink, "vrs": "all"})

    def corrupted_state(self, slot: int) -> None:
        """A serialized state spoilt, deserialized and set: refused, or accepted and still sound."""
        instance = self.ensure(slot)
        if instance is None:
            return
        if self.do({"f": "fmi2GetFMUstate", "i": slot, "s": 0}) > 1:
            return
        self.do({"f": "fmi2SerializeFMUstate", "i": slot, "s": 0, "b": 0})
        rng = self.rng
        how = {"kind": rng.choice(("flip", "flip", "truncate", "extend", "zero")),
               "offset": rng.randrange(1 << 16) if self.chance(0.5) else rng.randrange(64), "mask": 1 << rng.randrange(8)}
        self.do({"f": "fmi2DeSerializeFMUstate", "i": slot, "b": 0, "s": 1, "corrupt": how})
        self.do({"f": "fmi2SetFMUstate", "i": slot, "s": 1})
        self.do({"f": "fmi2GetReal", "i": slot, "vrs": "all"})
        self.run(slot)

    def isolation(self, slot: int) -> None:
        """Another instance's values unchanged while this one is driven."""
        others = [s for s in self.ex.instances if s != slot]
        if not others:
            self.ensure(2 if slot != 2 else 0)
            others = [s for s in self.ex.instances if s != slot]
        if not others:
            return
        watched, key = self.rng.choice(others), self.key()
        self.do({"f": "fingerprint", "i": watched, "key": key})
        self.rng.choice((self.run, self.extreme, self.random_call, self.start))(slot)
        self.do({"f": "fingerprint", "i": watched, "key": key})

    def getters(self, slot: int) -> None:
        instance = self.ensure(slot)
        if instance is None:
            return
        rng, fmu = self.rng, self.fmu
        reals = self.variables(kind="Real")
        self.do({"f": "fmi2GetReal", "i": slot, "vrs": [v.vr for v in rng.sample(reals, min(len(reals), 5))]})
        self.do({"f": "fmi2GetInteger", "i": slot, "vrs": "all"})
        if fmu.state_vrs or self.variables("output"):
            self.directional(slot)
        outputs = self.variables("output", kind="Real")
        if outputs and instance.kind == CO_SIMULATION:
            chosen = rng.sample(outputs, min(len(outputs), 3))
            self.do({"f": "fmi2GetRealOutputDerivatives", "i": slot, "vrs": [v.vr for v in chosen],
                     "orders": [1 if self.chance(0.9) else rng.choice((0, 2, -1)) for _ in chosen]})
        if instance.kind == MODEL_EXCHANGE:
            self.do({"f": "fmi2GetNominalsOfContinuousStates", "i": slot})
            self.do({"f": "fmi2GetEventIndicators", "i": slot, "n": 0})
        else:
            self.do({"f": "fmi2GetRealStatus", "i": slot, "kind": 2})

    def directional(self, slot: int) -> None:
        rng, fmu = self.rng, self.fmu
        unknowns = list(fmu.derivative_vrs) + [v.vr for v in self.variables("output", kind="Real")]
        knowns = list(fmu.state_vrs) + [v.vr for v in self.variables("input", kind="Real")]
        if self.chance(0.1):
            knowns.append(rng.choice(self.fmu.variables).vr)
        if not unknowns or not knowns:
            return
        chosen_unknowns = rng.sample(unknowns, min(len(unknowns), rng.randint(1, 6)))
        chosen_knowns = rng.sample(knowns, min(len(knowns), rng.randint(1, 3)))
        seed = [rng.gauss(0.0, 1.0) if self.chance(0.9) else rng.choice(SPECIAL_REALS) for _ in chosen_knowns]
        self.do({"f": "fmi2GetDirectionalDerivative", "i": slot, "unknowns": chosen_unknowns, "knowns": chosen_knowns,
                 "seed": seed})

    def recover(self, slot: int) -> None:
        instance = self.instance(slot)
        if instance is None:
            return
        choice = self.rng.random()
        if choice < 0.6:
            self.do({"f": "fmi2Reset", "i": slot})
        elif choice < 0.8 and self.ex.states:
            self.do({"f": "fmi2SetFMUstate", "i": slot, "s": self.rng.choice(sorted(self.ex.states))})
        elif choice < 0.9:
            self.do({"f": "fmi2Terminate", "i": slot})
            self.do({"f": "fmi2FreeInstance", "i": slot})
        else:
            self.do({"f": "fmi2FreeInstance", "i": slot})

    def logging(self, slot: int) -> None:
        if self.ensure(slot) is None:
            return
        chosen = self.rng.sample(CATEGORIES, self.rng.randint(0, 3))
        self.do({"f": "fmi2SetDebugLogging", "i": slot, "on": int(self.chance(0.5)), "categories": chosen})

    def random_call(self, slot: int, name: str | None = None) -> None:
        """Any FMI function (or the one named) with random arguments, whatever the instance's phase."""
        rng = self.rng
        name = name or rng.choice(FMI2_FUNCTIONS + ("fingerprint",))
        if name == "fmi2Instantiate":
            if slot in self.ex.instances:
                self.do({"f": "fmi2FreeInstance", "i": slot})
            self.ensure(slot, kind=rng.choice((CO_SIMULATION, MODEL_EXCHANGE)))
            return
        if name in ("fmi2GetTypesPlatform", "fmi2GetVersion"):
            self.do({"f": name, "fmu": self.fmu.name})
            return
        instance = self.ensure(slot)
        if instance is None:
            return
        variable = rng.choice(self.fmu.variables)
        arguments: dict[str, Any] = {
            "fmi2SetDebugLogging": {"on": 1, "categories": rng.sample(CATEGORIES, rng.randint(0, 2))},
            "fmi2SetupExperiment": {"start": rng.choice(START_TIMES + (math.nan, math.inf)),
                                    "tolerance": rng.choice((None, 1e-4, -1.0)), "stop": rng.choice((None, 1.0, -1.0))},
            "fmi2GetReal": {"vrs": rng.choice(("all", [variable.vr], [10**6]))},
            "fmi2GetInteger": {"vrs": rng.choice(("all", [variable.vr]))},
            "fmi2GetBoolean": {"vrs": [variable.vr]},
            "fmi2GetString": {"vrs": [variable.vr]},
            "fmi2SetReal": {"vrs": [variable.vr], "values": [self.value(variable, self.chance(0.5))]},
            "fmi2SetInteger": {"vrs": [variable.vr], "values": [rng.choice(SPECIAL_INTEGERS)]},
            "fmi2SetBoolean": {"vrs": [variable.vr], "values": [1]},
            "fmi2SetString": {"vrs": [variable.vr], "values": ["x"]},
            "fmi2GetFMUstate": {"s": rng.randrange(8)},
            "fmi2SetFMUstate": {"s": rng.randrange(8)},
            "fmi2FreeFMUstate": {"s": rng.randrange(8)},
            "fmi2SerializedFMUstateSize": {"s": rng.randrange(8)},
            "fmi2SerializeFMUstate": {"s": rng.randrange(8), "b": rng.randrange(8), "short": self.chance(0.2)},
            "fmi2DeSerializeFMUstate": {"b": rng.randrange(8), "s": rng.randrange(8)},
            "fmi2SetRealInputDerivatives": {"vrs": [variable.vr], "orders": [rng.choice((1, 1, 2, 0))],
                                            "values": [rng.choice(SPECIAL_REALS + (1.0,))]},
            "fmi2GetRealOutputDerivatives": {"vrs": [variable.vr], "orders": [rng.choice((1, 1, 2, 0))]},
            "fmi2CompletedIntegratorStep": {"no_prior": rng.choice((0, 1))},
            "fmi2SetTime": {"dt": rng.choice(self.steps)},
            "fmi2SetContinuousStates": {"x": "replace", "k": rng.randrange(64), "v": rng.choice(SPECIAL_REALS),
                                        "n": rng.choice((0, 0, 1, -1))},
            "fmi2GetContinuousStates": {"n": rng.choice((0, 0, 1, -1))},
            "fmi2GetDerivatives": {"n": rng.choice((0, 0, 1, -1))},
            "fmi2GetNominalsOfContinuousStates": {"n": rng.choice((0, 1))},
            "fmi2GetEventIndicators": {"n": rng.choice((0, 1))},
            "fmi2DoStep": {"dt": rng.choice((0.0, 0.0, 1e-3, -1e-3, 1.0)), "h": self.step(),
                           "no_prior": rng.choice((0, 1))},
            "fmi2GetStatus": {"kind": rng.randrange(5)},
            "fmi2GetRealStatus": {"kind": rng.randrange(5)},
            "fmi2GetIntegerStatus": {"kind": rng.randrange(5)},
            "fmi2GetBooleanStatus": {"kind": rng.randrange(5)},
            "fmi2GetStringStatus": {"kind": rng.randrange(5)},
            "fingerprint": {"key": None},
        }.get(name, {})
        if name == "fmi2GetDirectionalDerivative":
            self.directional(slot)
            return
        self.do({"f": name, "i": slot, **arguments})
