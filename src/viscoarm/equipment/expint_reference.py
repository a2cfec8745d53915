"""EXP4 in plain numpy: the slow, obvious twin of :mod:`viscoarm.equipment.expint`.

The same method step by step (modal frame, forward-difference modal columns, exact linear flow
with polynomial forcing, Krogstad's ETDRK4-B, defect-based control of the error per step), written
with matrices: the dynamics from :class:`~viscoarm.dynamics.flexible.FlexibleModel` and
:func:`~viscoarm.equipment.chain.friction`, the linear flow as ``scipy.linalg.expm`` of the whole
linear system augmented by the polynomial basis (any number of modes). The step-size rules of
a rejected step and of the friction-band guard (``rejected_step``, ``band_factor``,
``band_cap``) are the compiled module's own functions, called from here: a policy both share,
not dynamics to check twice. The simulated arm's ``backend="reference"`` uses it; the tests
compare it with the compiled kernels.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from . import chain
from .expint import (FD_POSITION, FD_VELOCITY, GROWTH, MAX_ATTEMPTS, SAFETY, SHRINK, band_cap,
                     band_factor, rejected_step)
from .ros2 import BLOWUP


class _Frame:
    """The linear part at the state ``x`` (q-coordinates): ``H`` and ``A`` (r-rows) of
    :mod:`viscoarm.equipment.expint`, and the linear system ``L`` (2 (2 + n), 2 (2 + n)) in the
    r-coordinates."""

    def __init__(self, acc, model, x, acc_x):
        dof, n = model.dof, model.n_modes
        B = model.mass_matrix(x[:dof])
        self.H = -np.linalg.solve(B[:2, :2], B[:2, 2:])                     # (2, n)
        A = np.empty((dof, 2 * n))
        for j in range(n):
            for kind, (off, inc) in enumerate(((0, FD_POSITION), (dof, FD_VELOCITY))):
                d = inc * (1.0 + abs(x[off + 2 + j]))
                xp = x.copy()
                xp[off + 2 + j] += d
                xp[off:off + 2] += self.H[:, j] * d
                A[:, j + kind * n] = (acc(xp) - acc_x) / d
        A[:2] -= self.H @ A[2:]
        self.A = A
        L = np.zeros((2 * dof, 2 * dof))
        L[:dof, dof:] = np.eye(dof)
        L[dof:, 2:dof] = A[:, :n]
        L[dof:, dof + 2:] = A[:, n:]
        self.L = L
        self.n, self.dof = n, dof

    def to_r(self, x):
        dof, H = self.dof, self.H
        xi = x.copy()
        xi[:2] -= H @ x[2:dof]
        xi[dof:dof + 2] -= H @ x[dof + 2:]
        return xi

    def to_q(self, xi):
        dof, H = self.dof, self.H
        x = xi.copy()
        x[:2] += H @ xi[2:dof]
        x[dof:dof + 2] += H @ xi[dof + 2:]
        return x

    def remainder(self, acc, xi):
        """(N(xi) (2 + n,), x (q-coordinates), acc(x))."""
        dof = self.dof
        x = self.to_q(xi)
        a = acc(x)
        at = np.concatenate([a[:2] - self.H @ a[2:], a[2:]])
        y = np.concatenate([xi[2:dof], xi[dof + 2:]])
        return at - self.A @ y, x, a

    def flow(self, xi0, t, W):
        """Exact solution at ``t`` of the linear part from ``xi0`` with the forcing
        ``sum_k W[k] s^k / k!`` on the acceleration rows: ``expm`` of the system augmented by
        the basis ``s^k / k!``."""
        dof, K = self.dof, len(W)
        m = 2 * dof
        Z = np.zeros((m + K, m + K))
        Z[:m, :m] = self.L
        for k, w in enumerate(W):
            Z[dof:m, m + k] = w
        Z[m + 1:, m:-1] = np.eye(K - 1)
        u0 = np.concatenate([xi0, [1.0], np.zeros(K - 1)])
        return (expm(t * Z) @ u0)[:m]


def exp4_reference(model, params, x, tau_m, span, tol, hmax, h0):
    """Advance ``x`` by ``span`` [s] under the held motor torque ``tau_m`` [N m] with EXP4 in
    numpy; returns ``(new state, ok, attempts, accepted)`` like
    :func:`viscoarm.equipment.expint.exp4_advance`.

    Parameters
    ----------
    model : FlexibleModel
        The arm (n_modes >= 1).
    params : Params
        For the joint friction (:func:`viscoarm.equipment.chain.friction`).
    x : ndarray (2 (2 + n),)
        State (z, zd) [rad, m, rad/s, m/s].
    tol, hmax, h0 : float
        Error per step [rad/s], largest and first step [s].
    """
    dof = model.dof

    def acc(state):
        zd = state[dof:]
        return model.forward(state[:dof], zd, tau_m - chain.friction(zd[:2], params))

    y = np.asarray(x, float).copy()
    acc_y = acc(y)
    t, h = 0.0, min(h0, hmax, span)
    attempts = accepted = 0
    fc, vc = np.asarray(params.equipment.coulomb, float), params.equipment.coulomb_velocity
    while t < span:
        F = _Frame(acc, model, y, acc_y)
        xi0 = F.to_r(y)
        ydm = np.concatenate([xi0[2:dof], xi0[dof + 2:]])
        Nx = np.concatenate([acc_y[:2] - F.H @ acc_y[2:], acc_y[2:]]) - F.A @ ydm
        while True:
            attempts += 1
            if attempts > MAX_ATTEMPTS:
                return y, False, attempts, accepted
            last = t + 1.1 * h >= span
            if last:
                h = span - t
            Na = F.remainder(acc, F.flow(xi0, h / 2, [Nx]))[0]
            Nb = F.remainder(acc, F.flow(xi0, h / 2, [Nx, 4 * (Na - Nx) / h]))[0]
            Nc = F.remainder(acc, F.flow(xi0, h, [Nx, 2 * (Nb - Nx) / h]))[0]
            W = [Nx, (-3 * Nx + 2 * Na + 2 * Nb - Nc) / h, 4 * (Nx - Na - Nb + Nc) / h**2]
            N5, x1, acc1 = F.remainder(acc, F.flow(xi0, h, W))
            sq = 2 * h / 3                      # defect s (k1 + k2 s) through 2h/3 and h
            uq = (W[0] + W[1] * sq + W[2] * sq**2 / 2
                  - F.remainder(acc, F.flow(xi0, sq, W))[0]) / sq
            k2 = ((Nc - N5) / h - uq) / (h - sq)
            err = F.flow(np.zeros(2 * dof), h, [np.zeros(dof), uq - k2 * sq, 2 * k2])
            err_qd = err[dof:dof + 2] + F.H @ err[dof + 2:]
            e = float(np.max(np.abs(err_qd))) / tol
            # the friction-band guard: the compiled kernels' own rule (a policy, not dynamics)
            g = min(band_factor(y[dof + i], x1[dof + i], fc[i], vc) for i in range(2))
            if g < 1.0 or not e <= 1.0:       # a step over the friction band, or too large
                h = rejected_step(h, e, g)
                if h < 1e-12 * span:
                    return y, False, attempts, accepted
                continue
            w_prev = y[dof:dof + 2]
            y, acc_y = x1, acc1
            accepted += 1
            t = span if last else t + h
            fac = GROWTH if e == 0.0 else min(GROWTH, max(SHRINK, SAFETY * e**-0.25))
            h_next = min(h * fac, hmax)
            for i in range(2):
                h_next = band_cap(y[dof + i], w_prev[i], h, h_next, fc[i], vc)
            h = h_next
            break
        if not np.all(np.abs(y) < BLOWUP):
            return y, False, attempts, accepted
    return y, True, attempts, accepted
