"""Compiled (numba) twin of :func:`viscoarm.control.lipschitz.simulate_rigid_zoh`.

The Lipschitz estimate of the operator design drives the rigid arm with a few hundred
zero-order-held torque signals per design point; the numpy reference spends its time in
per-step array overhead (a 2x2 ``np.linalg.solve`` on a batch of a hundred signals, 3200 times
per signal set). This kernel integrates every signal with the same RK4 rule and the same
expression order, solving the 2x2 system in closed form (LU without a row swap: the
shoulder's diagonal inertia always exceeds the coupling term); the tests hold it to the
reference at 1e-12 relative. numba is imported only when this module is.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..params import Params


@njit(cache=True)
def _accel(q0, q1, v0, v1, u0, u1, k11, k2, J2a, hs, b0, b1, mis):
    """qdd of ``mis (M(q) qdd + c(q, qd)) + B qd = u`` [rad/s^2] (paper eq. 48-50, no modes)."""
    c2 = np.cos(q1)
    m11 = k11 + k2 * c2
    m12 = J2a + hs * c2
    h = hs * np.sin(q1)
    r0 = (u0 - b0 * v0) / mis - (-h * (2.0 * v0 * v1 + v1 * v1))
    r1 = (u1 - b1 * v1) / mis - h * (v0 * v0)
    l21 = m12 / m11
    a1 = (r1 - l21 * r0) / (J2a - l21 * m12)
    a0 = (r0 - m12 * a1) / m11
    return a0, a1


@njit(cache=True)
def rigid_zoh_kernel(tau, q_init, consts, mismatch, h, n_sub, out):
    """Fill ``out (m, n, 2)`` with the sampled angles of ``m`` signals ``tau (m, n, 2)``.

    ``consts = (hub1 + J2a + m2 L1^2, 2 L1 S2, J2a, L1 S2, B1, B2)``; ``mismatch (m,)``;
    ``h`` the RK4 step [s], ``n_sub`` steps per sample; every signal starts at rest at
    ``q_init (2,)`` [rad].
    """
    k11, k2, J2a, hs, b0, b1 = consts[0], consts[1], consts[2], consts[3], consts[4], consts[5]
    hh = 0.5 * h
    h6 = h * h / 6.0
    hd6 = h / 6.0
    for s in range(tau.shape[0]):
        mis = mismatch[s]
        q0, q1 = q_init[0], q_init[1]
        v0, v1 = 0.0, 0.0
        for k in range(tau.shape[1]):
            out[s, k, 0] = q0
            out[s, k, 1] = q1
            u0, u1 = tau[s, k, 0], tau[s, k, 1]
            for _ in range(n_sub):
                a10, a11 = _accel(q0, q1, v0, v1, u0, u1, k11, k2, J2a, hs, b0, b1, mis)
                a20, a21 = _accel(q0 + hh * v0, q1 + hh * v1, v0 + hh * a10, v1 + hh * a11,
                                  u0, u1, k11, k2, J2a, hs, b0, b1, mis)
                a30, a31 = _accel(q0 + hh * (v0 + hh * a10), q1 + hh * (v1 + hh * a11),
                                  v0 + hh * a20, v1 + hh * a21,
                                  u0, u1, k11, k2, J2a, hs, b0, b1, mis)
                a40, a41 = _accel(q0 + h * (v0 + hh * a20), q1 + h * (v1 + hh * a21),
                                  v0 + h * a30, v1 + h * a31,
                                  u0, u1, k11, k2, J2a, hs, b0, b1, mis)
                q0 = q0 + h * v0 + h6 * (a10 + a20 + a30)
                q1 = q1 + h * v1 + h6 * (a11 + a21 + a31)
                v0 = v0 + hd6 * (a10 + 2 * a20 + 2 * a30 + a40)
                v1 = v1 + hd6 * (a11 + 2 * a21 + 2 * a31 + a41)


def simulate_rigid_zoh_compiled(params: Params, tau, q0, *, mismatch=1.0, n_sub: int = 4,
                                dt: float | None = None) -> np.ndarray:
    """Sampled angles of the rigid arm driven by zero-order-held torques (compiled).

    The same call and result as :func:`viscoarm.control.lipschitz.simulate_rigid_zoh` (its
    numpy reference), ``mismatch * (M(q) qdd + c(q, qd)) + B qd = tau``, plus a per-signal
    ``mismatch``.

    Parameters
    ----------
    params : Params
    tau : ndarray, shape (..., n, 2)
        Joint torques [N m], ``tau[..., k, :]`` held over [t_k, t_k+1).
    q0 : array_like, shape (2,)
        Rest posture at t = 0 [rad].
    mismatch : float or array_like, shape (...)
        Factor on all inertias [-], one for all signals or one per signal.
    n_sub : int
        RK4 steps per sample.
    dt : float, optional
        Sample time [s] (default ``params.sample_time``).

    Returns
    -------
    ndarray, shape (..., n, 2)
        Angles [rad] at t_0 ... t_n-1 (``[..., 0, :] = q0``).
    """
    dt = params.sample_time if dt is None else dt
    a = params.arm
    tau = np.asarray(tau, float)
    batch = tau.shape[:-2]
    flat = np.ascontiguousarray(tau.reshape((-1,) + tau.shape[-2:]))
    mis = np.ascontiguousarray(np.broadcast_to(np.asarray(mismatch, float), batch).reshape(-1))
    # the reference's constants, summed in its order (dynamics.rigid.mass_matrix)
    consts = np.array([a.hub1 + a.J2_axis + a.m2_total * a.L1**2, 2.0 * a.L1 * a.S2,
                       a.J2_axis, a.L1 * a.S2, a.B1, a.B2])
    out = np.empty_like(flat)
    rigid_zoh_kernel(flat, np.asarray(q0, float).reshape(2), consts, mis, dt / n_sub,
                     int(n_sub), out)
    return out.reshape(tau.shape)
