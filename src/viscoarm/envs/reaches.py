"""Many straight minimum-jerk reaches at once, compiled: the environments' resets.

:func:`straight_reaches` computes what :func:`viscoarm.trajectories.reach` computes (hand
path by minimum jerk, inverse kinematics on the elbow-up branch, ``qd = J^-1 xd``,
``qdd = J^-1 (xdd - Jdot qd)``, the same limit checks) for M displacements in one numba call,
with the 2x2 systems solved in closed form; ``reach`` is its slow reference (a test holds them
equal to 1e-12).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ParameterError


@njit(cache=True)
def _reaches(L1, L2, x0, y0, D, t, t_hold, duration, q_out, qd_out, qdd_out, bad, det_min):
    M = D.shape[0]
    n = t.shape[0]
    for i in range(M):
        dx, dy = D[i, 0], D[i, 1]
        prev = 0.0
        shift = 0.0
        bad[i] = False
        for k in range(n):
            tau = (t[k] - t_hold) / duration
            tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)
            s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
            ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
            dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
            x = x0 + s * dx
            y = y0 + s * dy
            r2 = x * x + y * y
            c2 = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
            if abs(c2) > 1.0:
                bad[i] = True
                break
            t2 = math.acos(c2)
            t1 = math.atan2(y, x) - math.atan2(L2 * math.sin(t2), L1 + L2 * math.cos(t2))
            if k > 0:                          # unwrap theta1 along time (np.unwrap)
                d = t1 + shift - prev
                if d > math.pi:
                    shift -= 2.0 * math.pi
                elif d < -math.pi:
                    shift += 2.0 * math.pi
            t1 = t1 + shift
            prev = t1
            s1, c1 = math.sin(t1), math.cos(t1)
            s12, c12 = math.sin(t1 + t2), math.cos(t1 + t2)
            j00 = -L1 * s1 - L2 * s12
            j01 = -L2 * s12
            j10 = L1 * c1 + L2 * c12
            j11 = L2 * c12
            det = j00 * j11 - j01 * j10
            if abs(det) <= det_min:
                bad[i] = True
                break
            xd, yd = ds * dx, ds * dy
            w1 = (j11 * xd - j01 * yd) / det
            w2 = (-j10 * xd + j00 * yd) / det
            w12 = w1 + w2
            jd00 = -L1 * c1 * w1 - L2 * c12 * w12
            jd01 = -L2 * c12 * w12
            jd10 = -L1 * s1 * w1 - L2 * s12 * w12
            jd11 = -L2 * s12 * w12
            rx = dds * dx - (jd00 * w1 + jd01 * w2)
            ry = dds * dy - (jd10 * w1 + jd11 * w2)
            q_out[i, k, 0] = t1
            q_out[i, k, 1] = t2
            qd_out[i, k, 0] = w1
            qd_out[i, k, 1] = w2
            qdd_out[i, k, 0] = (j11 * rx - j01 * ry) / det
            qdd_out[i, k, 1] = (-j10 * rx + j00 * ry) / det


def straight_reaches(params, q_start, displacements, duration: float, *,
                     t_hold_before: float = 0.0, t_hold_after: float = 0.0):
    """Joint references of M reaches from ``q_start`` [rad] by hand displacements
    ``displacements`` (M, 2) [m], minimum jerk over ``duration`` [s] between holds [s]
    (elbow-up branch, the grid of ``params.sample_time``).

    Returns
    -------
    t : ndarray (n,) [s]
    q, qd, qdd : ndarray (M, n, 2) [rad, rad/s, rad/s^2]

    Raises
    ------
    ParameterError
        A reach out of the workspace, through the singularity or beyond the joint or speed
        limits (naming its displacement).
    """
    a = params.arm
    dt = params.sample_time
    total = t_hold_before + duration + t_hold_after
    t = np.arange(int(round(total / dt)) + 1) * dt
    D = np.ascontiguousarray(displacements, dtype=float).reshape(-1, 2)
    q0 = np.asarray(q_start, float)
    x0 = a.L1 * math.cos(q0[0]) + a.L2 * math.cos(q0[0] + q0[1])
    y0 = a.L1 * math.sin(q0[0]) + a.L2 * math.sin(q0[0] + q0[1])
    M, n = D.shape[0], t.shape[0]
    q, qd, qdd = (np.zeros((M, n, 2)) for _ in range(3))
    bad = np.zeros(M, dtype=np.bool_)
    _reaches(float(a.L1), float(a.L2), x0, y0, D, t, float(t_hold_before), float(duration),
             q, qd, qdd, bad, 1e-3 * a.L1 * a.L2)
    lo, hi, vmax = np.asarray(a.q_min), np.asarray(a.q_max), np.asarray(a.qd_max)
    bad |= np.any((q < lo) | (q > hi) | (np.abs(qd) > vmax), axis=(1, 2))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ParameterError(f"reach: expected a displacement inside the workspace, away from "
                             f"the singularity and within the joint and speed limits, got "
                             f"{D[i].tolist()} m")
    return t, q, qd, qdd
