"""Zero-phase (offline) state estimates for training the residual feedforward.

The residual learner's target is ``v_applied - v_mech(q, qd, qdd)`` at the measured state
(:mod:`viscoarm.learning.residual`), so it needs the measured acceleration. The paper's
processing (:func:`viscoarm.learning.dataset.dataset_from_arrays`) is causal: backward
differences through RC filters, as a controller would have to compute them. On PD training
runs of the default arm its accelerations are off by 1.5 / 2.2 rad/s^2 rms against the true
motion (true rms 0.48 / 0.89 rad/s^2) and the mechanical-model voltage computed from them by
0.43 / 0.80 V rms, more than the residual it is meant to reveal (the dead zone is 0.2 V).

Training data is processed after the run, so nothing forces a causal filter: here the measured
angles are smoothed and differentiated by a Savitzky-Golay filter (a local cubic fitted over a
centred window, no phase lag; Savitzky & Golay 1964, Anal Chem 36:1627), which brings the
mechanical-model voltage error to 0.014 / 0.12 V rms on the same runs (window 0.25 s). The
learner is deployed on the reference, which has exact derivatives, so this changes only how
well the targets are measured.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from ..errors import ParameterError

#: Savitzky-Golay window [s] of the zero-phase derivatives. Assumed: 0.25 s (25 ticks at 100
#: Hz) averages the encoder quantisation (3.8e-4 / 1.5e-3 rad per count) down to the numbers of
#: the module docstring and is a quarter of the shortest reach of the excitation set, so the
#: smoothing does not flatten the movement itself (0.15 s: errors 2-3x larger on link 1).
ZERO_PHASE_WINDOW = 0.25
#: Polynomial order of the filter (cubic: exact for a cubic in time over the window).
ZERO_PHASE_ORDER = 3


def window_ticks(window: float, dt: float) -> int:
    """The filter length in samples: ``window / dt`` rounded to the nearest odd integer >= 5."""
    if not (math.isfinite(window) and window > 0 and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"window: expected a positive time [s] and sample time, got "
                             f"{window!r}, {dt!r}")
    n = int(round(window / dt))
    n += 1 - n % 2
    return max(n, 5)


def zero_phase_states(q, dt: float, *, window: float = ZERO_PHASE_WINDOW,
                      order: int = ZERO_PHASE_ORDER):
    """Smoothed angles and their first two derivatives, no phase lag.

    Parameters
    ----------
    q : array_like, shape (n, 2)
        Measured angles [rad] every ``dt``.
    dt : float
        Sample time [s].
    window : float
        Filter window [s] (:data:`ZERO_PHASE_WINDOW`).
    order : int
        Polynomial order (< window length).

    Returns
    -------
    q_s, qd, qdd : ndarray, shape (n, 2)
        [rad], [rad/s], [rad/s^2]. A run shorter than the window uses a window of its own
        length (odd), at least ``order + 2`` samples.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ParameterError(f"q: expected an array of shape (n, 2) [rad], got {q.shape}")
    n = window_ticks(window, dt)
    if n > q.shape[0]:
        n = q.shape[0] - (1 - q.shape[0] % 2)
    if n < order + 2:
        raise ParameterError(f"q: expected at least {order + 2} samples for the zero-phase "
                             f"derivatives, got {q.shape[0]}")
    kw = dict(window_length=n, polyorder=order, axis=0, mode="interp")
    return (savgol_filter(q, **kw), savgol_filter(q, deriv=1, delta=dt, **kw),
            savgol_filter(q, deriv=2, delta=dt, **kw))


def zero_phase_dataset(t, q, volts, *, window: float = ZERO_PHASE_WINDOW, keep_every: int = 1,
                       meta: dict | None = None):
    """A training :class:`~viscoarm.learning.dataset.Dataset` with zero-phase derivatives.

    Parameters
    ----------
    t : array_like, shape (n,)
        Tick times [s], uniform.
    q : array_like, shape (n, 2)
        Measured angles [rad].
    volts : array_like, shape (n, 2)
        Voltage applied to each motor driver [V].
    window : float
        Savitzky-Golay window [s].
    keep_every : int
        Keep every ``keep_every``-th row after processing (>= 1): consecutive ticks of a
        smoothed run carry nearly the same information and the SVR's fit cost grows about
        with the square of the rows.
    meta : dict, optional
        Metadata; the processing is recorded under ``meta["processing"]``.

    Returns
    -------
    Dataset
    """
    from .dataset import Dataset, _uniform_dt

    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ParameterError(f"t: expected at least 2 times [s], got shape {t.shape}")
    if not (isinstance(keep_every, (int, np.integer)) and keep_every >= 1):
        raise ParameterError(f"keep_every: expected an integer >= 1, got {keep_every!r}")
    dt = _uniform_dt(t)
    q_s, qd, qdd = zero_phase_states(q, dt, window=window)
    sel = slice(None, None, int(keep_every))
    info = dict(meta or {})
    info["processing"] = {"sample_time": dt, "derivatives": "zero-phase",
                          "filter": f"Savitzky-Golay, order {ZERO_PHASE_ORDER}, window "
                                    f"{window_ticks(window, dt)} samples ({window:g} s)",
                          "keep_every": int(keep_every)}
    return Dataset(t=t[sel], q=q_s[sel], qd=qd[sel], qdd=qdd[sel],
                   volts=np.asarray(volts, dtype=float)[sel], meta=info)
