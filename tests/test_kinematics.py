"""Kinematic maps of the C library (through cosim.kinematics), checked against themselves, against
the independent CasADi twin (cosim.twin) and against the paper's points.

Vectors: q = (theta1, theta2, theta3, a3, theta4); actuators = (swing angle, boom, arm, tele,
bucket cylinder lengths); pose = (x, y, z, pitch). Units m and rad.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.machine import load_machine
from cosim.twin import Twin

SEED = 20240611
N_SAMPLES = 2000
MIN_KEPT = 1000
MIN_PLANAR_RADIUS = 0.05  # m
ANGLES = [0, 1, 2, 4]  # angle components of q (a3, index 3, is a length)
CYLINDERS = {"boom": 1, "arm": 2, "tele": 3, "bucket": 4}


def wrapped(angle):
    """Angle difference brought into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def pose_array(pose: kin.Pose) -> np.ndarray:
    return np.stack([np.asarray(c, dtype=float) for c in pose], axis=-1)


def mid_stroke() -> np.ndarray:
    lo, hi = kin.default().actuator_limits()
    return 0.5 * (lo + hi)


@pytest.fixture(scope="module")
def twin() -> Twin:
    return Twin.from_machine(load_machine())


@pytest.fixture(scope="module")
def samples() -> dict[str, np.ndarray]:
    """Random poses inside all actuator and joint limits with the tip in front of the swing axis."""
    k = kin.default()
    rng = np.random.default_rng(SEED)
    lo, hi = k.actuator_limits()
    act = rng.uniform(lo, hi, size=(N_SAMPLES, 5))
    jlo, jhi = k.joint_limits()
    kept_act, kept_q, outside_joint_limits = [], [], []
    for i, a in enumerate(act):
        try:
            q = k.cylinders_to_joints(a)
        except kin.KinematicsError as error:
            # Only a joint out of its limits is a reason to drop a sample; any other failure of the
            # map inside the strokes is a bug and must surface.
            if not error.quantity.startswith(("theta", "a3")):
                raise
            outside_joint_limits.append(f"sample {i}, lengths {a.tolist()}: {error}")
            continue
        if not np.all((q >= jlo - 1e-9) & (q <= jhi + 1e-9)):
            outside_joint_limits.append(f"sample {i}, lengths {a.tolist()}: q = {q.tolist()}")
            continue
        x, y, _, _ = k.forward(q)
        # The inverse kinematics takes theta1 = atan2(y, x), so it recovers theta1 only when the tip
        # is in front of the swing axis in the attachment plane (planar radius r > 0); r < 0 would
        # give theta1 + pi and a mirrored arm. Keep a margin of 5 cm.
        r = x * math.cos(q[0]) + y * math.sin(q[0])
        if r > MIN_PLANAR_RADIUS:
            kept_act.append(a)
            kept_q.append(q)
    assert len(kept_q) >= MIN_KEPT, f"only {len(kept_q)} of {N_SAMPLES} samples inside all limits"
    q = np.array(kept_q)
    return {"act": np.array(kept_act), "q": q, "pose": pose_array(k.forward(q)),
            "outside_joint_limits": outside_joint_limits}


# ---- round trips ------------------------------------------------------------------------------


def test_random_samples_inside_all_limits(samples):
    """Samples drawn inside the strokes map to joints inside the joint limits, tip ahead of the axis."""
    k = kin.default()
    dropped = samples["outside_joint_limits"]
    assert not dropped, f"{len(dropped)} of {N_SAMPLES} lengths inside the strokes give joints outside " \
        "their limits:\n" + "\n".join(dropped)
    lo, hi = k.joint_limits()
    q = samples["q"]
    assert len(q) >= MIN_KEPT
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    alo, ahi = k.actuator_limits()
    assert np.all(samples["act"] >= alo) and np.all(samples["act"] <= ahi)
    pose = samples["pose"]
    r = pose[:, 0] * np.cos(q[:, 0]) + pose[:, 1] * np.sin(q[:, 0])
    assert np.all(r > MIN_PLANAR_RADIUS)


def test_forward_of_inverse_is_identity(samples):
    """FK(IK(p)) = p: the closed-form inverse puts the tip back at the pose (1e-9 m, 1e-9 rad)."""
    pose, q = samples["pose"], samples["q"]
    q_ik = kin.inverse(pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3], q[:, 3])
    back = pose_array(kin.forward(q_ik))
    np.testing.assert_allclose(back[:, :3], pose[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(wrapped(back[:, 3] - pose[:, 3]), 0.0, rtol=0, atol=1e-9)


def test_inverse_of_forward_is_identity(samples):
    """IK(FK(q)) = q on the folded-arm branch (angles modulo 2 pi, 1e-9 rad; a3 to 1e-9 m)."""
    pose, q = samples["pose"], samples["q"]
    q_ik = kin.inverse(pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3], q[:, 3])
    assert q_ik.shape == q.shape
    np.testing.assert_allclose(wrapped(q_ik[:, ANGLES] - q[:, ANGLES]), 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q_ik[:, 3], q[:, 3], rtol=0, atol=1e-9)


@pytest.mark.parametrize("cylinder", list(CYLINDERS))
def test_lengths_joints_lengths_over_full_stroke(cylinder):
    """lengths -> joints -> lengths is the identity (1e-9 m) over the whole stroke, both ends included."""
    k = kin.default()
    lo, hi = k.actuator_limits()
    c = CYLINDERS[cylinder]
    grid = np.tile(mid_stroke(), (201, 1))
    grid[:, c] = np.linspace(lo[c], hi[c], 201)
    assert grid[0, c] == lo[c] and grid[-1, c] == hi[c]
    # The swing angle spans its whole range as well.
    grid[:, 0] = np.linspace(lo[0], hi[0], 201)
    q = k.cylinders_to_joints(grid)
    back = k.joints_to_cylinders(q)
    np.testing.assert_allclose(back, grid, rtol=0, atol=1e-9)


def test_all_strokes_together_round_trip():
    """Every cylinder over its full stroke at once (shifted grids) maps to joints and back to 1e-9 m."""
    k = kin.default()
    lo, hi = k.actuator_limits()
    n = 201
    grid = np.empty((n, 5))
    for c in range(5):
        # Shift each column so the stroke ends of different cylinders meet different others.
        grid[:, c] = np.roll(np.linspace(lo[c], hi[c], n), 37 * c)
    q = k.cylinders_to_joints(grid)
    np.testing.assert_allclose(k.joints_to_cylinders(q), grid, rtol=0, atol=1e-9)


def test_bucket_map_monotonic_with_end_values():
    """theta4 falls strictly as the bucket cylinder extends, from about +43.9 deg to -133.3 deg."""
    k = kin.default()
    lo, hi = k.actuator_limits()
    grid = np.tile(mid_stroke(), (2001, 1))
    grid[:, 4] = np.linspace(lo[4], hi[4], 2001)
    theta4 = k.cylinders_to_joints(grid)[:, 4]
    assert np.all(np.diff(theta4) < 0.0), "theta4 is not strictly decreasing in the bucket length"
    assert math.degrees(theta4[0]) == pytest.approx(43.9, abs=0.1)
    assert math.degrees(theta4[-1]) == pytest.approx(-133.3, abs=0.1)


# ---- derivatives and the CasADi twin ----------------------------------------------------------


def test_cylinder_derivatives_match_twin_jacobian(samples, twin):
    """Analytic d act_i/d q_i equal the diagonal of the twin's actuator Jacobian, which is diagonal."""
    q = samples["q"]
    analytic = kin.default().cylinder_derivatives(q)
    jac = twin.actuators_jacobian_np(q)
    assert jac.shape == (len(q), 5, 5)
    np.testing.assert_allclose(analytic, np.diagonal(jac, axis1=1, axis2=2), rtol=0, atol=1e-8)
    off = jac * (1.0 - np.eye(5))
    np.testing.assert_allclose(off, 0.0, rtol=0, atol=1e-12)


def test_forward_jacobian_matches_twin(samples, twin):
    """The C forward Jacobian d(x, y, z, pitch)/dq equals the twin's symbolic one to 1e-8."""
    q = samples["q"]
    jac = kin.default().forward_jacobian(q)
    assert jac.shape == (len(q), 4, 5)
    np.testing.assert_allclose(jac, twin.forward_jacobian_np(q), rtol=0, atol=1e-8)


def test_forward_matches_twin(samples, twin):
    """C and twin forward kinematics agree: tip position to 1e-9 m and pitch to 1e-9 rad."""
    q = samples["q"]
    assert len(q) >= 1000
    pose_c = samples["pose"]
    pose_t = twin.forward_np(q)
    np.testing.assert_allclose(pose_c[:, :3], pose_t[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pose_c[:, 3], pose_t[:, 3], rtol=0, atol=1e-9)


def test_actuator_lengths_match_twin(samples, twin):
    """C and twin map joints to the same actuator vector (lengths to 1e-9 m, swing to 1e-9 rad)."""
    q = samples["q"]
    act_c = kin.joints_to_cylinders(q)
    act_t = twin.actuators_np(q)
    np.testing.assert_allclose(act_c, act_t, rtol=0, atol=1e-9)
    # And both give back the sampled lengths.
    np.testing.assert_allclose(act_c, samples["act"], rtol=0, atol=1e-9)


# ---- the paper's points -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "point",
    [(7.5, 0.0, -1.0), (5.5, 0.0, -1.0), (6.5, 0.0, 1.0)],
    ids=["leveling P0", "leveling Pend", "dig start"],
)
def test_paper_point_reachable_within_limits(point):
    """Some bucket pitch and arm length reach the paper's point with every joint and cylinder in range."""
    k = kin.default()
    jlo, jhi = k.joint_limits()
    feasible = []
    for pitch in np.linspace(-np.pi, np.pi, 121):
        for a3 in np.linspace(jlo[3], jhi[3], 13):
            try:
                q = k.inverse(*point, pitch, a3)
                act = k.joints_to_cylinders(q)
            except kin.KinematicsError:
                continue
            feasible.append((pitch, a3, q, act))
    assert feasible, f"no pitch/a3 combination reaches {point} inside the limits"
    for pitch, a3, q, act in feasible:
        x, y, z, phi = k.forward(q)
        np.testing.assert_allclose([x, y, z], point, rtol=0, atol=1e-9)
        assert abs(wrapped(phi - pitch)) <= 1e-9
        assert q[3] == pytest.approx(a3, abs=1e-12)
        alo, ahi = k.actuator_limits()
        assert np.all(act >= alo - 1e-9) and np.all(act <= ahi + 1e-9)


# ---- errors -----------------------------------------------------------------------------------


def test_point_out_of_reach_raises():
    """A tip 20 m away cannot be reached: ValueError naming the reach."""
    a3 = kin.default().joint_limits()[1][3]
    with pytest.raises(ValueError, match="reach") as info:
        kin.inverse(20.0, 0.0, 0.0, 0.0, a3)
    assert isinstance(info.value, kin.KinematicsError)


def test_cylinder_length_outside_stroke_raises():
    """A boom cylinder 1 cm longer than its stroke allows is refused, naming the quantity and value."""
    lo, hi = kin.default().actuator_limits()
    act = mid_stroke()
    act[1] = hi[1] + 0.01
    with pytest.raises(ValueError) as info:
        kin.cylinders_to_joints(act)
    message = str(info.value)
    assert "boom cylinder length" in message
    assert f"{act[1]:.6g}" in message
    assert "(pose" not in message  # one pose: no batch index


def test_joint_outside_limit_raises():
    """theta2 = 70 deg is past the boom's 60 deg limit: joints_to_cylinders refuses it, naming theta2."""
    q = kin.cylinders_to_joints(mid_stroke())
    q[1] = math.radians(70.0)
    with pytest.raises(ValueError, match="theta2") as info:
        kin.joints_to_cylinders(q)
    assert "70" in str(info.value)


def test_batch_error_names_pose_index():
    """In a batch the error names the index of the failing pose."""
    q = np.tile(kin.cylinders_to_joints(mid_stroke()), (6, 1))
    q[3, 1] = math.radians(70.0)
    with pytest.raises(ValueError, match=r"theta2") as info:
        kin.joints_to_cylinders(q)
    assert "(pose 3)" in str(info.value)
    act = np.tile(mid_stroke(), (6, 1))
    act[4, 1] = kin.default().actuator_limits()[1][1] + 0.01
    with pytest.raises(ValueError, match=r"boom cylinder length") as info:
        kin.cylinders_to_joints(act)
    assert "(pose 4)" in str(info.value)


@pytest.mark.parametrize(
    "function",
    [kin.forward, kin.joints_to_cylinders, kin.cylinders_to_joints,
     kin.default().forward_jacobian, kin.default().cylinder_derivatives],
    ids=["forward", "joints_to_cylinders", "cylinders_to_joints", "forward_jacobian", "cylinder_derivatives"],
)
def test_wrong_shape_raises(function):
    """A vector of 4 components instead of 5 is refused with a ValueError, alone or in a batch."""
    with pytest.raises(ValueError):
        function(np.zeros(4))
    with pytest.raises(ValueError):
        function(np.zeros((3, 4)))


# ---- arrays -----------------------------------------------------------------------------------


def test_batch_equals_per_pose(samples):
    """Every map gives the same result for an (N, 5) batch as pose by pose."""
    k = kin.default()
    q, act, pose = samples["q"][:50], samples["act"][:50], samples["pose"][:50]
    fk = pose_array(k.forward(q))
    jac = k.forward_jacobian(q)
    j2c = k.joints_to_cylinders(q)
    c2j = k.cylinders_to_joints(act)
    der = k.cylinder_derivatives(q)
    ik = k.inverse(pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3], q[:, 3])
    assert fk.shape == (50, 4) and jac.shape == (50, 4, 5)
    assert j2c.shape == c2j.shape == der.shape == ik.shape == (50, 5)
    for i in range(len(q)):
        single = k.forward(q[i])
        assert all(isinstance(v, float) for v in single)
        np.testing.assert_array_equal(fk[i], np.array(single))
        np.testing.assert_array_equal(jac[i], k.forward_jacobian(q[i]))
        np.testing.assert_array_equal(j2c[i], k.joints_to_cylinders(q[i]))
        np.testing.assert_array_equal(c2j[i], k.cylinders_to_joints(act[i]))
        np.testing.assert_array_equal(der[i], k.cylinder_derivatives(q[i]))
        np.testing.assert_array_equal(ik[i], k.inverse(*pose[i], q[i, 3]))


def test_two_dimensional_batch_keeps_shape(samples):
    """A (2, 3, 5) batch comes back as (2, 3, 5) (and (2, 3) poses), equal to the flat batch."""
    k = kin.default()
    q, act, pose = samples["q"][:6], samples["act"][:6], samples["pose"][:6]
    q2, act2, pose2 = q.reshape(2, 3, 5), act.reshape(2, 3, 5), pose.reshape(2, 3, 4)
    j2c = k.joints_to_cylinders(q2)
    c2j = k.cylinders_to_joints(act2)
    der = k.cylinder_derivatives(q2)
    jac = k.forward_jacobian(q2)
    fk = k.forward(q2)
    ik = k.inverse(pose2[..., 0], pose2[..., 1], pose2[..., 2], pose2[..., 3], q2[..., 3])
    assert j2c.shape == c2j.shape == der.shape == ik.shape == (2, 3, 5)
    assert jac.shape == (2, 3, 4, 5)
    assert all(np.shape(c) == (2, 3) for c in fk)
    np.testing.assert_array_equal(j2c.reshape(6, 5), k.joints_to_cylinders(q))
    np.testing.assert_array_equal(c2j.reshape(6, 5), k.cylinders_to_joints(act))
    np.testing.assert_array_equal(der.reshape(6, 5), k.cylinder_derivatives(q))
    np.testing.assert_array_equal(jac.reshape(6, 4, 5), k.forward_jacobian(q))
    np.testing.assert_array_equal(pose_array(fk).reshape(6, 4), pose_array(k.forward(q)))
    np.testing.assert_array_equal(ik.reshape(6, 5), k.inverse(*pose.T, q[:, 3]))
