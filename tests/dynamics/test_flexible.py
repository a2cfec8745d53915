"""Flexible link 2 by assumed modes against an independent Lagrangian, the rigid model and the
compiled kernel."""
from __future__ import annotations

import numpy as np
import pytest
from arm_sympy import SympyArm

from viscoarm.dynamics import bias_forces, forward_dynamics, mass_matrix
from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.equipment import kernels
from viscoarm.params import load_params

P = load_params("paper")
F = load_params("flexible")
TIP = P.replace(**{"arm.tip_mass": 0.01, "arm.mode_shape": "clamped-mass"})


def _states(n_modes, count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        z = np.r_[rng.uniform(-np.pi, np.pi, 2), rng.uniform(-2e-2, 2e-2, n_modes)]
        zd = np.r_[rng.uniform(-6, 6, 2), rng.uniform(-2, 2, n_modes)]
        tau = rng.uniform(-0.2, 0.2, 2)
        yield z, zd, tau


@pytest.mark.parametrize("params,n", [(P, 1), (P, 2), (F, 1), (F, 2), (TIP, 1), (TIP, 2)],
                         ids=["paper-1", "paper-2", "flexible-1", "flexible-2", "tipmass-1",
                              "tipmass-2"])
def test_against_independent_lagrangian(params, n):
    """B(z) and c(z, zd) equal Lagrange's equations of the kinetic energy derived by sympy."""
    ref = SympyArm(params.arm, n, params.arm.mode_shape)
    model = FlexibleModel(params, n_modes=n)
    np.testing.assert_allclose(model.stiffness()[2:, 2:], ref.K, rtol=1e-9,
                               atol=1e-10 * ref.K.max())
    for z, zd, _ in _states(n, 20, seed=n):
        Bs = ref.mass_matrix(z)
        np.testing.assert_allclose(model.mass_matrix(z), Bs, rtol=1e-9,
                                   atol=1e-9 * np.abs(Bs).max())
        cs = ref.bias(z, zd)
        np.testing.assert_allclose(model.bias(z, zd), cs, rtol=1e-9, atol=1e-9 * np.abs(cs).max())


@pytest.mark.parametrize("params", [P, F, TIP], ids=["paper", "flexible", "tipmass"])
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_compiled_kernel_equals_model(params, n):
    model = FlexibleModel(params, n_modes=n)
    c = model.pack()
    for z, zd, tau in _states(n, 25, seed=10 + n):
        ref = model.forward(z, zd, tau)
        got = kernels.accel(z, zd, tau, c)
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()


def test_zero_modes_is_the_rigid_model():
    model = FlexibleModel(P, n_modes=0)
    assert model.dof == 2
    for z, zd, tau in _states(0, 30, seed=3):
        np.testing.assert_allclose(model.mass_matrix(z), mass_matrix(z, P), rtol=1e-13,
                                   atol=1e-14 * 1e-2)
        np.testing.assert_allclose(model.bias(z, zd), bias_forces(z, zd, P), rtol=1e-13,
                                   atol=1e-16)
        np.testing.assert_allclose(model.forward(z, zd, tau), forward_dynamics(z, zd, tau, P),
                                   rtol=1e-12)
        np.testing.assert_allclose(kernels.accel(z, zd, tau, model.pack()),
                                   forward_dynamics(z, zd, tau, P), rtol=1e-12)


def test_undeflected_joint_block_is_the_rigid_model():
    model = FlexibleModel(F, n_modes=2)
    for z, zd, _ in _states(2, 10, seed=4):
        z[2:] = 0.0
        zd[2:] = 0.0
        np.testing.assert_allclose(model.mass_matrix(z)[:2, :2], mass_matrix(z[:2], F),
                                   rtol=1e-13, atol=1e-14 * 1e-2)
        np.testing.assert_allclose(model.bias(z, zd)[:2], bias_forces(z[:2], zd[:2], F),
                                   rtol=1e-12, atol=1e-16)


def test_power_identity_and_round_trip():
    """zd . c = 1/2 zd^T Bdot zd (the bias does no work beyond the inertia change), with Bdot by
    central differences; inverse(forward) returns the torques."""
    model = FlexibleModel(F, n_modes=2)
    eps = 1e-7
    for z, zd, tau in _states(2, 20, seed=5):
        Bdot = (model.mass_matrix(z + eps * zd) - model.mass_matrix(z - eps * zd)) / (2 * eps)
        lhs = zd @ model.bias(z, zd)
        rhs = 0.5 * zd @ Bdot @ zd
        assert lhs == pytest.approx(rhs, rel=1e-6, abs=1e-9 * abs(zd @ Bdot @ zd).max())
        B = model.mass_matrix(z)
        assert np.all(np.linalg.eigvalsh(B) > 0)
        zdd = model.forward(z, zd, tau)
        Q = model.inverse(z, zd, zdd)
        np.testing.assert_allclose(Q[:2], tau, rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(Q[2:], 0.0, atol=1e-9 * np.abs(model.stiffness() @ z).max())


def test_energies():
    model = FlexibleModel(F, n_modes=2)
    z = np.array([0.1, 0.9, 3e-3, -1e-3])
    zd = np.array([0.5, -1.0, 0.2, 0.1])
    assert model.kinetic_energy(z, zd) == pytest.approx(0.5 * zd @ model.mass_matrix(z) @ zd)
    d = z[2:]
    assert model.elastic_energy(z) == pytest.approx(0.5 * d @ model.modes.K @ d)
    assert model.damping()[2:, 2:] == pytest.approx(F.arm.C1 * model.modes.K)


def test_highest_frequency_covers_every_posture():
    from scipy.linalg import eigh
    for params, n in ((P, 1), (F, 2)):
        model = FlexibleModel(params, n_modes=n)
        w_all = []
        for th2 in np.linspace(-np.pi, np.pi, 121):
            z = np.zeros(model.dof)
            z[1] = th2
            w_all.append(np.sqrt(eigh(model.stiffness(), model.mass_matrix(z),
                                      eigvals_only=True).max()))
        assert model.highest_frequency() >= max(w_all) * (1 - 1e-9)
        assert model.highest_frequency() == pytest.approx(max(w_all), rel=1e-3)
    assert FlexibleModel(P, n_modes=0).highest_frequency() == 0.0


def test_reference_page_one_mode_formulas_agree():
    """REFERENCE.md section 2 writes B and c for one mode by hand; they agree with the sympy
    derivation (so the page can be trusted for one mode)."""
    a = P.arm
    ref = SympyArm(a, 1)
    v, w = ref.integrals["v"][0], ref.integrals["w"][0]
    mphi = ref.integrals["M"][0, 0]
    L1, S2, J2 = a.L1, a.S2, a.J2_axis
    for z, zd, _ in _states(1, 10, seed=7):
        th2, d = z[1], z[2]
        t1, t2, dd = zd
        c2, s2 = np.cos(th2), np.sin(th2)
        B11 = a.hub1 + J2 + a.m2 * L1**2 + 2 * L1 * S2 * c2 - 2 * L1 * v * d * s2 + mphi * d**2
        B12 = J2 + L1 * S2 * c2 - L1 * v * d * s2 + mphi * d**2
        B = np.array([[B11, B12, L1 * v * c2 + w], [B12, J2 + mphi * d**2, w],
                      [L1 * v * c2 + w, w, mphi]])
        np.testing.assert_allclose(B, ref.mass_matrix(z), rtol=1e-9, atol=1e-12)
        g = 2 * t1 * t2 + t2**2
        c = np.array([-L1 * S2 * s2 * g - L1 * v * d * c2 * g - 2 * L1 * v * s2 * dd * (t1 + t2)
                      + 2 * mphi * d * dd * (t1 + t2),
                      L1 * (S2 * s2 + v * d * c2) * t1**2 + 2 * mphi * d * dd * (t1 + t2),
                      L1 * v * s2 * t1**2 - mphi * d * (t1 + t2) ** 2])
        cs = ref.bias(z, zd)
        np.testing.assert_allclose(c, cs, rtol=1e-9, atol=1e-9 * np.abs(cs).max())
