"""Compiled (numba) kernels of the simulated arm: assumed-mode dynamics and RK4 substeps.

These are the fast path. The reference path is :class:`viscoarm.dynamics.flexible.FlexibleModel`
(numpy, matrix form) integrated by the same RK4 rule in plain Python; the tests compare the two.
The kernel writes the equations of :mod:`viscoarm.dynamics.flexible` out explicitly from the packed
constants of ``FlexibleModel.pack()``.

State vector ``x = (z, zd)`` with ``z = (theta1, theta2, delta_1..n)``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _solve_into(A, b, x, L, y):
    """Solve A x = b for small symmetric positive definite A by Cholesky; L, y are work arrays."""
    n = b.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True)
def _accel_into(z, zd, tau0, tau1, c, out, B, rhs, L, y):
    """zdd into ``out`` for joint torques (tau0, tau1) [N m]; B, rhs, L, y are work arrays."""
    n = int(c[0])
    hub1, J2a, m2L1sq, L1, S2 = c[1], c[2], c[3], c[4], c[5]
    th2 = z[1]
    c2 = math.cos(th2)
    s2 = math.sin(th2)
    t1d = zd[0]
    t2d = zd[1]
    if n == 0:
        h = L1 * S2 * s2
        m11 = hub1 + J2a + m2L1sq + 2.0 * L1 * S2 * c2
        m12 = J2a + L1 * S2 * c2
        m22 = J2a
        r1 = tau0 + h * (2.0 * t1d * t2d + t2d * t2d)
        r2 = tau1 - h * t1d * t1d
        det = m11 * m22 - m12 * m12
        out[0] = (m22 * r1 - m12 * r2) / det
        out[1] = (m11 * r2 - m12 * r1) / det
        return
    o = 6
    oM = o + 2 * n
    oK = oM + n * n
    oD = oK + n * n
    vd = 0.0
    vdd = 0.0
    E = 0.0
    Edot = 0.0
    for j in range(n):
        vd += c[o + j] * z[2 + j]
        vdd += c[o + j] * zd[2 + j]
        Mdj = 0.0
        for k in range(n):
            Mdj += c[oM + j * n + k] * z[2 + k]
        y[j] = Mdj                      # y holds M delta temporarily
        E += z[2 + j] * Mdj
        Edot += 2.0 * zd[2 + j] * Mdj
    a = S2 * c2 - vd * s2
    da = -S2 * s2 - vd * c2
    B[0, 0] = hub1 + J2a + m2L1sq + 2.0 * L1 * a + E
    B[0, 1] = J2a + L1 * a + E
    B[1, 0] = B[0, 1]
    B[1, 1] = J2a + E
    adot = da * t2d - vdd * s2
    bd0 = (2.0 * L1 * adot + Edot) * t1d + (L1 * adot + Edot) * t2d
    bd1 = (L1 * adot + Edot) * t1d + Edot * t2d
    q2 = 2.0 * L1 * da * t1d * t1d + 2.0 * L1 * da * t1d * t2d
    for j in range(n):
        vj = c[o + j]
        wj = c[o + n + j]
        B[0, 2 + j] = L1 * c2 * vj + wj
        B[2 + j, 0] = B[0, 2 + j]
        B[1, 2 + j] = wj
        B[2 + j, 1] = wj
        for k in range(n):
            B[2 + j, 2 + k] = c[oM + j * n + k]
        bd0 += -L1 * s2 * t2d * vj * zd[2 + j]
        q2 += -2.0 * L1 * s2 * vj * t1d * zd[2 + j]
    rhs[0] = tau0 - bd0
    rhs[1] = tau1 - (bd1 - 0.5 * q2)
    for j in range(n):
        vj = c[o + j]
        Mdj = y[j]
        g = (-2.0 * L1 * vj * s2 + 2.0 * Mdj) * t1d * t1d \
            + 2.0 * (-L1 * vj * s2 + 2.0 * Mdj) * t1d * t2d + 2.0 * Mdj * t2d * t2d
        kz = 0.0
        dz = 0.0
        for k in range(n):
            kz += c[oK + j * n + k] * z[2 + k]
            dz += c[oD + j * n + k] * zd[2 + k]
        rhs[2 + j] = -(-L1 * s2 * t2d * vj * t1d - 0.5 * g) - kz - dz
    _solve_into(B, rhs, out, L, y)


@njit(cache=True)
def accel(z, zd, tau, c):
    """Generalised accelerations zdd (2+n,) for joint torques ``tau`` (2,) [N m] (after
    friction); ``c`` is ``FlexibleModel.pack()``. Allocating convenience wrapper."""
    dof = 2 + int(c[0])
    out = np.zeros(dof)
    _accel_into(z, zd, tau[0], tau[1], c, out, np.zeros((dof, dof)), np.zeros(dof),
                np.zeros((dof, dof)), np.zeros(dof))
    return out


@njit(cache=True)
def _deriv_into(x, tau_m, fric, c, dof, out, B, rhs, L, y):
    """dx/dt into ``out`` with joint friction tau = tau_m - B qd - Fc tanh(qd / vc);
    fric = (B1, B2, Fc1, Fc2, vc)."""
    t0 = tau_m[0] - fric[0] * x[dof] - fric[2] * math.tanh(x[dof] / fric[4])
    t1 = tau_m[1] - fric[1] * x[dof + 1] - fric[3] * math.tanh(x[dof + 1] / fric[4])
    for i in range(dof):
        out[i] = x[dof + i]
    _accel_into(x[:dof], x[dof:], t0, t1, c, out[dof:], B, rhs, L, y)


@njit(cache=True)
def rk4_inplace(y, tau_m, fric, c, h, nsub, tmp, k1, k2, k3, k4, B, rhs, L, wk, limit):
    """``nsub`` classical RK4 steps of ``h`` [s] on ``y`` in place, workspace given.

    Stops early (returns False) when a state component leaves |x| < ``limit`` (``np.inf``:
    only a non-finite state stops it); the fused loop passes 1e6, since an unstable step
    would otherwise overflow inside the next stages (:func:`_solve_into` then divides by 0)."""
    m = y.shape[0]
    dof = m // 2
    for _ in range(nsub):
        _deriv_into(y, tau_m, fric, c, dof, k1, B, rhs, L, wk)
        for i in range(m):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        _deriv_into(tmp, tau_m, fric, c, dof, k2, B, rhs, L, wk)
        for i in range(m):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        _deriv_into(tmp, tau_m, fric, c, dof, k3, B, rhs, L, wk)
        for i in range(m):
            tmp[i] = y[i] + h * k3[i]
        _deriv_into(tmp, tau_m, fric, c, dof, k4, B, rhs, L, wk)
        ok = True
        for i in range(m):
            y[i] = y[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if not abs(y[i]) < limit:
                ok = False
        if not ok:
            return False
    return True


@njit(cache=True)
def rk4_advance(x, tau_m, fric, c, h, nsub):
    """Advance state ``x`` (2 dof,) by ``nsub`` classical RK4 steps of ``h`` [s] under constant
    motor torque ``tau_m`` (2,) [N m]; returns the new state (``x`` is not modified)."""
    m = x.shape[0]
    dof = m // 2
    y = x.copy()
    rk4_inplace(y, tau_m, fric, c, h, nsub, np.empty(m), np.empty(m), np.empty(m), np.empty(m),
                 np.empty(m), np.zeros((dof, dof)), np.zeros(dof), np.zeros((dof, dof)),
                 np.zeros(dof), np.inf)
    return y


# ----------------------------------------------------------------------------------- one mode
@njit(cache=True, inline="always")
def flex1_accel(th2, dl, t1d, t2d, dld, T0, T1, c):
    """One-mode accelerations (theta1dd, theta2dd, deltadd): the n = 1 case of
    :func:`_accel_into` written with scalars, the same operations in the same order
    (bit for bit, tested), Cholesky of the 3x3 mass matrix inline."""
    hub1, J2a, m2L1sq, L1, S2 = c[1], c[2], c[3], c[4], c[5]
    v, w, M, Kp, Dp = c[6], c[7], c[8], c[9], c[10]
    c2 = math.cos(th2)
    s2 = math.sin(th2)
    vd = v * dl
    vdd = v * dld
    Md = M * dl
    E = dl * Md
    Edot = 2.0 * dld * Md
    a = S2 * c2 - vd * s2
    da = -S2 * s2 - vd * c2
    b00 = hub1 + J2a + m2L1sq + 2.0 * L1 * a + E
    b01 = J2a + L1 * a + E
    b11 = J2a + E
    adot = da * t2d - vdd * s2
    bd0 = (2.0 * L1 * adot + Edot) * t1d + (L1 * adot + Edot) * t2d
    bd1 = (L1 * adot + Edot) * t1d + Edot * t2d
    q2 = 2.0 * L1 * da * t1d * t1d + 2.0 * L1 * da * t1d * t2d
    b02 = L1 * c2 * v + w
    b12 = w
    b22 = M
    bd0 += -L1 * s2 * t2d * v * dld
    q2 += -2.0 * L1 * s2 * v * t1d * dld
    r0 = T0 - bd0
    r1 = T1 - (bd1 - 0.5 * q2)
    g = (-2.0 * L1 * v * s2 + 2.0 * Md) * t1d * t1d \
        + 2.0 * (-L1 * v * s2 + 2.0 * Md) * t1d * t2d + 2.0 * Md * t2d * t2d
    r2 = -(-L1 * s2 * t2d * v * t1d - 0.5 * g) - Kp * dl - Dp * dld
    # Cholesky of the 3x3 SPD matrix (same order as kernels._solve_into)
    l00 = math.sqrt(b00)
    l10 = b01 / l00
    l11 = math.sqrt(b11 - l10 * l10)
    l20 = b02 / l00
    l21 = (b12 - l20 * l10) / l11
    l22 = math.sqrt(b22 - l20 * l20 - l21 * l21)
    y0 = r0 / l00
    y1 = (r1 - l10 * y0) / l11
    y2 = (r2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@njit(cache=True, inline="always")
def flex1_accel_f(th2, dl, w1, w2, wd, T0, T1, fr, c):
    """:func:`flex1_accel` with the joint friction ``fr`` (B1, B2, Fc1, Fc2, v_c) applied to
    the motor torques (T0, T1) [N m] (the same operations as ``kernels._deriv_into``)."""
    return flex1_accel(th2, dl, w1, w2, wd, T0 - fr[0] * w1 - fr[2] * math.tanh(w1 / fr[4]),
                        T1 - fr[1] * w2 - fr[3] * math.tanh(w2 / fr[4]), c)
