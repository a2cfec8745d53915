"""The flexible link in the identification: what its modes add to the joint equations.

With link 2 flexible (assumed modes, :mod:`viscoarm.dynamics.flexible`), the joint torques are
the rigid ones of :mod:`.regressor` plus terms in the modal deflections ``delta`` [m]. Linearised
in ``delta`` (tip deflections of millimetres) the modal equations are driven by the measured
joint motion alone::

    Mphi deltadd + C1 Kphi deltad + Kphi delta = -(L1 cos(theta2) v + w) qdd1 - w qdd2
                                                 - L1 v sin(theta2) qd1^2

(:func:`modal_response`, an exact zero-order-hold discretisation of this linear system, started
at rest), and the joint torques gain (:func:`flexible_torque` minus the rigid torque, the same
formulas as the compiled kernel :mod:`viscoarm.equipment.kernels`). The identification
subtracts this correction, computed from the filtered measured motion, from the voltage side of
its equations, with ``EI2`` and ``C1`` as two more unknowns (:mod:`.estimate`).

What the 100 Hz sampling allows: the correction matters inside the identification band (the
low-pass of :mod:`.signals`) only if the link's clamped first mode is near or below that band;
the hub motion a torque-driven joint shows (the free-joint mode, several times higher) is
observable only below the Nyquist frequency, 50 Hz. A stiffer link leaves ``EI2`` without
information (a large standard error, or the search's upper end), and the identification says
so and keeps the preset's value (:func:`verdict`).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter, ss2tf

from ..dynamics.modes import modal_data
from ..params import ArmParams


def modal_response(arm: ArmParams, q, qd, qdd, dt: float, md=None):
    """Modal deflections driven by the joint motion (module docstring), started at rest.

    Parameters
    ----------
    arm : ArmParams
        Link 2's geometry, ``EI2``, ``C1``, ``n_modes`` (>= 1).
    q, qd, qdd : ndarray, shape (m, 2)
        Joint angles [rad], velocities [rad/s], accelerations [rad/s^2] on a uniform grid.
    dt : float
        Grid spacing [s].
    md : ModalData, optional
        ``modal_data(arm)`` if already computed (:func:`with_stiffness`).

    Returns
    -------
    delta, deltad, deltadd : ndarray, shape (m, n)
        Tip deflections [m] and their first two derivatives.
    """
    md = modal_data(arm) if md is None else md
    n = md.n
    q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    L1 = arm.L1
    f = (-(L1 * c2[:, None] * md.v[None, :] + md.w[None, :]) * qdd[:, :1]
         - md.w[None, :] * qdd[:, 1:2] - L1 * md.v[None, :] * (s2 * qd[:, 0] ** 2)[:, None])
    Minv = np.linalg.inv(md.M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ md.K
    A[n:, n:] = -Minv @ md.D
    B = np.zeros((2 * n, n))
    B[n:, :] = Minv
    aug = np.zeros((3 * n, 3 * n))       # exact zero-order-hold discretisation
    aug[:2 * n, :2 * n] = A * dt
    aug[:2 * n, 2 * n:] = B * dt
    E = expm(aug)
    Ad, Bd = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    # midpoint forcing over each step keeps the response centred on the samples
    fm = np.vstack([0.5 * (f[1:] + f[:-1]), f[-1:]])
    x = _lti_response(Ad, Bd, fm)
    delta, deltad = x[:, :n], x[:, n:]
    deltadd = (f - deltad @ md.D.T - delta @ md.K.T) @ Minv.T
    return delta, deltad, deltadd


def _lti_response(Ad: np.ndarray, Bd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States ``x_k`` (m, s) of ``x_k+1 = Ad x_k + Bd u_k`` from ``x_0 = 0``: one
    ``scipy.signal.lfilter`` per state and input (the transfer functions of the discrete
    system), equal to the plain recursion (tests)."""
    m, ni = u.shape
    ns = Ad.shape[0]
    x = np.zeros((m, ns))
    den = np.poly(Ad)
    for i in range(ns):
        C = np.zeros((1, ns))
        C[0, i] = 1.0
        for j in range(ni):
            num, _ = ss2tf(Ad, Bd[:, j:j + 1], C, np.zeros((1, 1)))
            x[:, i] += lfilter(num[0], den, u[:, j])
    return x


def flexible_torque(arm: ArmParams, q, qd, qdd, delta, deltad, deltadd, md=None) -> np.ndarray:
    """Joint torques [N m] (m, 2) of the assumed-mode model for the given motion: the first two
    rows of ``B(z) zdd + c(z, zd)`` (no friction), vectorised; ``delta = 0`` gives the rigid
    torques of :func:`viscoarm.dynamics.rigid.inverse_dynamics`."""
    md = modal_data(arm, delta.shape[1]) if md is None else md
    q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
    L1, S2, J2a = arm.L1, arm.S2, arm.J2_axis
    K0 = arm.hub1 + J2a + arm.m2_total * L1**2
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    t1d, t2d = qd[:, 0], qd[:, 1]
    vd = delta @ md.v
    vdd = deltad @ md.v
    Md = delta @ md.M.T
    E = np.einsum("ij,ij->i", delta, Md)
    Edot = 2 * np.einsum("ij,ij->i", deltad, Md)
    a = S2 * c2 - vd * s2
    da = -S2 * s2 - vd * c2
    adot = da * t2d - vdd * s2
    B11 = K0 + 2 * L1 * a + E
    B12 = J2a + L1 * a + E
    B22 = J2a + E
    B1d = L1 * c2[:, None] * md.v[None, :] + md.w[None, :]
    tau1 = B11 * qdd[:, 0] + B12 * qdd[:, 1] + np.einsum("ij,ij->i", B1d, deltadd)
    tau2 = B12 * qdd[:, 0] + B22 * qdd[:, 1] + deltadd @ md.w
    bd0 = (2 * L1 * adot + Edot) * t1d + (L1 * adot + Edot) * t2d - L1 * s2 * t2d * vdd
    bd1 = (L1 * adot + Edot) * t1d + Edot * t2d
    half_q2 = L1 * da * t1d**2 + L1 * da * t1d * t2d - L1 * s2 * vdd * t1d
    return np.column_stack([tau1 + bd0, tau2 + bd1 - half_q2])


def flexible_correction(arm: ArmParams, q, qd, qdd, dt: float, md=None) -> np.ndarray:
    """What the modes add to the joint torques [N m] (m, 2) for a measured motion:
    :func:`flexible_torque` with the deflections of :func:`modal_response` minus the rigid
    torque (``md``: ``modal_data(arm)`` if already computed)."""
    md = modal_data(arm) if md is None else md
    delta, deltad, deltadd = modal_response(arm, q, qd, qdd, dt, md)
    z = np.zeros_like(delta)
    return (flexible_torque(arm, q, qd, qdd, delta, deltad, deltadd, md)
            - flexible_torque(arm, q, qd, qdd, z, z, z, md))


def with_stiffness(md_unit, EI2: float, C1: float):
    """Modal data of ``md_unit`` (computed with ``EI2 = 1``) for another flexural rigidity
    ``EI2`` [N m^2] and attenuation ``C1`` [s]: the stiffness scales with EI2, the damping is
    ``C1 K`` (:func:`viscoarm.dynamics.modes.modal_data`); the shapes and masses stay."""
    K = md_unit.K * EI2
    return dataclasses.replace(md_unit, K=K, D=C1 * K)
