"""Nominal, decoupled per-joint model of the paper (eq. 53, 57), used by the operator design.

``m11_hat th1dd + B1 th1d = tau1`` and ``m22_hat th2dd + B2 th2d = tau2`` with

- ``m11_hat = I_s + I_me + I_e + m_e L1^2 + int mu1 x^2 + int mu2 (L1^2 + x^2 + 2 L1 x) dx``
  (eq. 57; ``I_me`` is the elbow rotor inertia J_m, the theta2 = 0 value of m11 without J_L),
- ``m22_hat = int mu2 x^2 dx`` (eq. 57: the link alone, no rotor).

The paper's formula is followed literally, so the nominal model differs slightly from the rigid
model's M(q) (no J_L, no rotor in m22_hat, no cos(theta2) dependence, no coupling): that
difference is part of the "uncertainty and interference" the operators S, R remove.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import Params


@dataclass(frozen=True)
class NominalModel:
    """Per-joint nominal plant ``m_hat qdd + B qd = tau`` (paper eq. 53).

    Attributes
    ----------
    m_hat : ndarray, shape (2,)
        (m11_hat, m22_hat) [kg m^2].
    B : ndarray, shape (2,)
        Viscous coefficients (B1, B2) [N m s/rad].
    """

    m_hat: np.ndarray
    B: np.ndarray

    def accel(self, qd, tau) -> np.ndarray:
        """qdd = (tau - B qd) / m_hat [rad/s^2], arrays of shape (..., 2)."""
        return (np.asarray(tau, float) - self.B * np.asarray(qd, float)) / self.m_hat

    def torque(self, qd, qdd) -> np.ndarray:
        """tau = m_hat qdd + B qd [N m], arrays of shape (..., 2)."""
        return self.m_hat * np.asarray(qdd, float) + self.B * np.asarray(qd, float)

    def scaled(self, factor) -> "NominalModel":
        """Copy with m_hat multiplied by ``factor`` (scalar or (2,)) for mismatch studies."""
        return NominalModel(m_hat=self.m_hat * np.asarray(factor, float), B=self.B.copy())


def nominal_inertias(params: Params) -> tuple[float, float]:
    """(m11_hat, m22_hat) of paper eq. 57 [kg m^2]."""
    a = params.arm
    L1, L2, mu2 = a.L1, a.L2, a.mu2
    int_mu2 = mu2 * (L1**2 * L2 + L2**3 / 3.0 + L1 * L2**2)
    m11 = a.I_s + a.J_m + a.I_e + a.m_e * L1**2 + a.J1 + int_mu2
    m22 = mu2 * L2**3 / 3.0
    return float(m11), float(m22)


def nominal_model(params: Params) -> NominalModel:
    """The paper's nominal model P_hat (eq. 53, 57) for ``params``."""
    m11, m22 = nominal_inertias(params)
    return NominalModel(m_hat=np.array([m11, m22]), B=np.array([params.arm.B1, params.arm.B2]))


def zoh_phi(a, h) -> tuple[np.ndarray, np.ndarray]:
    """phi1 = int_0^h e^{-a s} ds and phi2 = int_0^h phi1(s) ds of ``x'' + a x' = u``.

    Parameters
    ----------
    a : array_like
        B / m [1/s], >= 0.
    h : float or array_like
        Time step [s].

    Returns
    -------
    phi1 [s], phi2 [s^2] : ndarray
        With a series for ``a h < 1e-4`` (no cancellation).
    """
    a = np.asarray(a, float)
    h = np.asarray(h, float)
    x = a * h
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    as_ = np.where(small, 1.0, a)
    phi1 = np.where(small, h * (1 - x / 2 + x**2 / 6 - x**3 / 24), -np.expm1(-xs) / as_)
    phi2 = np.where(small, h**2 * (0.5 - x / 6 + x**2 / 24 - x**3 / 120), (h - phi1) / as_)
    return phi1, phi2
