"""The planning layer: time law, the leveling plan (straight line, at rest at both ends, inside the
strokes), rates consistent with positions, and the pitch optimisation."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.planning import column_units, not_a_knot_spline, plan_path, plan_scenario, sample_times, time_law
from cosim.project import ROOT
from cosim.scenario import KeyPoint, load_scenario
from cosim.schema import InputError

LEVELING = ROOT / "scenarios" / "leveling.toml"


@pytest.fixture(scope="module")
def leveling():
    scenario = load_scenario(LEVELING)
    return scenario, plan_scenario(scenario)


def test_time_law_is_smooth_and_complete():
    """s(0) = 0, s(1) = 1, ds/dtau = 0 at both ends, and ds/dtau is the derivative of s."""
    tau = np.linspace(0.0, 1.0, 20001)
    for ramp in (0.05, 0.25, 0.5):
        s, v = time_law(tau, ramp)
        assert s[0] == pytest.approx(0.0, abs=1e-15) and s[-1] == pytest.approx(1.0, abs=1e-12)
        assert v[0] == pytest.approx(0.0, abs=1e-15) and v[-1] == pytest.approx(0.0, abs=1e-12)
        assert np.all(np.diff(s) >= 0.0)
        numeric = np.gradient(s, tau)
        assert np.max(np.abs(numeric[1:-1] - v[1:-1])) < 1e-3
        # velocity continuous: no step anywhere larger than what the sampling allows
        assert np.max(np.abs(np.diff(v))) < 2e-3 / ramp


def test_time_law_cruise_is_equidistant():
    """Between the ramps the tip advances by equal steps (the paper's equidistant interpolation)."""
    tau = np.linspace(0.3, 0.7, 41)
    s, v = time_law(tau, 0.25)
    assert np.ptp(np.diff(s)) < 1e-12
    assert v == pytest.approx(np.full_like(v, 1.0 / 0.75), rel=1e-12)


def test_leveling_tip_on_the_straight_line(leveling):
    """The planned cylinder lengths put the tip (through joints and FK) on the line P0-Pend to 1e-6 m."""
    _, plan = leveling
    tip = kin.forward(kin.cylinders_to_joints(plan.actuators))
    p0, p1 = np.array([7.5, 0.0, -1.0]), np.array([5.5, 0.0, -1.0])
    xyz = np.column_stack(tip[:3])
    direction = (p1 - p0) / np.linalg.norm(p1 - p0)
    offset = xyz - p0
    off_line = offset - np.outer(offset @ direction, direction)
    assert np.max(np.linalg.norm(off_line, axis=1)) < 1e-6
    along = offset @ direction
    assert along[0] == pytest.approx(0.0, abs=1e-9) and along[-1] == pytest.approx(2.0, abs=1e-9)
    assert np.all(np.diff(along) >= -1e-12)


def test_leveling_starts_and_ends_at_rest(leveling):
    """Tip, joint and actuator rates are zero at t = 0 and t = 10 s, and small next to them."""
    _, plan = leveling
    assert plan.time[0] == 0.0 and plan.time[-1] == pytest.approx(10.0, abs=1e-12)
    for rates in (plan.tip_rate, plan.joint_rates, plan.actuator_rates):
        assert np.max(np.abs(rates[[0, -1]])) < 1e-12
        assert np.max(np.abs(rates[[1, -2]])) < 1e-3  # 10 ms into the ramp the speed is still tiny
    peak_tip_speed = np.max(np.linalg.norm(plan.tip_rate[:, :3], axis=1))
    assert peak_tip_speed == pytest.approx(2.0 / 10.0 / 0.75, rel=1e-9)  # cruise of the time law


def test_leveling_inside_all_strokes(leveling):
    """Every actuator stays inside its stroke, with a real margin thanks to the pitch optimisation."""
    _, plan = leveling
    lo, hi = kin.default().actuator_limits()
    assert np.all(plan.actuators >= lo) and np.all(plan.actuators <= hi)
    assert np.all(plan.stroke_margin[1:] > 0.2)


def test_rates_are_derivatives_of_positions(leveling):
    """Joint and actuator rates equal the numerical derivative of the planned positions."""
    _, plan = leveling
    for values, rates in ((plan.joints, plan.joint_rates), (plan.actuators, plan.actuator_rates),
                          (plan.tip, plan.tip_rate)):
        numeric = np.gradient(values, plan.time, axis=0)
        scale = np.max(np.abs(rates)) + 1e-12
        assert np.max(np.abs(numeric[2:-2] - rates[2:-2])) < 2e-3 * scale


def test_optimised_pitch_beats_every_constant_pitch(leveling):
    """The optimiser's worst stroke margin is at least that of the best constant pitch (scanned)."""
    scenario, plan = leveling
    kin_ = kin.default()
    lo, hi = kin_.actuator_limits()
    line = np.linspace(0.0, 1.0, 41)[:, None]
    tips = np.array([7.5, 0.0, -1.0]) + line * np.array([-2.0, 0.0, 0.0])
    best = -np.inf
    for pitch in np.radians(np.arange(-180.0, 180.0, 0.5)):
        _, act, ok = kin_.inverse_feasible(tips[:, 0], tips[:, 1], tips[:, 2], pitch, plan.joints[0, 3])
        if ok.all():
            fraction = (act[:, [1, 2, 4]] - lo[[1, 2, 4]]) / (hi[[1, 2, 4]] - lo[[1, 2, 4]])
            best = max(best, np.minimum(fraction, 1 - fraction).min())
    assert np.isfinite(best)
    assert plan.stroke_margin[[1, 2, 4]].min() >= best - 1e-3


def test_the_pitch_spline_is_scipys_not_a_knot_spline():
    """A cubic through the points is reproduced with its slope (not-a-knot: the first and last two
    pieces one cubic each), and random points give scipy's CubicSpline to round-off, values and
    slopes, on the optimisation's nodes and on uneven ones."""
    from scipy.interpolate import CubicSpline

    s = np.linspace(0.0, 1.0, 1001)
    nodes = np.linspace(0.0, 1.0, 16)
    value, slope = not_a_knot_spline(nodes, 2.0 - nodes + 3.0 * nodes ** 2 - 4.0 * nodes ** 3)(s)
    assert np.max(np.abs(value - (2.0 - s + 3.0 * s ** 2 - 4.0 * s ** 3))) < 1e-14
    assert np.max(np.abs(slope - (-1.0 + 6.0 * s - 12.0 * s ** 2))) < 1e-12
    rng = np.random.default_rng(5)
    for x in (nodes, np.concatenate([[0.0], np.sort(rng.uniform(0.05, 0.95, 5)), [1.0]])):
        y = rng.normal(size=len(x))
        value, slope = not_a_knot_spline(x, y)(s)
        expected = CubicSpline(x, y)
        assert np.max(np.abs(value - expected(s))) < 1e-12 and np.max(np.abs(slope - expected(s, 1))) < 1e-10
        assert not np.allclose(value, np.interp(s, x, y), atol=1e-3)  # a spline, not the polyline


def test_given_pitch_is_followed():
    """With pitch given per key point, the plan interpolates it and meets it at the key points."""
    scenario = load_scenario(LEVELING)
    points = tuple(replace(k, pitch=np.radians(p)) for k, p in zip(scenario.plan.keypoints, (-80.0, -110.0)))
    spec = replace(scenario.plan, pitch_mode="keypoints", keypoints=points)
    plan = plan_path(spec, "test", kin.default())
    assert np.degrees(plan.tip[[0, -1], 3]) == pytest.approx([-80.0, -110.0], abs=1e-9)
    assert np.all(np.diff(plan.tip[:, 3]) <= 1e-15)


def test_pinned_pitch_in_optimal_mode():
    """A pitch given at one key point in optimal mode is kept there; the other is optimised."""
    scenario = load_scenario(LEVELING)
    points = (replace(scenario.plan.keypoints[0], pitch=np.radians(-70.0)), scenario.plan.keypoints[1])
    plan = plan_path(replace(scenario.plan, keypoints=points), "test", kin.default())
    assert np.degrees(plan.tip[0, 3]) == pytest.approx(-70.0, abs=1e-6)


def test_multi_segment_plan_is_continuous():
    """Through an intermediate key point the references are continuous and at rest there."""
    scenario = load_scenario(LEVELING)
    points = (KeyPoint(0.0, np.array([7.5, 0.0, -1.0]), None), KeyPoint(4.0, np.array([6.5, 0.0, 0.5]), None),
              KeyPoint(8.0, np.array([5.5, 0.0, -1.0]), None))
    plan = plan_path(replace(scenario.plan, keypoints=points), "test", kin.default())
    middle = np.searchsorted(plan.time, 4.0)
    assert plan.time[middle] == pytest.approx(4.0, abs=1e-9)
    assert np.max(np.abs(plan.actuator_rates[middle])) < 1e-12
    steps = np.abs(np.diff(plan.actuators, axis=0))
    assert np.max(steps) < 0.01  # no jump anywhere, in m per 10 ms sample


def test_unreachable_keypoint_names_key_point():
    """A key point out of reach is an InputError naming the key point, before anything is planned."""
    scenario = load_scenario(LEVELING)
    points = (scenario.plan.keypoints[0], KeyPoint(10.0, np.array([12.0, 0.0, -1.0]), None))
    with pytest.raises(InputError, match=r"plan\.keypoints\[1\]\.tip_mm: no bucket pitch reaches this key point"):
        plan_path(replace(scenario.plan, keypoints=points), "scenario.toml", kin.default())


def test_stroke_violation_names_time_key_point_and_actuator():
    """A given pitch that drives a cylinder past its stroke is reported with time, key point and cylinder."""
    scenario = load_scenario(LEVELING)
    points = tuple(replace(k, pitch=np.radians(p)) for k, p in zip(scenario.plan.keypoints, (-80.0, 60.0)))
    spec = replace(scenario.plan, pitch_mode="keypoints", keypoints=points)
    with pytest.raises(InputError) as caught:
        plan_path(spec, "scenario.toml", kin.default())
    message = str(caught.value)
    assert "plan.keypoints[1]" in message and "at t = " in message and "from key point 0 to key point 1" in message
    assert "cylinder length" in message or "theta" in message


def test_tele_length_outside_stroke():
    """A telescopic length outside its stroke names plan.tele_length_mm and the stroke."""
    scenario = load_scenario(LEVELING)
    with pytest.raises(InputError, match=r"plan\.tele_length_mm: 3000 mm is outside .*\[1756\.9, 2677\.2\] mm"):
        plan_path(replace(scenario.plan, tele_length=3.0), "scenario.toml", kin.default())


def test_column_units():
    """Every plan column has its SI unit."""
    assert column_units("time") == "s"
    assert column_units("plan.tip.x") == "m"
    assert column_units("plan.tip.pitch") == "rad"
    assert column_units("plan.joint_rate.theta2") == "rad/s"
    assert column_units("plan.joint.a3") == "m"
    assert column_units("plan.swing.reference") == "rad"
    assert column_units("plan.boom.reference_rate") == "m/s"


def test_sample_times_end_exactly():
    """The samples are equidistant from the start and the last one is the end, also when the period
    does not divide the duration."""
    assert sample_times(0.0, 10.0, 0.01) == pytest.approx(np.arange(1001) * 0.01, abs=1e-12)
    assert sample_times(0.0, 10.0, 0.01)[-1] == 10.0
    uneven = sample_times(1.0, 2.0, 0.3)
    assert uneven == pytest.approx([1.0, 1.3, 1.6, 1.9, 2.0], abs=1e-12)


DIG_CYCLE = ROOT / "scenarios" / "dig_cycle.toml"


def test_dig_cycle_phases_move_what_the_paper_says():
    """Seven phases of 5 s: the telescope alone goes 1756.9 -> 2677.2 mm and then stays; the swing
    alone turns 0 -> 45 deg; the bucket alone goes to its minimum; the cycle returns to the dig start."""
    scenario = load_scenario(DIG_CYCLE)
    plan = plan_scenario(scenario)
    assert plan.keypoint_times == pytest.approx(np.arange(8) * 5.0)
    assert plan.phase_names == ("adjust telescopic arm", "position", "dig", "lift", "swing", "dump", "return")

    def during(k):
        return (plan.time >= plan.keypoint_times[k]) & (plan.time <= plan.keypoint_times[k + 1])

    moved = [np.ptp(plan.actuators[during(k)], axis=0) for k in range(7)]
    assert plan.actuators[0, 3] == pytest.approx(1.7569) and plan.actuators[-1, 3] == pytest.approx(2.6772)
    assert np.all(moved[0][[0, 1, 2, 4]] < 1e-12) and moved[0][3] == pytest.approx(0.9203)
    assert all(moved[k][3] < 1e-12 for k in range(1, 7))  # constant from 5 s on
    assert np.all(moved[4][1:] < 1e-12) and np.degrees(moved[4][0]) == pytest.approx(45.0)
    assert np.all(moved[5][:4] < 1e-12) and plan.actuators[during(5)][-1, 4] == pytest.approx(1.570)
    dig_start = np.array([6.5, 0.0, 1.0])
    assert plan.tip[np.searchsorted(plan.time, 10.0), :3] == pytest.approx(dig_start, abs=1e-9)
    assert plan.tip[-1, :3] == pytest.approx(dig_start, abs=1e-9)
    assert plan.phase_tracked == (True, True, False, True, True, True, True)
    lo, hi = kin.default().actuator_limits()
    assert np.all(plan.actuators >= lo - 1e-12) and np.all(plan.actuators <= hi + 1e-12)
    rates = np.gradient(plan.actuators, plan.time, axis=0)
    assert np.max(np.abs(rates[2:-2] - plan.actuator_rates[2:-2])) < 2e-3 * np.max(np.abs(plan.actuator_rates))


def test_unreachable_phase_target_names_the_phase(tmp_path):
    """A phase whose pose cannot be reached is an error naming plan.phases[i] and the phase."""
    text = DIG_CYCLE.read_text().replace("tip_mm = [5500.0, 0.0, 2500.0]", "tip_mm = [15500.0, 0.0, 2500.0]")
    assert "15500.0" in text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"plan\.phases\[3\]: phase 'lift': its target is not reachable: reach"):
        plan_scenario(load_scenario(path))


def test_line_with_a_via_point_stops_there_on_straight_lines():
    """The dig phase's tip runs straight to its via point, stops there with its pitch, and runs
    straight to its end; the time at the via point is the phase's duration shared by length."""
    scenario = load_scenario(DIG_CYCLE)
    plan = plan_scenario(scenario)
    index = plan.phase_names.index("dig")
    phase = scenario.plan.phases[index]
    (via_tip, via_pitch), = phase.via
    start_time, end_time = plan.keypoint_times[index], plan.keypoint_times[index + 1]
    start_tip = plan.tip[np.searchsorted(plan.time, start_time), :3]
    first, second = np.linalg.norm(via_tip - start_tip), np.linalg.norm(phase.tip - via_tip)
    via_time = start_time + phase.duration * first / (first + second)
    at_via = np.argmin(np.abs(plan.time - via_time))
    assert plan.time[at_via] == pytest.approx(via_time, abs=0.5 * scenario.plan.sample_time)
    assert plan.tip[at_via, :3] == pytest.approx(via_tip, abs=1e-3)
    exact = np.isclose(plan.time, via_time, atol=1e-9)
    if np.any(exact):
        assert plan.tip[exact][0, :3] == pytest.approx(via_tip, abs=1e-9)
        assert plan.tip[exact][0, 3] == pytest.approx(via_pitch, abs=1e-9)
    assert np.max(np.abs(plan.tip_rate[at_via, :3])) < 0.02 * np.max(np.abs(plan.tip_rate[:, :3]))
    for lo, hi, a, b in ((start_time, via_time, start_tip, via_tip), (via_time, end_time, via_tip, phase.tip)):
        inside = (plan.time >= lo) & (plan.time <= hi)
        direction = (b - a) / np.linalg.norm(b - a)
        offset = plan.tip[inside, :3] - a
        off_line = offset - np.outer(offset @ direction, direction)
        assert np.max(np.linalg.norm(off_line, axis=1)) < 1e-6


@pytest.mark.parametrize("change, message", [
    ('move = "actuators"\ntele_mm = 2677.2\nvia = [{ tip_mm = [6000.0, 0.0, 800.0], pitch_deg = -120.0 }]',
     r"plan\.phases\[0\]\.via: via points are for line moves"),
    ('move = "line"\ntip_mm = [5000.0, 0.0, 2000.0]\nvia = [{ tip_mm = [5000.0, 0.0, 2000.0], pitch_deg = -100.0 }]',
     r"plan\.phases\[0\]\.via: phase 'adjust telescopic arm': point 1 of its line lies on the point before it"),
])
def test_bad_via_points_are_named(tmp_path, change, message):
    """A via point on an actuators move, or on the point before it, is refused by name."""
    text = DIG_CYCLE.read_text().replace('move = "actuators"\ntele_mm = 2677.2', change, 1)
    assert change in text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        plan_scenario(load_scenario(path))


def test_a_stroke_violated_on_the_way_to_a_via_point_names_that_segment(tmp_path):
    text = DIG_CYCLE.read_text().replace("via = [{ tip_mm = [5700.0, 0.0, 500.0]", "via = [{ tip_mm = [15700.0, 0.0, 500.0]")
    assert "15700.0" in text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"plan\.phases\[2\]: phase 'dig': \S+ s into the phase, on the way from "
                                         r"its start to via point 1: theta3 \(arm angle\)"):
        plan_scenario(load_scenario(path))
