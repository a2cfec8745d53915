"""Encoder noise: the standard deviation of the edge noise [counts] before quantisation.

At rest with zero command the true angle is constant, and each reading is
``round(x + n_k)`` counts with ``n_k ~ N(0, sigma^2)``. The estimate is the maximum-likelihood
``(x, sigma)`` of the quantised Gaussian, ``P(c) = Phi((c + 1/2 - x) / sigma) -
Phi((c - 1/2 - x) / sigma)``, over every rest window of at least :data:`MIN_REST` s (zero
command, counts within a few counts), with its standard error from the observed information.
When every reading of the rest is the same count, sigma is below resolution: the estimate is
0 and the result says so (with the largest sigma for which that happens with 5 % probability).

Without rest windows (a user's log of motion only) the noise is estimated from the motion:
the counts minus a smooth version (the low-pass of :mod:`.signals` at :data:`MOTION_CUTOFF`),
``sigma^2 = var - 1/12`` (Sheppard's correction for the quantisation). What the smooth
version misses of the motion adds to it: an upper bound, reported as such.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.signal import sosfiltfilt
from scipy.special import ndtr, ndtri

from .signals import Record, lowpass

#: Shortest rest window used [s] (assumed: 50 readings at 100 Hz).
MIN_REST = 0.5
#: Largest spread of the counts in a rest window [counts] (assumed: a window that moves more
#: is motion, not noise).
MAX_REST_SPREAD = 8
#: Low-pass cut-off of the smooth version in the estimate from motion [Hz] (assumed).
MOTION_CUTOFF = 15.0


@dataclass(frozen=True)
class NoiseEstimate:
    """Encoder noise per joint.

    Attributes
    ----------
    std : ndarray, shape (2,)
        Noise standard deviation [counts] (0: below resolution).
    std_error : ndarray, shape (2,)
        Its standard error [counts] (NaN when not resolved).
    method : str
        ``"rest"`` (maximum likelihood at rest) or ``"motion"`` (an upper bound from motion).
    n_readings : int
        Readings used.
    notes : tuple of str
        What the estimate cannot say, per joint.
    """

    std: np.ndarray
    std_error: np.ndarray
    method: str
    n_readings: int
    notes: tuple = ()


def rest_windows(rec: Record, min_rest: float = MIN_REST) -> list[slice]:
    """Runs of ticks with zero command on both joints and counts within
    :data:`MAX_REST_SPREAD` of each other (the first tick after a command change is left out:
    the arm may still coast)."""
    zero = np.all(rec.volts == 0.0, axis=1)
    n_min = max(int(round(min_rest / rec.dt)), 2)
    out, k = [], 0
    while k < rec.n:
        if not zero[k]:
            k += 1
            continue
        j = k
        while j < rec.n and zero[j]:
            j += 1
        start = k + 1                          # the reading after the first zero command
        if j - start >= n_min:
            c = rec.counts[start:j]
            if np.all(c.max(0) - c.min(0) <= MAX_REST_SPREAD):
                out.append(slice(start, j))
        k = j
    return out


def _negloglik(params, counts):
    x, log_s = params
    s = np.exp(log_s)
    p = ndtr((counts + 0.5 - x) / s) - ndtr((counts - 0.5 - x) / s)
    return -np.sum(np.log(np.maximum(p, 1e-300)))


def quantised_gaussian_mle(windows: list[np.ndarray]) -> tuple[float, float]:
    """Maximum-likelihood sigma [counts] and its standard error of quantised readings of
    constant values (one unknown value per window)."""
    # sigma is shared, one x per window: profile over sigma with each window's x optimised
    def profile(log_s):
        total = 0.0
        for c in windows:
            med = float(np.median(c))
            res = minimize(lambda x: _negloglik((x[0], log_s), c), [med], method="Nelder-Mead",
                           options={"xatol": 1e-6, "fatol": 1e-9})
            total += res.fun
        return total
    grid = np.linspace(np.log(0.05), np.log(5.0), 41)
    vals = np.array([profile(g) for g in grid])
    i = int(np.argmin(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(profile, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
    ls_hat = float(res.x)
    h = 1e-3
    curv = (profile(ls_hat + h) - 2 * profile(ls_hat) + profile(ls_hat - h)) / h**2
    s_hat = float(np.exp(ls_hat))
    se_log = 1.0 / np.sqrt(curv) if curv > 0 else np.nan
    return s_hat, s_hat * se_log


def estimate_encoder_noise(records: list[Record]) -> NoiseEstimate:
    """Encoder noise of each joint from the rest windows of ``records`` (module docstring),
    or from the motion when there are none."""
    wins = [(r, w) for r in records for w in rest_windows(r)]
    if wins:
        std, se, notes = np.zeros(2), np.full(2, np.nan), []
        n = sum(w.stop - w.start for _, w in wins)
        for j in range(2):
            data = [r.counts[w, j].astype(float) for r, w in wins]
            if all(np.all(c == c[0]) for c in data):
                # P(all equal | sigma) >= 5 % at the most favourable offset x = count
                n_j = sum(len(c) for c in data)
                p_one = 0.05 ** (1.0 / n_j)             # P(|n| < 1/2) needed per reading
                bound = 0.5 / ndtri(0.5 + p_one / 2.0)
                notes.append(f"joint {j + 1}: every reading at rest was the same count: the "
                             f"noise is below the encoder's resolution (under {bound:.2f} counts "
                             "at 95 %)")
                continue
            std[j], se[j] = quantised_gaussian_mle(data)
        return NoiseEstimate(std=std, std_error=se, method="rest", n_readings=int(n),
                             notes=tuple(notes))
    parts = []
    for r in records:
        if r.n < 30:
            continue
        sos = lowpass(MOTION_CUTOFF, r.dt)
        smooth = sosfiltfilt(sos, r.counts.astype(float), axis=0)
        parts.append((r.counts - smooth)[10:-10])
    resid = np.vstack(parts) if parts else np.zeros((0, 2))
    var = resid.var(axis=0) if resid.size else np.full(2, np.nan)
    std = np.sqrt(np.maximum(var - 1.0 / 12.0, 0.0))
    n = resid.shape[0]
    se = std / np.sqrt(2.0 * max(n, 1) / 10.0)      # ~10 correlated readings per independent one
    return NoiseEstimate(std=std, std_error=se, method="motion", n_readings=int(n),
                         notes=("no rest at zero command in the logs: the noise is estimated "
                                "from the motion and is an upper bound",))
