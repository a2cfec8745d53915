"""Assumed-mode shapes of link 2: roots, frequencies, modal integrals against independent truth.

Independent truths used here: the tabulated Euler-Bernoulli roots (Blevins, "Formulas for natural
frequency and mode shape", table 8-1: 1.87510, 4.69409, 7.85476, 10.99554; clamped beam with tip
mass ratio 1: 1.24792), the frequencies 591.6 Hz and 3707 Hz of the clamped link at EI = 359 N m^2,
a finite-element beam (Hermite cubic elements, written here) and the own mode shapes and
quadrature of ``arm_sympy``.
"""
from __future__ import annotations

import numpy as np
import pytest
from arm_sympy import Shapes, beam_roots, modal_integrals
from scipy.linalg import eigh

from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.dynamics.modes import characteristic, modal_data, mode_roots
from viscoarm.params import load_params

P = load_params("paper")
F = load_params("flexible")


def fe_beam_frequencies(EI, mu, L, m_tip=0.0, n_el=40, n=3):
    """Clamped(-mass) Euler-Bernoulli beam by Hermite cubic finite elements [rad/s]."""
    le = L / n_el
    a, b = le, le**2
    k = EI / le**3 * np.array([[12, 6 * a, -12, 6 * a], [6 * a, 4 * b, -6 * a, 2 * b],
                               [-12, -6 * a, 12, -6 * a], [6 * a, 2 * b, -6 * a, 4 * b]])
    m = mu * le / 420 * np.array([[156, 22 * a, 54, -13 * a], [22 * a, 4 * b, 13 * a, -3 * b],
                                  [54, 13 * a, 156, -22 * a], [-13 * a, -3 * b, -22 * a, 4 * b]])
    nd = 2 * (n_el + 1)
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    M[-2, -2] += m_tip
    free = slice(2, nd)                 # clamped: deflection and slope zero at the hub
    return np.sqrt(eigh(K[free, free], M[free, free], eigvals_only=True)[:n])


def test_roots_match_tabulated_values():
    np.testing.assert_allclose(mode_roots(4), [1.87510, 4.69409, 7.85476, 10.99554], atol=1e-5)
    np.testing.assert_allclose(mode_roots(1, 1.0), [1.24792], atol=1e-5)
    for ratio in (0.0, 0.2, 1.0, 5.0):
        r = mode_roots(4, ratio)
        # roots of the characteristic equation, and of our own boundary-condition determinant
        f = np.array([characteristic(x, ratio) for x in r]) / np.cosh(r)
        assert np.abs(f).max() < 1e-12
        np.testing.assert_allclose(r, beam_roots(4, ratio), rtol=1e-12)
        assert np.all(np.diff(r) > 0)


@pytest.mark.parametrize("ratio", [0.0, 0.2, 1.0])
def test_roots_match_finite_element_beam(ratio):
    a = P.arm
    mu, L = a.mu2, a.L2
    fe = fe_beam_frequencies(a.EI2, mu, L, ratio * mu * L)
    eb = mode_roots(3, ratio) ** 2 / L**2 * np.sqrt(a.EI2 / mu)
    np.testing.assert_allclose(eb, fe, rtol=1e-5)


def test_clamped_frequencies_are_euler_bernoulli():
    """Link 1 and 2 locked: generalised eigenproblem of the modal block of B and K."""
    model = FlexibleModel(P, n_modes=2)
    z = np.zeros(model.dof)
    z[1] = 0.7                               # any posture: the modal block does not depend on it
    B = model.mass_matrix(z)[2:, 2:]
    K = model.stiffness()[2:, 2:]
    f = np.sqrt(eigh(K, B, eigvals_only=True)) / (2 * np.pi)
    assert f[0] == pytest.approx(591.6, rel=5e-3)
    assert f[1] == pytest.approx(3707.0, rel=5e-3)
    # the same numbers from the finite-element beam, tighter
    np.testing.assert_allclose(f, fe_beam_frequencies(P.arm.EI2, P.arm.mu2, P.arm.L2, n=2)
                               / (2 * np.pi), rtol=1e-5)
    np.testing.assert_allclose(model.modes.clamped_frequencies() / (2 * np.pi), f, rtol=1e-12)
    flex = FlexibleModel(F)
    f_flex = flex.modes.clamped_frequencies() / (2 * np.pi)
    assert f_flex[0] == pytest.approx(18.7, rel=5e-3)
    # frequency scales with sqrt(EI): 591.6 Hz * sqrt(0.359 / 359)
    assert f_flex[0] == pytest.approx(f[0] * np.sqrt(1e-3), rel=1e-10)


def test_clamped_mass_frequencies_match_fe():
    arm = P.replace(**{"arm.tip_mass": 0.02, "arm.mode_shape": "clamped-mass"}).arm
    md = modal_data(arm, 2)
    fe = fe_beam_frequencies(arm.EI2, arm.mu2, arm.L2, m_tip=0.02, n=2)
    np.testing.assert_allclose(md.clamped_frequencies(), fe, rtol=1e-5)
    # with the exact shapes the modal mass matrix is diagonal (orthogonal modes)
    assert abs(md.M[0, 1]) < 1e-10 * md.M[0, 0]
    assert abs(md.K[0, 1]) < 1e-9 * md.K[0, 0]


def test_mode_shapes_boundary_conditions():
    md = modal_data(P.arm, 3)
    L = P.arm.L2
    np.testing.assert_allclose(md.shape([0.0, L]), [[0, 0, 0], [1, 1, 1]], atol=1e-12)
    # phi'(0) = 0: the difference quotient phi(h)/h falls linearly with h (phi ~ x^2)
    s1, s2 = md.shape([1e-4])[0] / 1e-4, md.shape([1e-5])[0] / 1e-5
    np.testing.assert_allclose(s2 / s1, 0.1, rtol=1e-2)      # (a slope would give 1)
    own = Shapes(3, L)
    x = np.linspace(0, L, 7)
    np.testing.assert_allclose(md.shape(x), np.column_stack([own.phi(x, j) for j in range(3)]),
                               atol=1e-11)


@pytest.mark.parametrize("preset,tip", [("paper", 0.0), ("flexible", 0.0), ("paper", 0.01)])
def test_modal_integrals_against_own_quadrature(preset, tip):
    p = load_params(preset).replace(**{"arm.tip_mass": tip})
    a = p.arm
    md = modal_data(a, 3)
    ref = modal_integrals(Shapes(3, a.L2), a.mu2, a.EI2, tip)
    np.testing.assert_allclose(md.v, ref["v"], rtol=1e-10)
    np.testing.assert_allclose(md.w, ref["w"], rtol=1e-10)
    np.testing.assert_allclose(md.M, ref["M"], rtol=1e-10, atol=1e-12 * md.M.max())
    np.testing.assert_allclose(md.K, ref["K"], rtol=1e-9, atol=1e-10 * md.K.max())
    np.testing.assert_allclose(md.D, a.C1 * md.K, rtol=1e-15)


def test_modal_integrals_match_published_normalised_values():
    """REFERENCE.md section 2: mu L/4, 3.0906 EI/L^3, 121.38 EI/L^3, 0.3915 mu L, -0.2170 mu L,
    0.2844 mu L^2, -0.0454 mu L^2 (phi(L) = 1)."""
    a = P.arm
    md = modal_data(a, 2)
    mu, L, EI = a.mu2, a.L2, a.EI2
    np.testing.assert_allclose(np.diag(md.M) / (mu * L), [0.25, 0.25], rtol=1e-10)
    np.testing.assert_allclose(np.diag(md.K) * L**3 / EI, [3.0906, 121.38], rtol=2e-4)
    np.testing.assert_allclose(md.v / (mu * L), [0.3915, -0.2170], atol=6e-5)
    np.testing.assert_allclose(md.w / (mu * L**2), [0.2844, -0.0454], atol=6e-5)


def test_modal_damping_ratio():
    """Kelvin-Voigt reading of C1: zeta_j = C1 omega_j / 2 (0.035 at EI = 359 N m^2)."""
    md = modal_data(P.arm, 2)
    w = md.clamped_frequencies()
    zeta = np.diag(md.D) / (2 * np.diag(md.M) * w)
    np.testing.assert_allclose(zeta, P.arm.C1 * w / 2, rtol=1e-12)
    assert zeta[0] == pytest.approx(0.035, abs=5e-4)


def test_zero_modes():
    md = modal_data(P.arm, 0)
    assert md.n == 0 and md.M.shape == (0, 0) and md.clamped_frequencies().size == 0
