"""Rigid two-link arm in the horizontal plane (paper eq. 48-50 with no modes).

State order, written once: ``q = (theta1, theta2)`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2],
``tau`` [N m], all arrays of shape ``(..., 2)`` with any leading batch shape. No gravity acts in
the plane of motion. Joint friction (viscous B, Coulomb) is a property of the equipment and is
*not* included here: ``M(q) qdd + c(q, qd) = tau``.

Inertial constants (REFERENCE.md section 2), with ``a = arm``:

- ``hub1 = I_s + I_e + m_e L1^2 + int mu1 x^2``  (turns with link 1 only)
- ``J2a  = int mu2 x^2 + m_tip L2^2 + J_m + J_L`` (turns with link 2 about the elbow)
- ``S2   = int mu2 x + m_tip L2``
- ``M11 = hub1 + J2a + m2 L1^2 + 2 L1 S2 cos(theta2)``, ``M12 = J2a + L1 S2 cos(theta2)``,
  ``M22 = J2a``; ``c1 = -L1 S2 sin(theta2) (2 qd1 qd2 + qd2^2)``, ``c2 = L1 S2 sin(theta2) qd1^2``.
"""
from __future__ import annotations

import numpy as np

from ..params import ArmParams, Params


def _arm(params) -> ArmParams:
    return params.arm if isinstance(params, Params) else params


def mass_matrix(q, params) -> np.ndarray:
    """Joint-space inertia matrix M(q).

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Joint angles [rad].
    params : Params or ArmParams

    Returns
    -------
    ndarray, shape (..., 2, 2)
        M(q) [kg m^2], symmetric positive definite.
    """
    a = _arm(params)
    q = np.asarray(q, dtype=float)
    c2 = np.cos(q[..., 1])
    m12 = a.J2_axis + a.L1 * a.S2 * c2
    m11 = a.hub1 + a.J2_axis + a.m2_total * a.L1**2 + 2.0 * a.L1 * a.S2 * c2
    m22 = np.full_like(c2, a.J2_axis)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def bias_forces(q, qd, params) -> np.ndarray:
    """Coriolis and centrifugal torques c(q, qd).

    Parameters
    ----------
    q, qd : array_like, shape (..., 2)
        Joint angles [rad] and velocities [rad/s].

    Returns
    -------
    ndarray, shape (..., 2)
        c(q, qd) [N m].
    """
    a = _arm(params)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    h = a.L1 * a.S2 * np.sin(q[..., 1])
    c1 = -h * (2.0 * qd[..., 0] * qd[..., 1] + qd[..., 1] ** 2)
    c2 = h * qd[..., 0] ** 2
    return np.stack([c1, c2], -1)


def coriolis_matrix(q, qd, params) -> np.ndarray:
    """Coriolis matrix C(q, qd) (Christoffel form) with C qd = c and Mdot - 2C skew-symmetric.

    Returns
    -------
    ndarray, shape (..., 2, 2) [kg m^2/s]
    """
    a = _arm(params)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    h = a.L1 * a.S2 * np.sin(q[..., 1])
    c11 = -h * qd[..., 1]
    c12 = -h * (qd[..., 0] + qd[..., 1])
    c21 = h * qd[..., 0]
    c22 = np.zeros_like(h)
    return np.stack([np.stack([c11, c12], -1), np.stack([c21, c22], -1)], -2)


def forward_dynamics(q, qd, tau, params) -> np.ndarray:
    """Joint accelerations qdd = M(q)^-1 (tau - c(q, qd)).

    Parameters
    ----------
    q, qd, tau : array_like, shape (..., 2)
        Angles [rad], velocities [rad/s], joint torques [N m] (after friction).

    Returns
    -------
    ndarray, shape (..., 2)
        qdd [rad/s^2].
    """
    M = mass_matrix(q, params)
    rhs = np.asarray(tau, dtype=float) - bias_forces(q, qd, params)
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def inverse_dynamics(q, qd, qdd, params) -> np.ndarray:
    """Joint torques tau = M(q) qdd + c(q, qd) [N m], shape (..., 2)."""
    M = mass_matrix(q, params)
    return (M @ np.asarray(qdd, dtype=float)[..., None])[..., 0] + bias_forces(q, qd, params)


def kinetic_energy(q, qd, params) -> np.ndarray:
    """Kinetic energy 0.5 qd^T M(q) qd [J], shape (...)."""
    qd = np.asarray(qd, dtype=float)
    M = mass_matrix(q, params)
    return 0.5 * np.einsum("...i,...ij,...j->...", qd, M, qd)


def forward_kinematics(q, params) -> np.ndarray:
    """Hand (tip of link 2) position [m], shape (..., 2), shoulder at the origin."""
    a = _arm(params)
    q = np.asarray(q, dtype=float)
    t1, t12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([a.L1 * np.cos(t1) + a.L2 * np.cos(t12),
                     a.L1 * np.sin(t1) + a.L2 * np.sin(t12)], -1)


def jacobian(q, params) -> np.ndarray:
    """Hand Jacobian d(x, y)/d(theta1, theta2) [m/rad], shape (..., 2, 2)."""
    a = _arm(params)
    q = np.asarray(q, dtype=float)
    t1, t12 = q[..., 0], q[..., 0] + q[..., 1]
    s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12)
    row0 = np.stack([-a.L1 * s1 - a.L2 * s12, -a.L2 * s12], -1)
    row1 = np.stack([a.L1 * c1 + a.L2 * c12, a.L2 * c12], -1)
    return np.stack([row0, row1], -2)


def inverse_kinematics(x, params, elbow: float = 1.0) -> np.ndarray:
    """Joint angles reaching hand position ``x`` [m], shape (..., 2) -> (..., 2) [rad].

    ``elbow = +1`` gives theta2 > 0 (the paper's posture family), ``-1`` the other branch.
    Raises ValueError for points out of reach.
    """
    a = _arm(params)
    x = np.asarray(x, dtype=float)
    r2 = x[..., 0] ** 2 + x[..., 1] ** 2
    c2 = (r2 - a.L1**2 - a.L2**2) / (2 * a.L1 * a.L2)
    if np.any(np.abs(c2) > 1.0):
        raise ValueError("inverse_kinematics: expected hand points within reach "
                         f"|x| <= {a.L1 + a.L2} m, got max |x| = {np.sqrt(r2.max()):.4f} m")
    t2 = elbow * np.arccos(np.clip(c2, -1.0, 1.0))
    t1 = np.arctan2(x[..., 1], x[..., 0]) - np.arctan2(a.L2 * np.sin(t2), a.L1 + a.L2 * np.cos(t2))
    return np.stack([t1, t2], -1)
