"""A tight reference for the rigid arm: scipy ``solve_ivp`` (DOP853, rtol 1e-10) on held torques.

Used by the MuJoCo benchmark to give the error of each integrator against the same truth: the
motor torque of every tick (zero-order held over the tick, as the drive chain holds it) is
replayed from the run's initial state through ``M(q) qdd + c(q, qd) = tau - B qd - Fc tanh(qd/vc)``
(:mod:`viscoarm.dynamics.rigid`, :func:`viscoarm.equipment.chain.friction`), restarting the
integrator at every tick boundary (the torque jumps there).

:func:`refined_replay` is the tight reference of the flexible arm (benchmark 1): an explicit
solver on the 3.3 kHz free-joint mode of the paper arm needs ~4e5 steps per 6 s run (too slow in
Python with ``solve_ivp``), so it replays the held torques through the compiled RK4 kernel at a
fraction of SimulatedArm's own substep; its error, estimated by halving the substep again, is
reported beside it.
"""
from __future__ import annotations

import math
import numbers

import numpy as np
from scipy.integrate import solve_ivp

from ..equipment.kernels import rk4_advance
from ..loop import _kernel as K
from ..loop.fused import pack_plant
from ..errors import ParameterError
from ..params import Params


def _rhs_factory(params: Params, tau_m):
    """Scalar right-hand side of the rigid arm with joint friction (same model as the
    SimulatedArm with n_modes = 0, written out for speed)."""
    a, eq = params.arm, params.equipment
    hub1, J2a, m2L1sq, L1, S2 = a.hub1, a.J2_axis, a.m2_total * a.L1**2, a.L1, a.S2
    B1, B2 = a.B1, a.B2
    F1, F2 = eq.coulomb
    vc = eq.coulomb_velocity
    T0, T1 = float(tau_m[0]), float(tau_m[1])

    def f(_t, x):
        th2, w1, w2 = x[1], x[2], x[3]
        c2, s2 = math.cos(th2), math.sin(th2)
        h = L1 * S2 * s2
        m11 = hub1 + J2a + m2L1sq + 2.0 * L1 * S2 * c2
        m12 = J2a + L1 * S2 * c2
        m22 = J2a
        r1 = T0 - B1 * w1 - F1 * math.tanh(w1 / vc) + h * (2.0 * w1 * w2 + w2 * w2)
        r2 = T1 - B2 * w2 - F2 * math.tanh(w2 / vc) - h * w1 * w1
        det = m11 * m22 - m12 * m12
        return [w1, w2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det]
    return f


def tight_reference(params: Params, q0, tau, dt: float, *, rtol: float = 1e-10,
                    atol: float = 1e-12) -> np.ndarray:
    """Angles [rad] (n, 2) at the start of every tick for the held torques ``tau`` [N m] (n, 2).

    Row k is the state at t = k dt (row 0 = ``q0``), the same sampling as ``Run.q_true``.
    """
    tau = np.asarray(tau, float)
    n = tau.shape[0]
    x = np.array([q0[0], q0[1], 0.0, 0.0], float)
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = x[:2]
        if k == n - 1:
            break
        sol = solve_ivp(_rhs_factory(params, tau[k]), (k * dt, (k + 1) * dt), x, method="DOP853",
                        rtol=rtol, atol=atol)
        x = sol.y[:, -1]
    return out


def refined_replay(params: Params, q0, tau, dt: float, *, n_modes: int | None = None,
                   refine: int = 4) -> np.ndarray:
    """Angles [rad] (n, 2) at the start of every tick for the held torques ``tau`` [N m] (n, 2),
    by classical RK4 at ``1 / refine`` of SimulatedArm's substep (rigid or flexible arm, friction
    included; the same model as the simulated arm, the drive chain left out).

    Row k is the state at t = k dt, the sampling of ``Run.q_true``. With ``refine = 1`` this is
    the arm the reference path integrates (equal to ``Run.q_true`` of an RK4 run to rounding).
    """
    if isinstance(refine, bool) or not isinstance(refine, numbers.Integral) or refine < 1:
        raise ParameterError(f"refine: expected an integer >= 1, got {refine!r}")
    refine = int(refine)
    pl = pack_plant(params, n_modes=n_modes, dt=dt, integrator="rk4")
    tau = np.ascontiguousarray(tau, float)
    n = tau.shape[0]
    ns = int(pl.nsub(1, dt)[0]) * refine
    h = dt / ns
    y = np.zeros(2 * pl.dof)
    y[:2] = q0
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = y[:2]
        if k == n - 1:
            break
        if pl.dof == 3:      # scalar kernel: the numbers of rk4_advance bit for bit, faster
            K._rk4_flex1_inplace(y, tau[k].copy(), pl.fric, pl.consts, h, ns)
        else:
            y = rk4_advance(y, tau[k].copy(), pl.fric, pl.consts, h, ns)
    return out


def exp4_replay(params: Params, q0, tau, dt: float, *, n_modes: int | None = None,
                tol: float | None = None) -> tuple[np.ndarray, int]:
    """Angles [rad] (n, 2) at the start of every tick for the held torques ``tau`` [N m] (n, 2)
    from the joint angles ``q0`` [rad] (2,) at rest, ticks of ``dt`` [s], by EXP4
    (:mod:`viscoarm.equipment.expint`) at the error per step ``tol`` [rad/s] (default: the
    preset's ``exp_tolerance``), and its step attempts.

    The same calls as the fused loop makes (one per tick over ``(k + 1) dt - k dt``): at the
    preset's tolerance the angles equal ``Run.q_true`` of the EXP4 run that held ``tau``
    (tested); at another, the error of that tolerance on the same torques. Rows after a tick
    EXP4 could not finish are NaN.
    """
    from ..equipment.expint import exp4_flex1_inplace, exp4_inplace
    pl = pack_plant(params, n_modes=n_modes, dt=dt, integrator="exp4")
    if pl.dof < 3:
        raise ParameterError(f"n_modes: expected a flexible arm (>= 1 mode), got {pl.dof - 2}")
    tol = float(pl.eqp[25] if tol is None else tol)
    hmax, h0 = float(pl.eqp[26]), float(pl.eqp[27])
    kernel = exp4_flex1_inplace if pl.dof == 3 else exp4_inplace
    tau = np.ascontiguousarray(tau, float)
    n = tau.shape[0]
    y = np.zeros(2 * pl.dof)
    y[:2] = q0
    stats = np.zeros(2)
    out = np.full((n, 2), np.nan)
    for k in range(n):
        out[k] = y[:2]
        if k == n - 1:
            break
        if not kernel(y, tau[k].copy(), pl.fric, pl.consts, (k + 1) * dt - k * dt, tol, hmax,
                      h0, stats):
            break
    return out, int(stats[0])
