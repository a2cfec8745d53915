"""Joint velocity from encoder angles: backward difference through an RC filter.

The paper filters the link-2 velocity with an RC filter because of measurement noise (section
4.2). We use the same estimator on both joints::

    x_k = (q_k - q_{k-1}) / dt                 backward difference [rad/s]
    y_k = y_{k-1} + a (x_k - y_{k-1}),  a = dt / (tau + dt),  tau = 1 / (2 pi fc)

``fc`` is assumed 10 Hz (REFERENCE.md section 7: the paper gives no cut-off). The estimator
lags the true velocity by about ``tau + dt/2`` (21 ms at 10 Hz and 0.01 s).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

#: Default RC cut-off [Hz]; assumed (REFERENCE.md section 7, the paper gives none).
FC_VELOCITY = 10.0


def rc_coefficient(fc: float, dt: float) -> float:
    """Smoothing coefficient ``a = Ts / (tau + Ts)`` of the RC low-pass with ``tau = 1 / (2 pi fc)``
    (paper section 4.2, REFERENCE.md section 5): ``y_k = y_k-1 + a (x_k - y_k-1)``.

    Parameters
    ----------
    fc : float
        Cut-off frequency [Hz], > 0; ``inf`` gives ``a = 1`` (no filtering).
    dt : float
        Sample time Ts [s], > 0.

    Returns
    -------
    float
        ``a`` in (0, 1].
    """
    for name, v, inf_ok in (("fc", fc, True), ("dt", dt, False)):
        number = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
        if not (number and v > 0 and (math.isfinite(v) or (inf_ok and math.isinf(v)))):
            raise ParameterError(f"{name}: expected a positive number, got {v!r}")
    if math.isinf(fc):
        return 1.0
    tau = 1.0 / (2.0 * math.pi * float(fc))
    return float(dt) / (tau + float(dt))


class VelocityEstimator:
    """Backward difference of the angle through an RC low-pass, stepped tick by tick.

    Parameters
    ----------
    dt : float
        Sample time [s].
    fc : float
        RC cut-off [Hz], assumed 10 Hz by default; ``math.inf`` disables the filter.
    """

    def __init__(self, dt: float, fc: float = FC_VELOCITY):
        self.dt = float(dt)
        self.fc = float(fc)
        self.a = rc_coefficient(self.fc, self.dt)
        self.reset(np.zeros(2))

    def reset(self, q0, qd0=None) -> None:
        """Start from angle ``q0`` [rad] (2,) at velocity ``qd0`` [rad/s] (default rest)."""
        self._q = np.array(q0, dtype=float)
        self._y = np.zeros_like(self._q) if qd0 is None else np.array(qd0, dtype=float)

    def update(self, q) -> np.ndarray:
        """Take the new angle ``q`` [rad] (2,), return the filtered velocity [rad/s] (2,)."""
        q = np.asarray(q, float)
        x = (q - self._q) / self.dt
        self._y = self._y + self.a * (x - self._y)
        self._q = q.copy()
        return self._y.copy()

    def apply(self, q, q0=None) -> np.ndarray:
        """Whole signal at once: velocities [rad/s] (n, 2) of angles ``q`` [rad] (n, 2).

        The state before the first sample is rest at ``q0`` (default ``q[0]``), as after
        :meth:`reset`. Same numbers as calling :meth:`update` on each row.
        """
        q = np.asarray(q, float)
        q0 = q[0] if q0 is None else np.asarray(q0, float)
        x = np.diff(np.concatenate([q0[None], q]), axis=0) / self.dt
        from scipy.signal import lfilter
        return lfilter([self.a], [1.0, -(1.0 - self.a)], x, axis=0)
