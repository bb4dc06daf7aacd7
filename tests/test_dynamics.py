"""The attachment's equations of motion (C, Kane's form) against an independent CasADi Lagrangian
of the same model, and against the physics they must obey: energy conservation, virtual work."""
from __future__ import annotations

import numpy as np
import pytest

from cosim import kinematics as kin
from cosim.dynamics import default as dynamics
from cosim.dynamics_twin import DynamicsTwin
from cosim.machine import load_machine

SEED = 4711


@pytest.fixture(scope="module")
def twin() -> DynamicsTwin:
    return DynamicsTwin.from_machine(load_machine())


def random_states(count: int, seed: int = SEED):
    """Poses from cylinder lengths inside the strokes, swing anywhere, joint speeds up to 0.5 rad/s
    (0.3 m/s telescopic), payload up to the bucket's capacity."""
    rng = np.random.default_rng(seed)
    lo, hi = kin.default().actuator_limits()
    q = kin.cylinders_to_joints(rng.uniform(lo, hi, size=(count, 5)))
    qd = rng.uniform(-0.5, 0.5, size=(count, 5))
    qd[:, 3] *= 0.6
    payload = rng.uniform(0.0, 1800.0, size=count)
    return q, qd, payload


def test_equations_match_the_lagrangian_twin(twin):
    """M(q), C(q, qd) qd and g(q) agree with the CasADi Lagrangian to 1e-9 (relative to the largest
    entry of each) at 300 random states with payload."""
    for q, qd, payload in zip(*random_states(300)):
        c = dynamics().terms(q, qd, payload)
        t = twin.terms_np(q, qd, payload)
        for name, ours, theirs in (("M", c.mass_matrix, t["M"]), ("C qd", c.coriolis, t["coriolis"]),
                                   ("g", c.gravity, t["gravity"])):
            scale = max(1.0, np.max(np.abs(theirs)))
            assert np.max(np.abs(ours - theirs)) <= 1e-9 * scale, (name, q, qd, payload)
        assert c.kinetic == pytest.approx(t["T"], rel=1e-12, abs=1e-9)
        assert c.potential == pytest.approx(t["V"], rel=1e-12)


def test_mass_matrix_symmetric_positive_and_swing_decoupled():
    """M is symmetric positive definite, its swing row carries only the swing inertia, and the
    kinetic energy is 1/2 qd^T M qd."""
    for q, qd, payload in zip(*random_states(100, seed=1)):
        c = dynamics().terms(q, qd, payload)
        assert np.array_equal(c.mass_matrix, c.mass_matrix.T)
        assert np.linalg.eigvalsh(c.mass_matrix).min() > 100.0
        assert np.all(c.mass_matrix[0, 1:] == 0.0)
        assert c.kinetic == pytest.approx(0.5 * qd @ c.mass_matrix @ qd, rel=1e-12)


def test_free_motion_conserves_energy():
    """Without forces the attachment falls under gravity with T + V constant (RK4, 1 ms, 2 s) to
    1e-9 of the kinetic energy it gains: the Coriolis terms are consistent with M and V."""
    d = dynamics()
    q0 = np.array([0.2, np.radians(25.0), np.radians(-80.0), 2.7, np.radians(-30.0)])
    state = np.concatenate([q0, [0.3, 0.05, -0.1, 0.02, 0.2]])

    def rate(x):
        t = d.terms(x[:5], x[5:], 900.0)
        return np.concatenate([x[5:], np.linalg.solve(t.mass_matrix, -t.coriolis - t.gravity)])

    def energy(x):
        t = d.terms(x[:5], x[5:], 900.0)
        return t.kinetic + t.potential, t.kinetic

    e0, _ = energy(state)
    h = 1e-3
    for _ in range(2000):
        k1 = rate(state)
        k2 = rate(state + h / 2 * k1)
        k3 = rate(state + h / 2 * k2)
        k4 = rate(state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    e1, kinetic = energy(state)
    assert kinetic > 1e4  # it really fell
    assert abs(e1 - e0) < 1e-9 * kinetic


def test_gravity_is_the_gradient_of_the_potential():
    """g(q) equals the central difference of V(q)."""
    d = dynamics()
    for q, _, payload in zip(*random_states(20, seed=2)):
        g = d.terms(q, np.zeros(5), payload).gravity
        step = 1e-6
        numeric = [(d.terms(q + step * e, np.zeros(5), payload).potential
                    - d.terms(q - step * e, np.zeros(5), payload).potential) / (2 * step) for e in np.eye(5)]
        assert np.asarray(numeric) == pytest.approx(g, abs=1e-4 * max(1.0, np.abs(g).max()))


def test_tip_jacobian_matches_forward_kinematics():
    """The planar tip Jacobian of the dynamics is the kinematics' (x, z) Jacobian at theta1 = 0."""
    for q, qd, payload in zip(*random_states(20, seed=3)):
        q = q.copy()
        q[0] = 0.0
        jac = kin.default().forward_jacobian(q)
        tip = dynamics().terms(q, qd, payload).tip_jacobian
        assert tip[0] == pytest.approx(jac[0], abs=1e-12)
        assert tip[1] == pytest.approx(jac[2], abs=1e-12)


def test_holding_forces_by_virtual_work():
    """Cylinder forces from virtual work hold random poses: the joint accelerations they leave are
    zero, and with payload the boom must push harder than without."""
    d = dynamics()
    for q, _, payload in zip(*random_states(50, seed=5)):
        forces = d.holding_forces(q, payload)
        tau = forces * kin.default().cylinder_derivatives(q)
        t = d.terms(q, np.zeros(5), payload)
        qdd = np.linalg.solve(t.mass_matrix, tau - t.gravity - t.coriolis)
        assert np.max(np.abs(qdd)) < 1e-9
        assert forces[0] == 0.0  # no swing torque needed on level ground
        assert d.holding_forces(q, payload + 500.0)[1] > forces[1]
