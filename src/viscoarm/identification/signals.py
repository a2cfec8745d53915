"""Logged signals and their conditioning for the estimator.

A :class:`Record` is one continuous log of controller ticks: encoder angles sampled at ``t_k``
and the DA command written at ``t_k`` and held until ``t_k+1`` (zero-order hold). The estimator
does not differentiate raw encoder data: :func:`condition` passes the angles through a zero-phase
Butterworth low-pass ``F`` (``scipy.signal.sosfiltfilt``) and takes central differences, and
passes every input-side signal through the same ``F`` ("parallel filtering", Gautier 1997), so
both sides of the linear equations of :mod:`.regressor` see the same filter.

Sampling alignment: under a held command the second difference of the angles is exact for a
double integrator, ``q_k+1 - 2 q_k + q_k-1 = h^2 / 2 (u_k-1 + u_k) / m``, so the acceleration at
``t_k`` pairs with the mean of the dead-zone outputs of the commands before and after ``t_k``
(:func:`zoh_pair_mean`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfiltfilt

from ..errors import InputFileError
from ..equipment.protocol import STATUS_CURRENT_LIMIT, STATUS_DA_SATURATED

#: Cut-off of the zero-phase low-pass applied to both sides of the equations [Hz]. Assumed:
#: twice the excitation's highest component (1.8 Hz, :mod:`.excitation`), and low enough that
#: the noise of doubly differentiated 1024-line encoder angles does not bias the inertias
#: (at 8 Hz the elbow's a2 / g2 came out 5 % low on a test arm, at 4 Hz within 0.5 %).
FILTER_CUTOFF = 4.0
#: Order of that Butterworth low-pass (applied forward and backward: twice the order).
FILTER_ORDER = 4
#: Ticks dropped at each end of a record and around a flagged tick [-]: the zero-phase filter's
#: transient (about three time constants of the 4 Hz filter at 100 Hz).
EDGE_TICKS = 40
#: Status bits that mark a tick whose torque the model cannot know (current limit, DA clip).
BAD_STATUS = STATUS_CURRENT_LIMIT | STATUS_DA_SATURATED


@dataclass
class Record:
    """One continuous log of controller ticks.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s], uniform spacing.
    q : ndarray, shape (n, 2)
        Measured joint angles [rad] (encoder counts converted).
    volts : ndarray, shape (n, 2)
        DA command [V] written at ``t[k]`` and held until ``t[k+1]``.
    status : ndarray of int, shape (n,)
        Device status bits of each reading (``viscoarm.equipment.protocol``).
    counts_per_rev : tuple of int
        Encoder counts per revolution the angles were converted with.
    counts : ndarray of int64, shape (n, 2), optional
        Raw encoder counts (recomputed from ``q`` when absent).
    source : str
        Where it came from (file name), for messages.
    meta : dict
        Extras from the log (e.g. the excitation's design).
    """

    t: np.ndarray
    q: np.ndarray
    volts: np.ndarray
    status: np.ndarray
    counts_per_rev: tuple
    counts: np.ndarray | None = None
    source: str = "record"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.t = np.asarray(self.t, float)
        self.q = np.asarray(self.q, float)
        self.volts = np.asarray(self.volts, float)
        self.status = np.asarray(self.status, dtype=np.int64)
        n = self.t.shape[0]
        for name in ("q", "volts"):
            arr = getattr(self, name)
            if arr.shape != (n, 2):
                raise InputFileError(f"{self.source}: {name}: expected an array of shape "
                                     f"({n}, 2), got {arr.shape}")
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.q))):
            bad = int(np.argmax(~(np.isfinite(self.t) & np.isfinite(self.q).all(1))))
            raise InputFileError(f"{self.source}: tick {bad}: expected finite time and angles, "
                                 f"got t = {self.t[bad]!r}, q = {self.q[bad].tolist()!r}")
        if self.counts is None:
            cpr = np.asarray(self.counts_per_rev, float)
            self.counts = np.rint(self.q * cpr / (2 * np.pi)).astype(np.int64)

    @property
    def n(self) -> int:
        """Number of ticks."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        """Tick [s] (median spacing)."""
        return float(np.median(np.diff(self.t))) if self.n > 1 else float("nan")

    def slice(self, start: int, stop: int, source: str | None = None) -> "Record":
        """Ticks ``start:stop`` as a new record."""
        sl = slice(start, stop)
        return Record(t=self.t[sl], q=self.q[sl], volts=self.volts[sl], status=self.status[sl],
                      counts_per_rev=self.counts_per_rev, counts=self.counts[sl],
                      source=source or f"{self.source}[{start}:{stop}]", meta=dict(self.meta))


@dataclass
class Conditioned:
    """A record after :func:`condition` (all arrays on the ticks ``1 .. n-2``).

    Attributes
    ----------
    q, qd, qdd : ndarray, shape (m, 2)
        Filtered angle [rad], its central first and second differences [rad/s, rad/s^2].
    volts_prev, volts_next : ndarray, shape (m, 2)
        DA outputs [V] of the commands held before and after each sample.
    use : ndarray of bool, shape (m,)
        Ticks the estimator may use (away from the filter's transients and flagged ticks).
    sos : ndarray
        The low-pass (second-order sections), to filter input-side signals alike.
    source : str
    dt : float
        Tick [s].
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    volts_prev: np.ndarray
    volts_next: np.ndarray
    use: np.ndarray
    sos: np.ndarray
    source: str
    dt: float

    def filt(self, x) -> np.ndarray:
        """The zero-phase low-pass of ``x`` (m, ...) along axis 0."""
        return sosfiltfilt(self.sos, np.asarray(x, float), axis=0)


def lowpass(fc: float, dt: float, order: int = FILTER_ORDER) -> np.ndarray:
    """Butterworth low-pass at ``fc`` [Hz] for sample time ``dt`` [s], second-order sections."""
    return butter(order, fc, btype="low", fs=1.0 / dt, output="sos")


def condition(rec: Record, da_output, *, fc: float = FILTER_CUTOFF,
              edge: int = EDGE_TICKS) -> Conditioned:
    """Filter and differentiate one record (module docstring).

    Parameters
    ----------
    rec : Record
    da_output : callable
        ``da_output(volts) -> volts`` of the DA board (quantisation, range), array (n, 2) [V].
    fc : float
        Low-pass cut-off [Hz].
    edge : int
        Ticks dropped at each end and around each tick with a :data:`BAD_STATUS` bit.

    Returns
    -------
    Conditioned
    """
    dt = rec.dt
    sos = lowpass(fc, dt)
    qf = sosfiltfilt(sos, rec.q, axis=0)
    qd = (qf[2:] - qf[:-2]) / (2 * dt)
    qdd = (qf[2:] - 2 * qf[1:-1] + qf[:-2]) / dt**2
    v = da_output(rec.volts)
    m = rec.n - 2
    bad = (rec.status & BAD_STATUS) != 0
    use = np.ones(m, dtype=bool)
    use[:edge] = False
    use[max(m - edge, 0):] = False
    for k in np.flatnonzero(bad):
        use[max(k - 1 - edge, 0):k - 1 + edge + 1] = False
    return Conditioned(q=qf[1:-1], qd=qd, qdd=qdd, volts_prev=v[:-2], volts_next=v[1:-1],
                       use=use, sos=sos, source=rec.source, dt=dt)


def zoh_pair_mean(c: Conditioned, fn) -> np.ndarray:
    """``(fn(v_before) + fn(v_after)) / 2`` of the commands around each sample (module
    docstring), for a function of the DA voltage (e.g. the dead zone), (m, 2)."""
    return 0.5 * (fn(c.volts_prev) + fn(c.volts_next))
