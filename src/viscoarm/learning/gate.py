"""Out-of-distribution gate of a learned feedforward: trust the correction only near the data.

An RBF support vector regression is an interpolator: near its training inputs it returns what it
learned, away from them a sum of kernel tails and the intercept that nothing in the data
supports. The gate measures how much training data supports an input and shrinks the learned
output smoothly to zero where the support is thin; for the residual learner that leaves the
mechanical model (the base), for the paper's learner no feedforward.

The measure (per link, in the learner's standardised feature space ``z``)
--------------------------------------------------------------------------
The kernel density of the training inputs ``z_i`` (Gaussian kernel, bandwidth ``h``)::

    rho(z) = sum_i exp(-||z - z_i||^2 / (2 h^2))        [effective number of training samples]

and the gate, a smooth step of ``log rho`` between two levels::

    g(z) = smoothstep((ln rho(z) - ln rho_lo) / (ln rho_hi - ln rho_lo)),
    smoothstep(s) = 3 s^2 - 2 s^3 on [0, 1] (0 below, 1 above; C1-continuous)

- ``rho_hi`` is the ``quantile`` (default 0.01) of ``rho`` over the training inputs themselves:
  the learner is fully trusted wherever the data is at least as dense as around 99 % of its own
  training samples. Assumed: a level set by the data, not by its size or units, so it means the
  same for a 600-sample dataset and a 4000-sample one.
- ``rho_lo = rho_hi / ratio`` (default ratio 20): below it the correction is off. Assumed: with
  the Gaussian kernel a factor 20 in density is about 2.4 bandwidths of extra distance from a
  line of samples, so the correction fades out over a few bandwidths, not at a cliff.
- ``h`` (default ``"scott"``): Scott's rule for standardised data, ``h = n^(-1/(F + 4))``
  (Scott 1992, Multivariate Density Estimation, eq. 6.42, sigma = 1 after standardisation).

Why a density and not a distance: one stray training sample (a noise spike) would make a
nearest-neighbour distance small; the density counts how many samples agree. Why not a
predictive variance: it needs the inverse of the n x n kernel matrix per evaluation; the
density is one kernel sum, the same cost as the SVR itself, and runs in the compiled fast path
(:mod:`viscoarm.learning.fast`) equal to :func:`gate_values` here (tested).

Per movement (``scope = "movement"``, the default of the feedforward adapters): a feedforward
plans the whole reference (``plan(traj)``), and its correction of one movement works as a whole:
the compensation of the acceleration phase expects the one of the deceleration phase. Applied
only on the supported part of a movement it can be worse than none (measured on the tuning set
of the generalisation study: fast reaches whose peak speed lies outside the training data). So
``plan`` applies to every movement (a stretch of the reference between rests,
:func:`movements`) the smallest gate along it; ``scope = "point"`` uses the pointwise gate.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

GATES = ("none", "density")
SCOPES = ("movement", "point")
#: Defaults of the gate (see the module docstring; assumed).
GATE_QUANTILE = 0.01
GATE_RATIO = 20.0
GATE_BANDWIDTH = "scott"
#: The reference is at rest where every joint's speed is at most this [rad/s] and its
#: acceleration at most this [rad/s^2] (assumed: 1e-3 rad/s is about a count of link 1's encoder
#: per 0.4 s; a rest between movements of a minimum-jerk reach is exactly zero).
REST_SPEED = 1e-3
REST_ACCEL = 1e-2

_CHUNK = 256


def smoothstep(s) -> np.ndarray:
    """``3 s^2 - 2 s^3`` of ``s`` clipped to [0, 1] (0 -> 0, 1 -> 1, zero slope at both)."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def scott_bandwidth(n: int, n_features: int) -> float:
    """Scott's rule for standardised data, ``n^(-1/(F + 4))`` [standardised units]."""
    return float(n) ** (-1.0 / (n_features + 4))


def density(Z, centres, bandwidth: float) -> np.ndarray:
    """Kernel density ``rho(z) = sum_i exp(-||z - c_i||^2 / (2 h^2))`` at the rows of ``Z``.

    Parameters
    ----------
    Z : ndarray, shape (n, F)
        Query points [standardised features].
    centres : ndarray, shape (m, F)
        Training inputs [standardised features].
    bandwidth : float
        ``h`` [standardised units].

    Returns
    -------
    ndarray, shape (n,)
        Effective number of training samples near each query [-].
    """
    Z = np.asarray(Z, dtype=float)
    C = np.asarray(centres, dtype=float)
    out = np.empty(Z.shape[0])
    c = 1.0 / (2.0 * bandwidth * bandwidth)
    for i in range(0, Z.shape[0], _CHUNK):
        d2 = np.sum((Z[i:i + _CHUNK, None, :] - C[None, :, :]) ** 2, axis=-1)
        out[i:i + _CHUNK] = np.exp(-c * d2).sum(axis=1)
    return out


def gate_levels(Z, bandwidth: float, quantile: float, ratio: float) -> tuple[float, float]:
    """``(rho_lo, rho_hi)`` of training inputs ``Z`` (module docstring)."""
    rho = density(Z, Z, bandwidth)
    hi = float(np.quantile(rho, quantile))
    return hi / ratio, hi


def gate_values(Z, centres, bandwidth: float, lo: float, hi: float) -> np.ndarray:
    """The gate ``g(z)`` in [0, 1] at the rows of ``Z`` (plain numpy; the reference).

    Parameters
    ----------
    Z : ndarray, shape (n, F)
        Query points [standardised features].
    centres : ndarray, shape (m, F)
        Training inputs [standardised features].
    bandwidth : float
        ``h``.
    lo, hi : float
        ``rho_lo < rho_hi`` (:func:`gate_levels`).

    Returns
    -------
    ndarray, shape (n,)
    """
    rho = density(Z, centres, bandwidth)
    with np.errstate(divide="ignore"):
        s = (np.log(rho) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return smoothstep(np.where(rho > 0, s, 0.0))


def check_gate_settings(gate, quantile, ratio, bandwidth, scope) -> None:
    """Raise a :class:`ParameterError` naming the first bad gate setting."""
    if gate not in GATES:
        raise ParameterError(f"gate: expected one of {', '.join(GATES)}, got {gate!r}")
    if scope not in SCOPES:
        raise ParameterError(f"gate_scope: expected one of {', '.join(SCOPES)}, got {scope!r}")
    ok = isinstance(quantile, (int, float)) and not isinstance(quantile, bool)
    if not (ok and 0.0 <= quantile < 1.0):
        raise ParameterError(f"gate_quantile: expected a number in [0, 1), got {quantile!r}")
    ok = isinstance(ratio, (int, float)) and not isinstance(ratio, bool)
    if not (ok and math.isfinite(ratio) and ratio > 1.0):
        raise ParameterError(f"gate_ratio: expected a finite number > 1, got {ratio!r}")
    if isinstance(bandwidth, str):
        if bandwidth != "scott":
            raise ParameterError(f"gate_bandwidth: expected 'scott' or a positive number, got "
                                 f"{bandwidth!r}")
    elif not (isinstance(bandwidth, (int, float)) and not isinstance(bandwidth, bool)
              and math.isfinite(bandwidth) and bandwidth > 0):
        raise ParameterError(f"gate_bandwidth: expected 'scott' or a positive number, got "
                             f"{bandwidth!r}")


def movements(qd, qdd) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` of the stretches of a reference that move.

    A tick moves if any joint's speed exceeds :data:`REST_SPEED` or its acceleration
    :data:`REST_ACCEL`.

    Parameters
    ----------
    qd, qdd : array_like, shape (n, 2)
        Reference velocities [rad/s] and accelerations [rad/s^2].
    """
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    moving = (np.abs(qd).max(axis=1) > REST_SPEED) | (np.abs(qdd).max(axis=1) > REST_ACCEL)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def per_movement(gate, qd, qdd) -> np.ndarray:
    """The gate of every tick of a movement replaced by the smallest gate of that movement.

    Parameters
    ----------
    gate : ndarray, shape (n, 2)
        Pointwise gate per link.
    qd, qdd : array_like, shape (n, 2)
        The reference's velocities [rad/s] and accelerations [rad/s^2].

    Returns
    -------
    ndarray, shape (n, 2)
    """
    out = np.array(gate, dtype=float)
    for a, b in movements(qd, qdd):
        out[a:b] = out[a:b].min(axis=0)
    return out
