"""Controller FMU: the sampled nonlinear PID of machine.toml [controller], checked against an
independent recomputation of the discrete-time law documented in fmus/controller/controller.c,
and its behaviours one by one (hold between samples, dead-band compensation, feedforward,
derivative on the measurement, anti-windup, clamp), in Co-Simulation and Model Exchange.

Tolerances: the recomputation performs the same IEEE operations, so commands agree to 1e-12.
"""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from fmpy.fmi1 import FMICallException

from fmu_helpers import ROOT, Instance, fails, fmu_path, model_description

CHANNELS = ("swing", "boom", "arm", "tele", "bucket")
CYLINDERS = CHANNELS[1:]
GAIN_NAMES = ("ap", "bp", "cp", "ai", "ci", "ad", "kff", "tf", "kff_negative_ratio", "kpl", "tpl",
              "kff_acceleration", "kff_jerk")
MACHINE = tomllib.loads((ROOT / "scenarios" / "machine.toml").read_text(encoding="utf-8"))
SAMPLE_TIME = MACHINE["controller"]["sample_time"]
OVERLAP = MACHINE["hydraulics"]["spool_overlap"]
RAMP = MACHINE["controller"]["spool_overlap_ramp"]
END_BAND = MACHINE["controller"]["stroke_end_band"]
MACRO_STEP = 1e-3
TOL = 1e-12
TANK = MACHINE["hydraulics"]["tank_pressure_bar"] * 1e5


def area_ratio(channel: str) -> float:
    """alpha = rod-side / cap-side area (1 for the swing motor)."""
    if channel == "swing":
        return 1.0
    c = MACHINE["cylinders"][channel]
    return 1.0 - (c["rod"] / c["bore"]) ** 2


def measured(channel: str) -> str:
    return "swing.angle" if channel == "swing" else f"{channel}.length"


def mid_stroke(cylinder: str) -> float:
    c = MACHINE["cylinders"][cylinder]
    return c["Lmin"] + 0.5 * c["stroke"]


def stroke_ends(channel: str) -> tuple[float, float]:
    """(Lmin, Lmax) of a cylinder; the swing has none."""
    if channel == "swing":
        return -math.inf, math.inf
    c = MACHINE["cylinders"][channel]
    return c["Lmin"], c["Lmin"] + c["stroke"]


# ---- the law, recomputed from its documentation in controller.c ------------------------------

def sech(x: float) -> float:
    return 0.0 if abs(x) > 700.0 else 1.0 / math.cosh(x)


def compensated(v: float, overlap: float, ramp: float) -> float:
    if abs(v) < ramp:
        return v * overlap / ramp
    return 0.0 if v == 0.0 else math.copysign(overlap + (1.0 - overlap) * (abs(v) - ramp), v)


class Law:
    """The law one sample at a time: sample(r_k, rdot_k, y_k) -> u_k."""

    def __init__(self, gains: dict[str, float], sample_time: float = SAMPLE_TIME, overlap: float = OVERLAP,
                 ramp: float = RAMP, alpha: float = 1.0, ends: tuple[float, float] = (-math.inf, math.inf),
                 band: float = END_BAND):
        self.g, self.ts, self.overlap, self.ramp, self.alpha = gains, sample_time, overlap, ramp, alpha
        self.ends, self.band = ends, band
        self.integral, self.rate, self.previous = 0.0, 0.0, None
        self.highpass, self.previous_load = 0.0, None

    def sample(self, r: float, rdot: float, y: float, rddot: float = 0.0, rdddot: float = 0.0,
               pa: float = TANK, pb: float = TANK) -> float:
        g, ts = self.g, self.ts
        load = pa - self.alpha * pb
        if self.previous is None:
            self.previous, self.previous_load = y, load                                  # y_{-1} = y_0, pL_{-1} = pL_0
        lag = g["tf"] / (g["tf"] + ts)
        low, high = self.ends
        r_c, y_c = min(high, max(low, r)), min(high, max(low, y))
        e = r_c - y_c                                                                     # (1)
        self.rate = lag * self.rate + (1.0 - lag) * (y - self.previous) / ts              # (2)
        planned = rdot + g["kff_acceleration"] * rddot + g["kff_jerk"] * rdddot
        self.highpass = g["tpl"] / (g["tpl"] + ts) * (self.highpass + load - self.previous_load)
        v = ((g["ap"] + g["bp"] * (1.0 - sech(g["cp"] * e))) * e
             + g["ai"] * sech(g["ci"] * e) * self.integral - g["ad"] * self.rate
             + g["kff"] * (g["kff_negative_ratio"] if planned < 0.0 else 1.0) * planned
             - g["kpl"] * self.highpass)                                                  # (3)
        room = (2.0 * high - y_c - r_c) if v > 0.0 else (y_c + r_c - 2.0 * low)
        limit = 1.0 if room >= self.band and room > 0.0 else (room / self.band if room > 0.0 else 0.0)
        u = min(1.0, max(-1.0, compensated(limit * v, self.overlap, self.ramp)))         # (4)
        if not ((v > 1.0 and e > 0.0) or (v < -1.0 and e < 0.0) or (limit < 1.0 and v * e > 0.0)):
            self.integral += ts * e                                                       # (5)
        self.previous, self.previous_load = y, load
        return u


def law(gains: dict[str, float], r, rdot, y, rddot=None, rdddot=None, pa=None, pb=None, **settings) -> np.ndarray:
    """u_k for inputs r[k], rdot[k], y[k] (and the optional ones) at samples k = 0, 1, ..."""
    stepper = Law(gains, **settings)
    n = len(r)
    extra = [np.zeros(n) if rddot is None else rddot, np.zeros(n) if rdddot is None else rdddot,
             np.full(n, TANK) if pa is None else pa, np.full(n, TANK) if pb is None else pb]
    return np.array([stepper.sample(*values) for values in zip(r, rdot, y, *extra)])


def signal_law(gains: dict[str, float], channel: str, s: dict[str, np.ndarray]) -> np.ndarray:
    """The law over the signals of signals()."""
    return law(gains, s[f"{channel}.reference"], s[f"{channel}.reference_rate"], s[measured(channel)],
               s[f"{channel}.reference_acceleration"], s[f"{channel}.reference_jerk"],
               s[f"{channel}.pA"], s[f"{channel}.pB"], alpha=area_ratio(channel), ends=stroke_ends(channel))


def machine_gains(channel: str) -> dict[str, float]:
    seed = MACHINE["controller"]["swing" if channel == "swing" else "cylinder"]
    return {**{k: seed[k] for k in ("ap", "bp", "cp", "ai", "ad")}, "ci": seed["cp"], "kff": 0.0,
            "tf": MACHINE["controller"]["derivative_filter_time"], "kff_negative_ratio": 1.0, "kpl": 0.0,
            "tpl": MACHINE["controller"]["pressure_feedback_time"], "kff_acceleration": 0.0, "kff_jerk": 0.0}


def gains_of(inst: Instance, channel: str) -> dict[str, float]:
    return dict(zip(GAIN_NAMES, inst.get(*(f"{channel}.{k}" for k in GAIN_NAMES))))


# ---- drivers -------------------------------------------------------------------------------------

def signals(channel: str, t: np.ndarray) -> dict[str, np.ndarray]:
    """Smooth reference and a lagging, noisy-looking measurement around mid-stroke (or 0 rad)."""
    base, scale = (0.0, 2.0) if channel == "swing" else (mid_stroke(channel), 1.0)  # swing gains are lower
    return {
        f"{channel}.reference": base + scale * (0.05 * np.sin(3.0 * t) + 0.05 * (t > 0.1)),
        f"{channel}.reference_rate": scale * 0.15 * np.cos(3.0 * t),
        f"{channel}.reference_acceleration": scale * -0.45 * np.sin(3.0 * t),
        f"{channel}.reference_jerk": scale * -1.35 * np.cos(3.0 * t),
        measured(channel): base + scale * (0.045 * np.sin(3.0 * t - 0.4) + 0.002 * np.sin(157.0 * t)),
        f"{channel}.pA": 120e5 + 40e5 * np.sin(11.0 * t),
        f"{channel}.pB": 30e5 + 20e5 * np.cos(7.0 * t) + 50e5 * (t > 0.3),
    }


def inputs_at(channel: str, t: float) -> dict[str, float]:
    return {k: float(v) for k, v in signals(channel, np.array(t)).items()}


def run_cs(inst: Instance, channel: str, n_steps: int, h: float = MACRO_STEP) -> np.ndarray:
    """Master-style loop: inputs at t, doStep(t, h); returns the command after each step."""
    inst.start(**inputs_at(channel, 0.0))
    out = []
    vr_in = inst.vr(*signals(channel, np.zeros(1)))
    vr_out = inst.vr(f"{channel}.command")
    for n in range(n_steps):
        t = n * h
        inst.fmu.setReal(vr_in, list(inputs_at(channel, t).values()))
        inst.fmu.doStep(t, h)
        out.append(inst.fmu.getReal(vr_out)[0])
    return np.array(out)


def expected_cs(gains, channel: str, n_steps: int, h: float = MACRO_STEP) -> np.ndarray:
    """A sample on a communication point takes the inputs set there, at the start of the step
    from t_k; the command read after that step is u_k (controller.c header)."""
    per_sample = int(round(SAMPLE_TIME / h))
    samples = (n_steps - 1) // per_sample + 1
    u = signal_law(gains, channel, signals(channel, SAMPLE_TIME * np.arange(samples)))
    return np.array([u[n // per_sample] for n in range(n_steps)])


# ---- tests ---------------------------------------------------------------------------------------

def test_interface_matches_the_contract():
    md = model_description("Controller")
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == "Controller"
    v = {x.name: x for x in md.modelVariables}
    for a in CHANNELS:
        unit = "rad" if a == "swing" else "m"
        for name, u in ((f"{a}.reference", unit), (f"{a}.reference_rate", f"{unit}/s"),
                        (f"{a}.reference_acceleration", f"{unit}/s2"), (f"{a}.reference_jerk", f"{unit}/s3"),
                        (measured(a), unit), (f"{a}.pA", "Pa"), (f"{a}.pB", "Pa")):
            assert v[name].causality == "input" and v[name].unit == u, name
        command = v[f"{a}.command"]
        assert (command.causality, command.variability, command.unit) == ("output", "discrete", "1")
        assert (float(command.min), float(command.max)) == (-1.0, 1.0)
        for k in GAIN_NAMES:
            p = v[f"{a}.{k}"]
            assert p.causality == "parameter" and p.variability == "tunable" and p.unit, p.name


def test_start_values_come_from_the_machine_file():
    v = {x.name: x for x in model_description("Controller").modelVariables}
    assert float(v["sample_time"].start) == SAMPLE_TIME
    assert float(v["spool_overlap"].start) == OVERLAP
    for a in CHANNELS:
        for k, value in machine_gains(a).items():
            assert float(v[f"{a}.{k}"].start) == value, f"{a}.{k}"
    for c in CYLINDERS:
        assert float(v[f"{c}.length"].start) == pytest.approx(mid_stroke(c), abs=1e-15)
        assert float(v[f"{c}.reference"].start) == float(v[f"{c}.length"].start)


def test_xml_and_the_binary_variable_table_agree():
    """The binary's compiled table against the shipped XML: value references, start values, and
    causality/variability as the binary enforces them."""
    md = model_description("Controller")
    variables = md.modelVariables
    assert sorted(v.valueReference for v in variables) == list(range(len(variables)))
    inst = Instance()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    with_start = [v for v in variables if v.start is not None]
    assert len(with_start) == len(variables) - len(CHANNELS)  # all but the commands
    assert inst.fmu.getReal([v.valueReference for v in with_start]) == [float(v.start) for v in with_start]
    assert fails(inst.fmu.getReal, [len(variables)]) == 3, "one past the last value reference is no variable"
    inst.free()
    for kind, may_set in (("CS", lambda v: v.causality == "input" or v.variability == "tunable"),
                          ("ME", lambda v: v.causality == "input" and v.variability == "continuous")):
        inst = Instance(kind=kind)  # CS: between steps; ME: in Continuous-Time Mode
        inst.start()
        for v in variables:
            try:
                inst.fmu.setReal([v.valueReference], [float(v.start) if v.start is not None else 0.0])
                accepted = True
            except FMICallException:
                accepted = False
                inst.fmu.reset()
                inst.start()
            assert accepted == may_set(v), (kind, v.name, v.causality, v.variability)
        inst.free()


@pytest.mark.parametrize("channel", CHANNELS)
def test_cs_commands_equal_the_documented_law(channel):
    inst = Instance()
    inst.set_named({f"{channel}.kff": 1.5, f"{channel}.kff_negative_ratio": 0.6, f"{channel}.kff_acceleration": 0.05,
                    f"{channel}.kff_jerk": 0.01, f"{channel}.kpl": 2e-9, f"{channel}.tpl": 0.2})
    n = 600
    u = run_cs(inst, channel, n)
    expected = expected_cs(gains_of(inst, channel), channel, n)
    np.testing.assert_allclose(u, expected, rtol=0, atol=TOL)
    assert np.any(np.abs(u) == 1.0) and np.count_nonzero(np.abs(u) < 1.0) > n // 3, \
        "the signals exercise both the saturated and the linear range"
    inst.free()


def test_me_commands_equal_the_documented_law():
    channel = "arm"
    inst = Instance(kind="ME")
    inst.set_named({f"{channel}.kff": 1.2, f"{channel}.kff_acceleration": 0.1, f"{channel}.kpl": 5e-9})
    inst.start(**inputs_at(channel, 0.0))
    assert inst.event_info[4] and inst.event_info[5] == pytest.approx(SAMPLE_TIME, abs=1e-15)
    vr_in = inst.vr(*inputs_at(channel, 0.0))
    vr_out = inst.vr(f"{channel}.command")
    times, u = [0.0], [inst.fmu.getReal(vr_out)[0]]
    next_event = inst.event_info[5]
    for _ in range(200):
        t = next_event
        inst.fmu.setTime(t)
        inst.fmu.setReal(vr_in, list(inputs_at(channel, t).values()))
        inst.fmu.enterEventMode()
        info = inst.fmu.newDiscreteStates()
        inst.fmu.enterContinuousTimeMode()
        assert info[0] == 0 and info[3] == 0 and info[4]  # settled, no states, next event known
        next_event = info[5]
        assert next_event == pytest.approx(t + SAMPLE_TIME, abs=1e-12)
        times.append(t)
        u.append(inst.fmu.getReal(vr_out)[0])
    expected = signal_law(gains_of(inst, channel), channel, signals(channel, np.array(times)))
    np.testing.assert_allclose(u, expected, rtol=0, atol=TOL)
    inst.free()


def test_command_is_held_between_samples():
    inst = Instance()
    u = run_cs(inst, "boom", 400)
    inst.free()
    changes = np.flatnonzero(np.diff(u)) + 1  # step index after which the command differs
    assert len(changes) > 50
    per_sample = int(round(SAMPLE_TIME / MACRO_STEP))
    assert np.all(changes % per_sample == 0), "the command may change only in the step from a sample instant"


def one_sample(inst: Instance, channel: str, **inputs: float) -> float:
    """Sample 0 (taken at initialization) for the given inputs."""
    inst.start(**{f"{channel}.{k}" if "." not in k else k: v for k, v in inputs.items()})
    return inst.get(f"{channel}.command")[0]


def proportional_only(inst: Instance, channel: str, ap: float = 1.0) -> None:
    values = {f"{channel}.{k}": 0.0 for k in GAIN_NAMES}
    values[f"{channel}.ap"] = ap
    inst.set_named(values)


@pytest.mark.parametrize("overlap, ramp", [(OVERLAP, RAMP), (OVERLAP, 0.0), (0.0, 0.0), (0.3, 0.05)])
@pytest.mark.parametrize("error", [0.3, -0.3, 0.04, 1e-4, -1e-6, 1e-15, 0.0, 0.95, 2.0, -5.0])
def test_dead_band_compensation_and_clamp(overlap, ramp, error):
    inst = Instance()
    proportional_only(inst, "swing")
    inst.set(spool_overlap=overlap, spool_overlap_ramp=ramp)
    base = 10.0  # references up to 5 rad away: the swing has no stroke ends, (1) is r - y
    u = one_sample(inst, "swing", reference=base + error, angle=base)
    e = (base + error) - base  # the error in floating point, as the FMU sees it; v = ap*e = e
    if abs(e) >= ramp:
        expected = 0.0 if e == 0.0 else math.copysign(min(1.0, overlap + (1.0 - overlap) * (abs(e) - ramp)), e)
    else:  # linear through zero across the overlap, continuous at |v| = ramp
        expected = e / ramp * overlap
    assert u == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert -1.0 <= u <= 1.0
    inst.free()


def test_the_opening_is_continuous_with_a_slope_of_at_most_one():
    """(4): the spool's opening beyond its overlap, (|u| - s)/(1 - s), is max(0, |v| - b): no step
    at the ramp's end (an opening of |v| there made a held actuator's flow jump from 0 to b within
    1 % of b, a gain of about 100 that made the dig cycle chaotic)."""
    inst = Instance()
    proportional_only(inst, "swing")
    inst.set(spool_overlap=OVERLAP, spool_overlap_ramp=RAMP)
    base = 10.0
    errors = np.linspace(0.0, 3.0 * RAMP, 61)
    inst.start(**{"swing.reference": base, "swing.angle": base})
    vr = inst.vr("swing.reference", "swing.command")
    openings = []
    for k, error in enumerate(errors):  # one sample per step: proportional only, so u = w(e)
        inst.fmu.setReal(vr[:1], [base + error])
        inst.fmu.doStep(k * SAMPLE_TIME, SAMPLE_TIME)
        u = inst.fmu.getReal(vr[1:])[0]
        openings.append(max(0.0, (abs(u) - OVERLAP) / (1.0 - OVERLAP)))
    slopes = np.diff(openings) / np.diff(errors)
    assert slopes.max() <= 1.0 + 1e-6
    assert openings[-1] == pytest.approx(2.0 * RAMP, rel=1e-6)  # |v| - b at |v| = 3b
    assert max(o for o, e in zip(openings, errors) if e <= RAMP) < 1e-12  # closed up to the ramp's end
    inst.free()


def test_round_off_in_the_measurement_does_not_toggle_the_command():
    """At rest, a measurement that jitters by one ulp must not flip the command between -s and +s."""
    inst = Instance()
    base = mid_stroke("boom")
    inst.start(boom_reference=base, boom_length=base)
    vr = inst.vr("boom.length", "boom.command")
    worst = 0.0
    for n in range(200):
        inst.fmu.setReal(vr[:1], [base + (4.4e-16 if n % 7 in (1, 4) else 0.0)])
        inst.fmu.doStep(n * MACRO_STEP, MACRO_STEP)
        worst = max(worst, abs(inst.fmu.getReal(vr[1:])[0]))
    assert worst < 1e-9
    inst.free()


def test_velocity_feedforward_per_unit_rate():
    inst = Instance()
    proportional_only(inst, "swing", ap=0.0)
    inst.set(swing_kff=2.0)
    u = one_sample(inst, "swing", reference=0.3, angle=0.3, reference_rate=0.1)
    assert u == pytest.approx(compensated(0.2, OVERLAP, RAMP), abs=TOL)
    inst.free()
    inst = Instance()
    proportional_only(inst, "swing", ap=0.0)
    assert one_sample(inst, "swing", reference=0.3, angle=0.3, reference_rate=0.1) == 0.0, "kff = 0 disables it"
    inst.free()


def test_feedforward_for_negative_rates_takes_its_ratio():
    """For a negative reference rate the feedforward is kff * kff_negative_ratio * rate; positive
    rates keep kff."""
    for rate, expected in ((-0.1, -0.3 * 2.0 * 0.1), (0.1, 2.0 * 0.1)):
        inst = Instance()
        proportional_only(inst, "swing", ap=0.0)
        inst.set_named({"swing.kff": 2.0, "swing.kff_negative_ratio": 0.3})
        u = one_sample(inst, "swing", reference=0.3, angle=0.3, reference_rate=rate)
        assert u == pytest.approx(compensated(expected, OVERLAP, RAMP), abs=TOL)
        inst.free()


def test_acceleration_and_jerk_feedforward_scale_with_kff():
    """f = rdot + kff_acceleration*rddot + kff_jerk*rdddot, and kff_negative_ratio follows the sign
    of f, not of rdot alone."""
    cases = ((0.1, 0.5, 2.0, 0.1 + 0.2 * 0.5 + 0.03 * 2.0), (0.05, -1.0, 0.0, 0.05 - 0.2))
    for rate, acceleration, jerk, planned in cases:
        inst = Instance()
        proportional_only(inst, "arm", ap=0.0)
        inst.set_named({"arm.kff": 2.0, "arm.kff_negative_ratio": 0.4, "arm.kff_acceleration": 0.2, "arm.kff_jerk": 0.03})
        base = mid_stroke("arm")
        u = one_sample(inst, "arm", reference=base, length=base, reference_rate=rate,
                       reference_acceleration=acceleration, reference_jerk=jerk)
        v = 2.0 * (0.4 if planned < 0.0 else 1.0) * planned
        assert u == pytest.approx(compensated(v, OVERLAP, RAMP), abs=TOL)
        inst.free()


@pytest.mark.parametrize("channel", ["swing", "boom"])
def test_load_pressure_feedback_passes_changes_and_not_the_steady_pressure(channel):
    """Only the changes of pL = pA - alpha*pB pass the high-pass filter: the holding pressure at the
    start gives no command, a step of pL gives -kpl*c^k*step at the k-th sample after it
    (c = tpl/(tpl + Ts)), and a step of pB by dpA/alpha leaves the command at zero."""
    kpl, tpl, step = 1e-8, 0.05, 20e5
    c = tpl / (tpl + SAMPLE_TIME)
    alpha = area_ratio(channel)
    base = 0.0 if channel == "swing" else mid_stroke(channel)
    position = "swing.angle" if channel == "swing" else f"{channel}.length"
    for pressure_b_step, expected_scale in ((0.0, 1.0), (step / alpha, 0.0)):
        inst = Instance()
        proportional_only(inst, channel, ap=0.0)
        inst.set_named({f"{channel}.kpl": kpl, f"{channel}.tpl": tpl, "spool_overlap": 0.0, "spool_overlap_ramp": 0.0})
        inst.start(**{f"{channel}_reference": base, position.replace(".", "_"): base,
                      f"{channel}_pA": 150e5, f"{channel}_pB": 40e5})
        assert inst.get(f"{channel}.command")[0] == 0.0, "the steady holding pressure gives no command"
        vr = inst.vr(f"{channel}.pA", f"{channel}.pB", f"{channel}.command")
        inst.fmu.setReal(vr[:2], [150e5 + step, 40e5 + pressure_b_step])
        per_sample = int(round(SAMPLE_TIME / MACRO_STEP))
        commands = []
        for n in range(6 * per_sample + 1):
            inst.fmu.doStep(n * MACRO_STEP, MACRO_STEP)
            if n > 0 and n % per_sample == 0:  # the step from sample n / per_sample has taken it
                commands.append(inst.fmu.getReal(vr[2:])[0])
        expected = [-expected_scale * kpl * step * c ** k for k in range(1, 7)]
        np.testing.assert_allclose(commands, expected, rtol=1e-9, atol=1e-12)
        inst.free()


@pytest.mark.parametrize("channel", CYLINDERS)
def test_load_pressure_feedback_takes_alpha_from_the_set_bore_and_rod(channel):
    """With bore 0.15 m and rod 0.1 m set (not the machine's), a step dpB alone gives the first
    sample after it -kpl*c*(-alpha*dpB), alpha = (bore^2 - rod^2)/bore^2, to 1e-12."""
    kpl, tpl, step, bore, rod = 1e-8, 0.05, 20e5, 0.15, 0.1
    alpha = (bore ** 2 - rod ** 2) / bore ** 2
    assert abs(alpha - area_ratio(channel)) > 0.02, "the set dimensions must change alpha"
    c = tpl / (tpl + SAMPLE_TIME)
    inst = Instance()
    proportional_only(inst, channel, ap=0.0)
    inst.set_named({f"{channel}.kpl": kpl, f"{channel}.tpl": tpl, "spool_overlap": 0.0, "spool_overlap_ramp": 0.0,
                    f"{channel}.bore": bore, f"{channel}.rod": rod})
    inst.start(**{f"{channel}_reference": mid_stroke(channel), f"{channel}_length": mid_stroke(channel),
                  f"{channel}_pA": 150e5, f"{channel}_pB": 40e5})
    inst.set_named({f"{channel}.pB": 40e5 + step})
    per_sample = int(round(SAMPLE_TIME / MACRO_STEP))
    for n in range(per_sample + 1):  # the step from the sample instant takes the sample
        inst.fmu.doStep(n * MACRO_STEP, MACRO_STEP)
    assert inst.get(f"{channel}.command")[0] == pytest.approx(-kpl * c * (-alpha * step), rel=1e-12)
    inst.free()


@pytest.mark.parametrize("rod", [0.12, 0.2])
def test_a_rod_not_thinner_than_the_bore_is_refused_naming_both(rod):
    inst = Instance(logging_on=True)
    inst.set_named({"arm.bore": 0.12, "arm.rod": rod})
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    assert fails(inst.fmu.exitInitializationMode) == 3
    assert "arm.rod" in inst.errors() and "arm.bore" in inst.errors()
    inst.free()


@pytest.mark.parametrize("tf", [0.0, 0.02])
def test_derivative_acts_on_the_filtered_measurement_only(tf):
    inst = Instance()
    values = {f"bucket.{k}": 0.0 for k in GAIN_NAMES}
    values.update({"bucket.ad": 1.0, "bucket.tf": tf})
    inst.set_named(values)
    base, slope, ramp_start = mid_stroke("bucket"), 0.02, 0.1

    def inputs(t):  # a reference step at 0.05 s (no kick expected), a measured ramp from 0.1 s
        return [base + 0.1 * (t >= 0.05), base + slope * max(0.0, t - ramp_start)]

    inst.start(bucket_reference=base, bucket_length=base)
    vr = inst.vr("bucket.reference", "bucket.length", "bucket.command")
    times = np.arange(800) * MACRO_STEP
    out = []
    for t in times:
        inst.fmu.setReal(vr[:2], inputs(t))
        inst.fmu.doStep(t, MACRO_STEP)
        out.append(inst.fmu.getReal(vr[2:])[0])
    out = np.array(out)
    # the sample at 0.1 s takes the inputs at 0.1 s, where the ramp starts from zero
    assert np.all(out[times < ramp_start + SAMPLE_TIME - 1e-9] == 0.0), "no derivative kick"
    assert out[int(round((ramp_start + SAMPLE_TIME) / MACRO_STEP))] != 0.0
    # On the ramp d_k -> slope (filtered with a = tf/(tf + Ts)): u -> -(s + (1 - s) * slope).
    assert out[-1] == pytest.approx(compensated(-slope, OVERLAP, RAMP), abs=1e-9)
    r, y = np.array([inputs(k * SAMPLE_TIME) for k in range(160)]).T
    expected = law(gains_of(inst, "bucket"), r, np.zeros_like(r), y)
    per_sample = int(round(SAMPLE_TIME / MACRO_STEP))
    np.testing.assert_allclose(out[::per_sample], expected, rtol=0, atol=TOL)
    inst.free()


def test_anti_windup_stops_integration_while_saturated():
    inst = Instance()
    base = mid_stroke("boom")
    inst.start(boom_reference=base + 0.5, boom_length=base)
    vr = inst.vr("boom.reference", "boom.length", "boom.command")
    t = 0.0
    for _ in range(1000):  # 1 s far from the target: saturated all along
        inst.fmu.doStep(t, MACRO_STEP)
        t += MACRO_STEP
        assert inst.fmu.getReal(vr[2:])[0] == 1.0
    inst.fmu.setReal(vr[:2], [base - 0.01, base])  # the error reverses
    inst.fmu.doStep(t, SAMPLE_TIME)  # sample 200, at t = 1 s, from the reversed error
    u = inst.fmu.getReal(vr[2:])[0]
    g = gains_of(inst, "boom")
    no_windup = law(g, [base + 0.5] * 200 + [base - 0.01], [0.0] * 201, [base] * 201)[-1]
    assert u == pytest.approx(no_windup, abs=TOL)
    assert u < 0.0, "with the integral frozen the command follows the reversed error at once"
    # Integrating the 1 s of saturation (I = 0.5 m s) would have kept it at +1:
    ki = g["ai"] * sech(g["ci"] * 0.01)
    assert (g["ap"] + g["bp"] * (1 - sech(g["cp"] * 0.01))) * -0.01 + ki * 0.5 > 0.5
    inst.free()


@pytest.mark.parametrize("end", ["retracted", "extended"])
def test_a_cylinder_at_its_stroke_end_is_not_pushed_into_the_stop(end):
    """The telescope's reference goes to a stroke end and the cylinder follows it into the stop's
    compliance (0.3 mm, as in the dig cycle): the commands equal the recomputed law (1), (4), (5);
    in the stop the valve closes (command 0, not the overlap edge) and the integral, which a
    lagging approach wound up, does not grow while the push is held back."""
    low, high = stroke_ends("tele")
    sign, stop = (-1.0, low) if end == "retracted" else (1.0, high)
    n = 400
    t = SAMPLE_TIME * np.arange(n)
    r = stop - sign * 0.02 * np.clip(1.0 - t / 0.5, 0.0, None)            # reaches the stop at 0.5 s
    y = stop - sign * (0.02 * np.clip(1.0 - t / 0.7, 0.0, None) - 3e-4 * (t > 0.8))  # at 0.7 s, 0.3 mm in
    inst = Instance()
    inst.start(tele_reference=r[0], tele_length=y[0])
    vr = inst.vr("tele.reference", "tele.length", "tele.command")
    out = []
    for k in range(n):
        inst.fmu.setReal(vr[:2], [r[k], y[k]])
        inst.fmu.doStep(t[k], SAMPLE_TIME)
        out.append(inst.fmu.getReal(vr[2:])[0])
    gains = gains_of(inst, "tele")
    inst.free()
    np.testing.assert_allclose(out, law(gains, r, np.zeros(n), y, ends=(low, high)), rtol=0, atol=TOL)
    assert sign * out[100] > OVERLAP, "the lagging approach pushes towards the stop"
    # the entry into the compliance leaves a decaying derivative term only (a pull, inside the overlap)
    assert np.all(np.abs(np.asarray(out)[t > 0.9]) < 1e-3), "in the stop the valve closes"
    stepper = Law(gains, ends=(low, high))
    integral = [(stepper.sample(r_k, 0.0, y_k), stepper.integral)[1] for r_k, y_k in zip(r, y)]
    assert sign * integral[100] > 0.0, "the approach wound the integral up"
    assert np.all(np.asarray(integral)[t > 0.8] == integral[int(0.8 / SAMPLE_TIME)]), "held in the stop"


def test_closed_loop_step_response_with_an_ideal_valve():
    """Boom on an ideal flow-controlled cylinder (speed = rated speed x opening, no opening inside
    the spool overlap), master-style loop at 1 ms: the run equals the recomputed law in the same
    loop, and the step response saturates, approaches monotonically and settles."""
    c = MACHINE["cylinders"]["boom"]
    cap_area = c["count"] * math.pi / 4 * c["bore"] ** 2
    rated_speed = MACHINE["hydraulics"]["sections"]["boom"]["rated_flow_Lmin"] / 60000.0 / cap_area
    base, step = mid_stroke("boom"), 0.1
    per_sample = int(round(SAMPLE_TIME / MACRO_STEP))

    def closed_loop(initial_command, controller_step):
        """controller_step(n, y_n) -> the command after the step [t_n, t_n+1]."""
        y, u, trace = base, initial_command, []
        for n in range(4000):
            applied = u
            u = controller_step(n, y)
            y += MACRO_STEP * rated_speed * math.copysign(max(0.0, abs(applied) - OVERLAP) / (1.0 - OVERLAP),
                                                          applied)
            trace.append((applied, y))
        return np.array(trace)

    inst = Instance()
    inst.start(boom_reference=base + step, boom_length=base)
    vr = inst.vr("boom.length", "boom.command")

    def fmu_step(n, y):
        inst.fmu.setReal(vr[:1], [y])
        inst.fmu.doStep(n * MACRO_STEP, MACRO_STEP)
        return inst.fmu.getReal(vr[1:])[0]

    stepper = Law(gains_of(inst, "boom"))
    held = [stepper.sample(base + step, 0.0, base)]

    def recomputed_step(n, y):
        if n > 0 and n % per_sample == 0:  # the sample at the start of the step, from y at t_n
            held[0] = stepper.sample(base + step, 0.0, y)
        return held[0]

    actual = closed_loop(inst.get("boom.command")[0], fmu_step)
    expected = closed_loop(held[0], recomputed_step)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-9)
    u, y = actual[:, 0], actual[:, 1]
    assert u[0] == 1.0, "a 0.1 m step saturates the valve"
    first_arrival = int(np.argmax(y >= base + step - 0.001))
    assert 0 < first_arrival * MACRO_STEP < 3.0
    assert np.all(np.diff(y[:first_arrival]) >= 0.0), "monotonic approach"
    assert abs(y[-1] - (base + step)) < 0.01
    inst.free()


@pytest.mark.parametrize("sample_time", [0.0, -0.005])
def test_invalid_parameters_are_refused_at_initialization_with_the_name_and_range(sample_time):
    cases = {"boom.ap": (-1.0, "[0, 1000]"), "spool_overlap": (1.0, "[0, 0.4"), "sample_time": (sample_time, "[0.0001, 0.1"),
             "swing.tf": (-0.01, "[0, 1]"), "spool_overlap_ramp": (-1e-3, "[0, 0.1")}
    for name, (value, allowed) in cases.items():
        inst = Instance()
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        inst.set_named({name: value})
        assert fails(inst.fmu.exitInitializationMode) == 3
        message = inst.errors()
        assert name in message and allowed in message, message
        inst.free()


def test_tunable_gain_changes_between_steps_and_bad_values_are_refused():
    inst = Instance()
    base = mid_stroke("arm")
    inst.start(arm_reference=base + 0.01, arm_length=base)
    inst.fmu.doStep(0.0, SAMPLE_TIME)
    before = inst.get("arm.command")[0]
    inst.set(arm_ap=30.0)
    inst.fmu.doStep(SAMPLE_TIME, SAMPLE_TIME)
    assert inst.get("arm.command")[0] > before
    assert fails(inst.fmu.setReal, inst.vr("arm.bp"), [-2.0]) == 3
    assert "arm.bp" in inst.errors()
    inst.free()
    inst = Instance()
    inst.start()
    assert fails(inst.fmu.setReal, inst.vr("sample_time"), [0.01]) == 3
    assert "fixed parameter" in inst.errors()
    inst.free()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(bad):
    inst = Instance()
    inst.start()
    assert fails(inst.fmu.setReal, inst.vr("boom.length"), [bad]) == 3
    assert "boom.length" in inst.errors()
    assert math.isfinite(inst.get("boom.length")[0]), "the refused value is not stored"
    inst.free()


def test_runs_in_simulate_fmu_with_an_input_array_cs_and_me():
    """As a user would run it alone: FMPy's simulate_fmu, an input signal, nothing of this project."""
    from fmpy import simulate_fmu

    t = np.array([0.0, 0.1, 0.1, 0.5])
    names = [f"{c}.{s}" for c in CHANNELS for s in ("reference", "reference_rate")] + [measured(c) for c in CHANNELS]
    start = {n: float(v.start) for n, v in ((x.name, x) for x in model_description("Controller").modelVariables)
             if n in names}
    rows = []
    for time, offset in zip(t, [0.0, 0.0, 0.05, 0.05]):
        rows.append(tuple([time] + [start[n] + (offset if n == "tele.reference" else 0.0) for n in names]))
    signal = np.array(rows, dtype=[("time", float)] + [(n, float) for n in names])
    results = {}
    for kind in ("CoSimulation", "ModelExchange"):
        r = simulate_fmu(str(fmu_path("Controller")), fmi_type=kind, start_time=0.0, stop_time=0.5,
                         step_size=MACRO_STEP, output_interval=SAMPLE_TIME, input=signal,
                         output=["tele.command", "boom.command"], record_events=False)
        results[kind] = r
        # FMPy's interpolation of constant inputs jitters by an ulp: the command stays ~0, no +-s toggling
        assert np.all(np.abs(r["boom.command"]) < 1e-9)
        u = r["tele.command"]
        assert np.all(np.abs(u[r["time"] < 0.1 - 1e-9]) < 1e-9) and u[-1] > 0.5
    cs, me = results["CoSimulation"], results["ModelExchange"]
    # Both take sample k from the inputs at t_k (controller.c), but FMPy records CS at t_k after the
    # step that ends there, before sample k (taken at the next step's start), and ME after the event
    # at t_k: the CS record runs one sample behind ME's.
    assert np.all(cs["time"] == me["time"])
    np.testing.assert_allclose(cs["tele.command"][1:], me["tele.command"][:-1], rtol=0, atol=1e-12)  # 1 output = 1 sample


def test_commands_do_not_depend_on_the_communication_step():
    """Any smooth input signal, set at every communication point: 1 ms and 5 ms steps give the same
    commands after the steps from each sample instant (sample k takes the inputs set at t_k), and
    they are the law evaluated on the signal at the sample instants."""
    channel = "boom"
    base = mid_stroke(channel)

    def signal(t: float) -> list[float]:  # reference and measurement: two unrelated sines
        return [base + 0.04 * math.sin(2.3 * t + 0.2), base + 0.03 * math.sin(5.1 * t - 0.7)]

    def run(h: float, samples: int) -> list[float]:
        inst = Instance()
        inst.start(**dict(zip(("boom_reference", "boom_length"), signal(0.0))))
        vr = inst.vr("boom.reference", "boom.length", "boom.command")
        per_sample = int(round(SAMPLE_TIME / h))
        commands = []
        for n in range(samples * per_sample):
            t = n * h
            inst.fmu.setReal(vr[:2], signal(t))
            inst.fmu.doStep(t, h)
            if n % per_sample == 0:
                commands.append(inst.fmu.getReal(vr[2:])[0])
        gains = gains_of(inst, channel)
        inst.free()
        return commands, gains

    fine, gains = run(MACRO_STEP, 300)
    coarse, _ = run(SAMPLE_TIME, 300)
    np.testing.assert_allclose(fine, coarse, rtol=0, atol=1e-15)
    r, y = np.array([signal(k * SAMPLE_TIME) for k in range(300)]).T
    np.testing.assert_allclose(fine, law(gains, r, np.zeros_like(r), y), rtol=0, atol=TOL)
    assert np.ptp(fine) > 0.1, "the commands move with the signal"
