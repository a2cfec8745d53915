"""ROS2, the second-order L-stable Rosenbrock-W method, for the simulated arm (numba).

Verwer, Spee, Blom & Hundsdorfer 1999, SIAM J Sci Comput 20:1456. The generic kernel for any
number of modes (6x6 LU of ``W = I - gamma h J``, every column of ``J`` by finite differences),
used by :class:`~viscoarm.equipment.simulated.SimulatedArm` with ``equipment.integrator =
"ros2"`` and by the fused loop (:mod:`viscoarm.loop._kernel`, which has a scalar
one-mode kernel beside it, tested against this one). The numpy backend of SimulatedArm has its
own plain implementation (``np.linalg.solve``), the slow reference of this kernel.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import _deriv_into

# gamma = 1 + 1/sqrt(2): the L-stable choice of ROS2
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)

# a run is stopped (and flagged) when a state component exceeds this magnitude
BLOWUP = 1e6


# ----------------------------------------------------------------------------------- linear algebra
@njit(cache=True)
def lu_factor(A, piv):
    """In-place LU with partial pivoting of the small square ``A``; row swaps into ``piv``."""
    n = A.shape[0]
    for k in range(n):
        p = k
        m = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > m:
                m = abs(A[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        for i in range(k + 1, n):
            A[i, k] /= A[k, k]
            f = A[i, k]
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]


@njit(cache=True)
def lu_solve(A, piv, b):
    """Solve in place ``A x = b`` with the factors of :func:`lu_factor` (``b`` overwritten)."""
    n = A.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= A[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@njit(cache=True)
def ros2_inplace(y, tau_m, fric, fric_j, c, h, nsub, tmp, f0, f1, k1, k2, W, piv, B, rhs, L, wk):
    """``nsub`` steps of ``h`` of the ROS2 Rosenbrock-W method in place (any number of modes).

    ``W = I - gamma h J`` with ``J`` the finite-difference Jacobian at the start of the call of
    the dynamics with friction ``fric_j`` (viscous only: the Coulomb tanh is left explicit so
    that a Jacobian frozen over the tick does not damp it wrongly)::

        W k1 = f(y),   W k2 = f(y + h k1) - 2 k1,   y+ = y + 3/2 h k1 + 1/2 h k2.

    Second order for any J (W-method), L-stable for the exact J.
    """
    m = y.shape[0]
    dof = m // 2
    g = ROS2_GAMMA
    _deriv_into(y, tau_m, fric_j, c, dof, f0, B, rhs, L, wk)
    for j in range(m):
        d = 1e-7 * (1.0 + abs(y[j]))
        for i in range(m):
            tmp[i] = y[i]
        tmp[j] += d
        _deriv_into(tmp, tau_m, fric_j, c, dof, f1, B, rhs, L, wk)
        for i in range(m):
            W[i, j] = -g * h * (f1[i] - f0[i]) / d
        W[j, j] += 1.0
    lu_factor(W, piv)
    for _ in range(nsub):
        _deriv_into(y, tau_m, fric, c, dof, k1, B, rhs, L, wk)
        lu_solve(W, piv, k1)
        for i in range(m):
            tmp[i] = y[i] + h * k1[i]
        _deriv_into(tmp, tau_m, fric, c, dof, f1, B, rhs, L, wk)
        for i in range(m):
            k2[i] = f1[i] - 2.0 * k1[i]
        lu_solve(W, piv, k2)
        ok = True
        for i in range(m):
            y[i] = y[i] + 1.5 * h * k1[i] + 0.5 * h * k2[i]
            if not abs(y[i]) < BLOWUP:
                ok = False
        if not ok:
            return False
    return True


@njit(cache=True)
def ros2_advance(x, tau_m, fric, fric_j, c, h, nsub):
    """Allocating wrapper of :func:`ros2_inplace` (tests): new state after ``nsub`` steps."""
    m = x.shape[0]
    dof = m // 2
    y = x.copy()
    ros2_inplace(y, tau_m, fric, fric_j, c, h, nsub, np.empty(m), np.empty(m), np.empty(m),
                  np.empty(m), np.empty(m), np.empty((m, m)), np.empty(m, np.int64),
                  np.zeros((dof, dof)), np.zeros(dof), np.zeros((dof, dof)), np.zeros(dof))
    return y
