"""numba kernels of :mod:`viscoarm.loop.batch`: N closed loops advanced one tick per call.

The arithmetic of one tick is that of :func:`viscoarm.loop._kernel.closed_loop` (read, velocity
estimator, 2x2 feedback, planned feedforward, operator loop, clip, drive chain, integrator), in
the same order, split where an agent acts: :func:`first_read` is the read of tick 0;
:func:`tick_slot` computes the command of tick k of one slot (with the agent's action), lets
the arm run to (k + 1) dt and reads tick k + 1; :func:`tick_many` does it for every slot. A slot
run for n ticks with a zero residual gives the numbers of ``closed_loop`` bit for bit (tests).
Public so that other compiled code (the environments' step, :mod:`viscoarm.envs`) can call
:func:`tick_slot` inside its own loop.

Per-slot state ``st`` (float64, 14): [0:2] estimator's previous angle, [2:4] estimator output
[rad/s], [4] device time [s], [5] tick k, [6:8] motor torque held [N m], [8] status bits,
[9] flag (0 ok, 1 blown-up state: the slot no longer advances), [10:12] measured angle of tick
k [rad], [12:14] the operator's reference posture q0 [rad]. Modes: 0 ``volts`` (the action is the command [V]), 1 ``residual`` (added to the
controller's command before its clip [V]), 2 ``impedance`` (factors on R and D).
"""
from __future__ import annotations


import numpy as np
from numba import njit

from ..equipment.ros2 import BLOWUP
from ._kernel import _clip, _write, advance, operator_volts

MODE_CODES = {"volts": 0, "residual": 1, "impedance": 2}
STATE_SIZE = 14


@njit(cache=True)
def _read(i, y, eqp, noise, ctl, st):
    """Encoder read of slot ``i`` at its tick st[5] and the velocity estimator update."""
    k = int(st[i, 5])
    two_pi = 2.0 * np.pi
    cpr0, cpr1 = eqp[19], eqp[20]
    cnt0 = np.rint(y[0] * cpr0 / two_pi + noise[k, 0])
    cnt1 = np.rint(y[1] * cpr1 / two_pi + noise[k, 1])
    q0m = two_pi * cnt0 / cpr0
    q1m = two_pi * cnt1 / cpr1
    a_rc, dt_est = ctl[10], ctl[11]
    xd0 = (q0m - st[i, 0]) / dt_est
    xd1 = (q1m - st[i, 1]) / dt_est
    st[i, 2] = st[i, 2] + a_rc * (xd0 - st[i, 2])
    st[i, 3] = st[i, 3] + a_rc * (xd1 - st[i, 3])
    st[i, 0] = q0m
    st[i, 1] = q1m
    st[i, 10] = q0m
    st[i, 11] = q1m


@njit(cache=True)
def first_read(i, X, EQ, NO, CTL, ST):
    """The read of tick 0 of slot ``i`` (after its state was placed at rest)."""
    _read(i, X[i], EQ[i], NO[i], CTL[i], ST)


@njit(cache=True)
def first_read_many(slots, X, EQ, NO, CTL, ST):
    """:func:`first_read` of every slot in ``slots``."""
    for i in slots:
        _read(i, X[i], EQ[i], NO[i], CTL[i], ST)


@njit(cache=True)
def workspace(m):
    """Work arrays of :func:`tick_slot` for a state of size ``m`` (= 2 dof)."""
    dof = m // 2
    return (np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty((m, m)),
            np.empty(m, np.int64), np.zeros((dof, dof)), np.zeros((dof, dof)), np.zeros(dof),
            np.zeros(dof), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))


@njit(cache=True)
def tick_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP, UL,
              ST, mode, a0, a1, VOLTS, QT, ws):
    """Advance slot ``i`` by one tick under the action ``(a0, a1)`` in ``mode`` (module
    docstring) if its flag is 0 and its reference is not used up; ``ws`` from
    :func:`workspace`. The command goes to ``VOLTS[i]`` [V], the true angle after the tick to
    ``QT[i]`` [rad]."""
    tmp, k1, k2, k3, k4, W, piv, B, L, rhs, wk, tau_m, s_y, sp_out, stats = ws
    m = X.shape[1]
    dof = m // 2
    n = RQ.shape[1]
    k = int(ST[i, 5])
    if ST[i, 9] != 0.0 or k >= n:
        VOLTS[i, 0] = 0.0
        VOLTS[i, 1] = 0.0
        QT[i, 0] = X[i, 0]
        QT[i, 1] = X[i, 1]
        return
    y = X[i]
    c = C[i]
    eqp = EQ[i]
    ctl = CTL[i]
    zS = ZS[i]
    zSP = ZSP[i]
    q0m = ST[i, 10]
    q1m = ST[i, 11]
    ye0 = ST[i, 2]
    ye1 = ST[i, 3]
    sr = 1.0
    sd = 1.0
    if mode == 2:
        sr = a0
        sd = a1
    # ---- controller (closed_loop's arithmetic, R and D scaled in impedance mode) ----
    e0 = RQ[i, k, 0] - q0m
    e1 = RQ[i, k, 1] - q1m
    ed0 = RQD[i, k, 0] - ye0
    ed1 = RQD[i, k, 1] - ye1
    if mode == 2:
        tc0 = (e0 * (sr * ctl[0]) + e1 * (sr * ctl[1])) + (ed0 * (sd * ctl[4])
                                                         + ed1 * (sd * ctl[5]))
        tc1 = (e0 * (sr * ctl[2]) + e1 * (sr * ctl[3])) + (ed0 * (sd * ctl[6])
                                                         + ed1 * (sd * ctl[7]))
    else:
        tc0 = (e0 * ctl[0] + e1 * ctl[1]) + (ed0 * ctl[4] + ed1 * ctl[5])
        tc1 = (e0 * ctl[2] + e1 * ctl[3]) + (ed0 * ctl[6] + ed1 * ctl[7])
    g0 = ctl[8]
    g1 = ctl[9]
    vc0 = tc0 / g0
    vc1 = tc1 / g1
    vf0 = PLAN[i, k, 0]
    vf1 = PLAN[i, k, 1]
    vo0 = 0.0
    vo1 = 0.0
    op = int(ctl[14])
    kk = ctl[15]
    if op != 0:
        vo0, vo1 = operator_volts(op, kk, tc0 + vf0 * g0, tc1 + vf1 * g1, g0, g1, SB[i], SA[i],
                                  zS, q0m - ST[i, 12], q1m - ST[i, 13], s_y, SPB[i], SPA[i],
                                  zSP, UL[i, 0], UL[i, 1], sp_out)
    if mode == 0:
        v0 = a0
        v1 = a1
    elif mode == 1:
        v0 = _clip(vc0 + vf0 + vo0 + a0, -ctl[12], ctl[12])
        v1 = _clip(vc1 + vf1 + vo1 + a1, -ctl[13], ctl[13])
    else:
        v0 = _clip(vc0 + vf0 + vo0, -ctl[12], ctl[12])
        v1 = _clip(vc1 + vf1 + vo1, -ctl[13], ctl[13])
    VOLTS[i, 0] = v0
    VOLTS[i, 1] = v1
    # ---- write, let the arm run to (k + 1) dt ----
    st = _write(v0, v1, eqp, tau_m)
    ST[i, 6] = tau_m[0]
    ST[i, 7] = tau_m[1]
    ST[i, 8] = st
    dt = eqp[22]
    integ = int(eqp[24])
    t_next = (k + 1) * dt
    span = t_next - ST[i, 4]
    if span > 1e-12:
        advance(y, tau_m, FR[i], FRJ[i], c, span, NS[i, k], eqp, integ, dof, tmp, k1, k2, k3,
                k4, B, rhs, L, wk, W, piv, stats)
        ST[i, 4] = t_next
    bad = False
    for j in range(m):
        if not (abs(y[j]) < BLOWUP):
            bad = True
    ST[i, 5] = k + 1
    QT[i, 0] = y[0]
    QT[i, 1] = y[1]
    if bad:
        ST[i, 9] = 1.0
        return
    _read(i, y, eqp, NO[i], ctl, ST)


@njit(cache=True)
def tick_many(X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP, UL,
              ST, mode, ACT, VOLTS, QT):
    """:func:`tick_slot` of every slot under the actions ``ACT`` (N, 2) in ``mode``."""
    ws = workspace(X.shape[1])
    for i in range(X.shape[0]):
        tick_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP,
                  UL, ST, mode, ACT[i, 0], ACT[i, 1], VOLTS, QT, ws)
