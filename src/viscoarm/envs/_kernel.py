"""numba kernels of the reaching task (:mod:`viscoarm.envs.task`): a whole environment step
of N slots in one call (:func:`env_step`: the agent's actions, the tick of
:func:`viscoarm.loop.batch_kernel.tick_slot`, then the observation, reward and episode ends)."""
from __future__ import annotations

from numba import njit, prange

from ..loop.batch_kernel import tick_slot, workspace


@njit(cache=True)
def signals(ST, QT, VOLTS, RQ, RQD, RQDD, skip, q_lo, q_hi, obs_high, error_scale,
            effort_weight, da_range, OBS, REW, TERM, TRUNC):
    """Fill ``OBS`` (N, 10), ``REW`` (N,), ``TERM``, ``TRUNC`` (N,) from the batch state
    ``ST`` (layout of :mod:`viscoarm.loop.batch_kernel`), the true angles ``QT`` and commands
    ``VOLTS`` of the tick, and the references (N, n, 2); ``skip`` (N,) bool: slots that did
    not step (reward 0, no episode end)."""
    N = ST.shape[0]
    n = RQ.shape[1]
    for i in range(N):
        k = int(ST[i, 5])
        kk = k if k < n else n - 1
        q0 = ST[i, 10]
        q1 = ST[i, 11]
        vals = (q0, q1, ST[i, 2], ST[i, 3], RQ[i, kk, 0], RQ[i, kk, 1], RQD[i, kk, 0],
                RQD[i, kk, 1], RQDD[i, kk, 0], RQDD[i, kk, 1])
        for j in range(10):
            x = vals[j]
            h = obs_high[j]
            OBS[i, j] = -h if x < -h else (h if x > h else x)
        if skip[i]:
            REW[i] = 0.0
            TERM[i] = False
            TRUNC[i] = False
            continue
        e0 = RQ[i, kk, 0] - q0
        e1 = RQ[i, kk, 1] - q1
        v0 = VOLTS[i, 0]
        v1 = VOLTS[i, 1]
        REW[i] = -((e0 * e0 + e1 * e1) / (error_scale * error_scale)
                   + effort_weight * (v0 * v0 + v1 * v1) / (da_range * da_range))
        out = (QT[i, 0] < q_lo[0] or QT[i, 0] > q_hi[0] or QT[i, 1] < q_lo[1]
               or QT[i, 1] > q_hi[1])
        term = ST[i, 9] == 1.0 or out
        TERM[i] = term
        TRUNC[i] = (k >= n) and not term


@njit(cache=True)
def _act_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP, UL,
              ST, mode, ACT, act_scale, impedance_range, VOLTS, QT, ws):
    """Slot ``i`` of :func:`env_step`: its action in the mode's units, then its tick."""
    a0 = min(max(float(ACT[i, 0]), -1.0), 1.0)
    a1 = min(max(float(ACT[i, 1]), -1.0), 1.0)
    if mode == 2:
        a0 = impedance_range ** a0
        a1 = impedance_range ** a1
    else:
        a0 = a0 * act_scale
        a1 = a1 * act_scale
    tick_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP,
              UL, ST, mode, a0, a1, VOLTS, QT, ws)


@njit(cache=True)
def env_step(X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP, UL, ST,
             mode, ACT, act_scale, impedance_range, skip, VOLTS, QT, RQDD, q_lo, q_hi, obs_high,
             error_scale, effort_weight, da_range, OBS, REW, TERM, TRUNC):
    """One environment step of every slot not in ``skip``: the actions ``ACT`` (N, 2) clipped
    to [-1, 1] and turned into the mode's units (``act_scale * a`` [V] for ``volts`` and
    ``residual``, ``impedance_range ** a`` for ``impedance``), one tick, then :func:`signals`."""
    ws = workspace(X.shape[1])
    for i in range(X.shape[0]):
        if not skip[i]:
            _act_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS,
                      ZSP, UL, ST, mode, ACT, act_scale, impedance_range, VOLTS, QT, ws)
    signals(ST, QT, VOLTS, RQ, RQD, RQDD, skip, q_lo, q_hi, obs_high, error_scale,
            effort_weight, da_range, OBS, REW, TERM, TRUNC)


@njit(cache=True, parallel=True)
def env_step_threads(X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA, ZS, ZSP, UL,
                     ST, mode, ACT, act_scale, impedance_range, skip, VOLTS, QT, RQDD, q_lo,
                     q_hi, obs_high, error_scale, effort_weight, da_range, OBS, REW, TERM, TRUNC,
                     n_chunks):
    """:func:`env_step` with the slots in ``n_chunks`` contiguous chunks on numba's threads
    (each chunk its own work arrays; a slot's tick reads and writes only its own rows and the
    encoder noise is drawn beforehand, so the result is the same to the bit, tested)."""
    N = X.shape[0]
    for c in prange(n_chunks):
        ws = workspace(X.shape[1])
        for i in range(c * N // n_chunks, (c + 1) * N // n_chunks):
            if not skip[i]:
                _act_slot(i, X, C, FR, FRJ, EQ, NS, CTL, RQ, RQD, PLAN, NO, SB, SA, SPB, SPA,
                          ZS, ZSP, UL, ST, mode, ACT, act_scale, impedance_range, VOLTS, QT, ws)
    signals(ST, QT, VOLTS, RQ, RQD, RQDD, skip, q_lo, q_hi, obs_high, error_scale,
            effort_weight, da_range, OBS, REW, TERM, TRUNC)
