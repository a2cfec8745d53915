"""The paper's nominal decoupled model (eq. 53, 57)."""
from __future__ import annotations

import numpy as np
from scipy.integrate import quad

from viscoarm.dynamics import mass_matrix, nominal_inertias, nominal_model
from viscoarm.params import load_params

P = load_params("paper")


def test_nominal_inertias_follow_eq57_literally():
    a = P.arm
    mu1, mu2 = a.rho1 * a.A1, a.rho2 * a.A2
    link1 = quad(lambda x: mu1 * x**2, 0, a.L1)[0]
    link2 = quad(lambda x: mu2 * (a.L1**2 + x**2 + 2 * a.L1 * x), 0, a.L2)[0]
    m11 = a.I_s + a.J_m + a.I_e + a.m_e * a.L1**2 + link1 + link2      # I_me = J_m
    m22 = quad(lambda x: mu2 * x**2, 0, a.L2)[0]
    got = nominal_inertias(P)
    np.testing.assert_allclose(got, (m11, m22), rtol=1e-12)
    # m11_hat is the theta2 = 0 value of the rigid M11 without the set collar J_L
    np.testing.assert_allclose(got[0], mass_matrix([0, 0], P)[0, 0] - a.J_L, rtol=1e-12)
    assert float(f"{got[1]:.3e}") == 5.353e-4                    # REFERENCE.md section 1


def test_nominal_model_accel_torque_inverse_and_scaled():
    nm = nominal_model(P)
    rng = np.random.default_rng(0)
    qd, tau = rng.normal(size=(10, 2)), rng.normal(size=(10, 2)) * 0.05
    qdd = nm.accel(qd, tau)
    np.testing.assert_allclose(nm.torque(qd, qdd), tau, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(nm.m_hat * qdd + nm.B * qd, tau, rtol=1e-12, atol=1e-15)
    assert np.array_equal(nm.B, [P.arm.B1, P.arm.B2])
    s = nm.scaled([2.0, 0.5])
    np.testing.assert_allclose(s.m_hat, nm.m_hat * [2.0, 0.5])
    np.testing.assert_array_equal(s.B, nm.B)
