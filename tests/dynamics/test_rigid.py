"""Rigid two-link dynamics against physics properties and a second, sympy-derived model."""
from __future__ import annotations

import numpy as np
import pytest
from arm_sympy import SympyArm

from viscoarm.dynamics import (bias_forces, coriolis_matrix, forward_dynamics, forward_kinematics,
                               inverse_dynamics, inverse_kinematics, jacobian, kinetic_energy,
                               mass_matrix)
from viscoarm.params import load_params

P = load_params("paper")


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, 2))
    qd = rng.uniform(-8.0, 8.0, (n, 2))
    tau = rng.uniform(-0.3, 0.3, (n, 2))
    return q, qd, tau


def test_mass_matrix_symmetric_positive_definite():
    q, _, _ = _states(500)
    M = mass_matrix(q, P)
    assert M.shape == (500, 2, 2)
    assert np.array_equal(M, np.swapaxes(M, -1, -2))
    lam = np.linalg.eigvalsh(M)
    assert np.all(lam > 0)
    # the smallest eigenvalue stays well away from zero (rotor and link inertias)
    assert lam.min() > 1e-4


def test_mdot_minus_2c_is_skew_symmetric():
    q, qd, _ = _states(200, seed=1)
    eps = 1e-6
    Mdot = (mass_matrix(q + eps * qd, P) - mass_matrix(q - eps * qd, P)) / (2 * eps)
    C = coriolis_matrix(q, qd, P)
    N = Mdot - 2 * C
    scale = np.abs(Mdot).max()
    assert np.abs(N + np.swapaxes(N, -1, -2)).max() < 1e-7 * scale
    # and C qd is the bias vector (Christoffel form)
    np.testing.assert_allclose((C @ qd[..., None])[..., 0], bias_forces(q, qd, P),
                               rtol=1e-12, atol=1e-15)


def test_forward_inverse_round_trip():
    q, qd, tau = _states(300, seed=2)
    qdd = forward_dynamics(q, qd, tau, P)
    np.testing.assert_allclose(inverse_dynamics(q, qd, qdd, P), tau, rtol=1e-10, atol=1e-14)


def test_against_independent_lagrangian():
    """M, c and qdd equal a sympy derivation from the kinetic energy of the mass elements."""
    ref = SympyArm(P.arm, 0)
    q, qd, tau = _states(50, seed=3)
    for k in range(len(q)):
        Ms = ref.mass_matrix(q[k])
        np.testing.assert_allclose(mass_matrix(q[k], P), Ms, rtol=1e-9, atol=1e-9 * 1e-2)
        cs = ref.bias(q[k], qd[k])
        np.testing.assert_allclose(bias_forces(q[k], qd[k], P), cs, rtol=1e-9,
                                   atol=1e-12 * np.abs(cs).max())
        qdd_s = np.linalg.solve(Ms, tau[k] - cs)
        np.testing.assert_allclose(forward_dynamics(q[k], qd[k], tau[k], P), qdd_s, rtol=1e-9)


def test_reference_values():
    """REFERENCE.md section 2 computed values (me = 0.13 kg, Ie = 1e-5 kg m^2 assumed)."""
    M0 = mass_matrix([0.0, 0.0], P)
    M90 = mass_matrix([0.3, np.pi / 2], P)
    assert float(f"{M0[0, 0]:.3e}") == 1.170e-2
    assert float(f"{M90[0, 0]:.3e}") == 1.009e-2
    assert float(f"{M0[0, 1]:.3e}") == 1.339e-3
    assert float(f"{M0[1, 1]:.3e}") == 5.364e-4
    assert M90[1, 1] == M0[1, 1]


def test_batch_shapes_agree_with_single_evaluations():
    rng = np.random.default_rng(4)
    q = rng.uniform(-3, 3, (3, 4, 2))
    qd = rng.uniform(-3, 3, (3, 4, 2))
    tau = rng.uniform(-0.1, 0.1, (3, 4, 2))
    M, c = mass_matrix(q, P), bias_forces(q, qd, P)
    qdd = forward_dynamics(q, qd, tau, P)
    assert M.shape == (3, 4, 2, 2) and c.shape == (3, 4, 2) and qdd.shape == (3, 4, 2)
    assert coriolis_matrix(q, qd, P).shape == (3, 4, 2, 2)
    assert kinetic_energy(q, qd, P).shape == (3, 4)
    assert inverse_dynamics(q, qd, qdd, P).shape == (3, 4, 2)
    for i in range(3):
        for j in range(4):
            np.testing.assert_allclose(M[i, j], mass_matrix(q[i, j], P), rtol=0, atol=0)
            np.testing.assert_allclose(qdd[i, j], forward_dynamics(q[i, j], qd[i, j], tau[i, j], P),
                                       rtol=1e-14)
    # ArmParams works as well as Params
    np.testing.assert_array_equal(mass_matrix(q, P.arm), M)


def test_kinetic_energy_is_quadratic_form():
    q, qd, _ = _states(20, seed=5)
    M = mass_matrix(q, P)
    np.testing.assert_allclose(kinetic_energy(q, qd, P),
                               0.5 * np.einsum("ni,nij,nj->n", qd, M, qd), rtol=1e-14)


def test_kinematics_jacobian_and_inverse():
    rng = np.random.default_rng(6)
    q = np.column_stack([rng.uniform(-3, 3, 100), rng.uniform(0.1, 2.5, 100)])
    eps = 1e-7
    J = jacobian(q, P)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = eps
        fd = (forward_kinematics(q + dq, P) - forward_kinematics(q - dq, P)) / (2 * eps)
        np.testing.assert_allclose(J[..., :, j], fd, atol=1e-8)
    back = inverse_kinematics(forward_kinematics(q, P), P)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back - q))), 0, atol=1e-9)
    # straight-out arm reaches L1 + L2
    np.testing.assert_allclose(forward_kinematics([0.0, 0.0], P), [0.4, 0.0])
    with pytest.raises(ValueError, match="within reach"):
        inverse_kinematics([0.5, 0.0], P)
