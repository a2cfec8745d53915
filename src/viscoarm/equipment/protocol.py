"""The one I/O protocol between controllers and an arm, simulated or real.

The closed-loop runner (``viscoarm.loop.reference``) talks only to this protocol, so the
same controller drives the simulated equipment, the MuJoCo backend, or a real arm behind the UDP
bridge. A device implements five methods::

    reading = dev.reset(q0=(0.52, 1.57), seed=0)  # home at q0 [rad], clear faults, t = 0
    dev.write(volts)             # DA command voltages [V], shape (2,), held until the next write
    dev.wait_until(t)            # let time run to device time t [s] (simulation integrates,
                                 # hardware sleeps); commands are zero-order held meanwhile
    reading = dev.read()         # Reading(t, counts, status, info)
    dev.close()

Encoder counts are referenced to theta = 0: after ``reset(q0=...)`` the device reports
``round(q0 * counts_per_rev / 2 pi)``; a real arm homes its counters to do the same.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError

# status flags a device may raise in Reading.status (bit mask)
STATUS_OK = 0
STATUS_CURRENT_LIMIT = 1 << 0   # servo amplifier at its current limit
STATUS_DA_SATURATED = 1 << 1    # command beyond the DA range
STATUS_DEVICE_FAULT = 1 << 2    # device-side fault (e.g. emergency stop)
STATUS_WATCHDOG = 1 << 3        # device watchdog zeroed the outputs (latched until RESET)
STATUS_NOT_HOMED = 1 << 4       # no RESET yet: outputs disabled, counts meaningless


@dataclass
class Reading:
    """One sample read back from a device.

    Attributes
    ----------
    t : float
        Device time [s] since reset.
    counts : ndarray of int64, shape (2,)
        Quadrature encoder counts of (joint 1, joint 2), referenced to theta = 0.
    status : int
        Bit mask of ``STATUS_*`` flags.
    info : dict
        Optional device extras (a simulation adds ``"q_true"`` [rad], ``"qd_true"`` [rad/s],
        ``"tau"`` [N m] motor torque, ``"modes"`` [m] tip deflections); hardware may leave it empty.
    """

    t: float
    counts: np.ndarray
    status: int = STATUS_OK
    info: dict = field(default_factory=dict)


@runtime_checkable
class Equipment(Protocol):
    """I/O protocol of an arm (see module docstring)."""

    counts_per_rev: tuple[int, int]

    def reset(self, *, q0=None, seed: int | None = None) -> Reading: ...

    def write(self, volts) -> None: ...

    def wait_until(self, t: float) -> None: ...

    def read(self) -> Reading: ...

    def close(self) -> None: ...


def check_q0(q0) -> np.ndarray:
    """The initial posture of a ``reset`` as a float array (2,) [rad] (None: (0, 0)); anything
    else than two finite angles is a one-line :class:`~viscoarm.errors.ParameterError`."""
    q0 = np.zeros(2) if q0 is None else np.asarray(q0, float)
    if q0.shape != (2,) or not np.all(np.isfinite(q0)):
        raise ParameterError(f"q0: expected 2 finite angles [rad], got {q0!r}")
    return q0


def counts_to_angle(counts, counts_per_rev) -> np.ndarray:
    """Encoder counts -> joint angles [rad], shape (..., 2)."""
    return 2.0 * np.pi * np.asarray(counts, dtype=float) / np.asarray(counts_per_rev, dtype=float)


def angle_to_counts(q, counts_per_rev) -> np.ndarray:
    """Joint angles [rad] -> nearest encoder counts (int64), shape (..., 2)."""
    return np.rint(np.asarray(q, float) * np.asarray(counts_per_rev, float) / (2.0 * np.pi)).astype(np.int64)
