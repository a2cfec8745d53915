"""Validation on excitation the fit never saw: free-run simulation against the measured angles.

The identified preset's simulated arm (:class:`~viscoarm.equipment.simulated.SimulatedArm`,
the same plant ``viscoarm device-sim`` serves) is driven by the logged DA commands, open loop,
in windows of :data:`WINDOW` s: each window starts at the measured state (the filtered angle
and velocity of :mod:`.signals`, and for a flexible link the deflection the measured motion
drives, :func:`~.flexible.modal_response`) and then runs free, with nothing from the
measurement fed back. An integrating plant with friction drifts away from any record over a
long free run (a velocity error of 0.01 rad/s is 0.1 rad after 10 s), so the windows bound
how far it may drift, and every sample of the validation record is simulated once.

The score per joint is the normalised root-mean-square error::

    NRMSE_j = sqrt(sum (q_sim - q_meas)^2) / sqrt(sum (q_meas - q_meas(window start))^2)

over all windows: the error relative to the motion the model had to predict (0: perfect; 1:
no better than standing still).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..equipment.simulated import SimulatedArm
from ..params import Params
from .flexible import modal_response
from .signals import Record, condition

#: Length of each free-run window [s] (assumed: long enough to cover several accelerations and
#: reversals of the excitation, short enough that the drift of an integrating plant stays
#: below its motion).
WINDOW = 2.0


@dataclass
class Validation:
    """Free-run validation result.

    Attributes
    ----------
    nrmse : ndarray, shape (2,)
        Per joint (module docstring) [-].
    rmse : ndarray, shape (2,)
        Root-mean-square angle error per joint [rad].
    n_windows : int
    window : float
        Window length [s].
    t, q_meas, q_sim : ndarray
        The simulated samples [s], measured and simulated angles [rad] (n, 2), for plots.
    """

    nrmse: np.ndarray
    rmse: np.ndarray
    n_windows: int
    window: float
    t: np.ndarray
    q_meas: np.ndarray
    q_sim: np.ndarray

    def to_dict(self) -> dict:
        """JSON-serialisable summary."""
        return {"nrmse": self.nrmse.tolist(), "rmse_rad": self.rmse.tolist(),
                "n_windows": self.n_windows, "window_s": self.window}


def free_run(params: Params, q0, qd0, volts, dt: float, delta0=None, deltad0=None,
             deflections: bool = False, arm: SimulatedArm | None = None):
    """Angles [rad] (m, 2) of the simulated arm of ``params`` started at ``q0`` [rad] with
    velocity ``qd0`` [rad/s] and modal deflections ``delta0`` [m], ``deltad0`` [m/s] (default
    undeflected) and driven open loop by ``volts`` [V] (m, 2), each held for ``dt`` [s]; sample
    ``k`` is the true angle at ``k dt`` (no encoder noise, no quantisation). With
    ``deflections``, also the modal deflections [m] (m, n_modes); ``arm``: a simulated arm of
    ``params`` to reuse (it is reset)."""
    arm = SimulatedArm(params, seed=0) if arm is None else arm
    arm.reset(q0=np.asarray(q0, float))
    dof = arm.dof                                  # the state vector is (z, zd), z = (q, delta)
    arm.x[dof:dof + 2] = np.asarray(qd0, float)
    if dof > 2 and delta0 is not None:
        arm.x[2:dof] = np.asarray(delta0, float)
        arm.x[dof + 2:] = np.asarray(deltad0, float)
    m = volts.shape[0]
    q = np.zeros((m, 2))
    d = np.zeros((m, dof - 2))
    for k in range(m):
        q[k] = arm.x[:2]
        d[k] = arm.x[2:dof]
        arm.write(volts[k])
        arm.wait_until((k + 1) * dt)
    return (q, d) if deflections else q


def simulated_deflections(params: Params, rec: Record, c, *, window: float = 2.5,
                          settle: float = 0.5) -> np.ndarray:
    """Link 2's modal deflections [m] (n, n_modes) over a record, from free runs of ``params``
    driven by the logged commands: windows of ``window`` s started every ``window - settle``
    s at the measured state (``c``, the conditioned record; the starting deflection from
    :func:`~.flexible.modal_response`), of which the first ``settle`` s are dropped (the
    start's error has died out) except in the first window. Driven by the commands, not by
    the measured elbow acceleration, they carry none of the encoder noise."""
    dt = rec.dt
    delta, deltad, _ = modal_response(params.arm, c.q, c.qd, c.qdd, dt)
    # one arm for every window; internal step from the mode rule alone (stable and accurate
    # at mode_step_factor per step), not capped at the plant's 1 ms
    arm = SimulatedArm(params.replace(**{"equipment.max_step": dt,
                                          "equipment.integrator": "rk4"}), seed=0)
    n = rec.n
    out = np.zeros((n, delta.shape[1]))
    w, keep = int(round(window / dt)), int(round((window - settle) / dt))
    start = 1
    k0 = 1
    while k0 < n - 1:
        k1 = min(k0 + w, n)
        i0 = k0 - 1
        _, d = free_run(params, c.q[i0], c.qd[i0], rec.volts[k0:k1], dt, delta[i0], deltad[i0],
                        deflections=True, arm=arm)
        lo = 0 if k0 == start else w - keep
        out[k0 + lo:k1] = d[lo:]
        if k1 == n:
            break
        k0 = k1 - (w - keep)
    return out


def validate(params: Params, records: list[Record], *, window: float = WINDOW) -> Validation:
    """Free-run validation of ``params`` on ``records`` (module docstring).

    Parameters
    ----------
    params : Params
        The identified preset.
    records : list of Record
        Validation records (not used by the fit).
    window : float
        Window length [s].
    """
    ts, qm, qs = [], [], []
    num, den, n_win = np.zeros(2), np.zeros(2), 0
    for rec in records:
        c = condition(rec, lambda v: v)          # filtered start states (commands unused)
        dt = rec.dt
        if params.arm.n_modes > 0:                # the deflections the measured motion drives
            delta, deltad, _ = modal_response(params.arm, c.q, c.qd, c.qdd, dt)
        else:
            delta = deltad = np.zeros((c.q.shape[0], 0))
        w = max(int(round(window / dt)), 2)
        first, last = 40, rec.n - 41          # away from the filter's ends
        for k0 in range(first, last - w + 1, w):
            i0 = k0 - 1                        # conditioned arrays start at tick 1
            q0, qd0 = c.q[i0], c.qd[i0]
            sim = free_run(params, q0, qd0, rec.volts[k0:k0 + w], dt, delta[i0], deltad[i0])
            meas = rec.q[k0:k0 + w]
            num += np.sum((sim - meas) ** 2, axis=0)
            den += np.sum((meas - meas[0]) ** 2, axis=0)
            ts.append(rec.t[k0:k0 + w])
            qm.append(meas)
            qs.append(sim)
            n_win += 1
    if n_win == 0:
        nan = np.full(2, np.nan)
        return Validation(nan, nan, 0, window, np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
    qm_all, qs_all = np.vstack(qm), np.vstack(qs)
    rmse = np.sqrt(np.mean((qs_all - qm_all) ** 2, axis=0))
    return Validation(nrmse=np.sqrt(num / np.maximum(den, 1e-300)), rmse=rmse, n_windows=n_win,
                      window=window, t=np.concatenate(ts), q_meas=qm_all, q_sim=qs_all)

