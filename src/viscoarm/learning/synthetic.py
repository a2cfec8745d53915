"""Synthetic training data for tests and benchmarks of the learner (not a physics model).

The closed loop produces the real training data; this module only makes a dataset of the right
shape and character, quickly and reproducibly: a smooth multi-sine motion of both joints and a
voltage that is a nonlinear function of the state with a dead-zone-like jump (the motor-driver
dead zone the SVR feedforward must absorb, REFERENCE.md section 1) plus Gaussian noise.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .dataset import Dataset


def synthetic_voltage(q, qd, qdd, *, dead_band: float = 0.2) -> np.ndarray:
    """Noise-free voltage of the synthetic plant [V], shape (n, 2).

    ``v_i = u_i + dead_band * tanh(u_i / 0.02)`` with
    ``u_1 = 0.02 qdd_1 + 0.004 cos(theta2) qdd_2 + 0.3 qd_1 + 0.1 tanh(qd_1 / 0.05)`` and
    ``u_2 = 0.01 qdd_2 + 0.002 cos(theta2) qdd_1 + 0.2 qd_2 + 0.05 tanh(qd_2 / 0.05)
    + 0.1 sin(theta2)``: an inverse-dynamics-like term plus the inverse of a dead zone (a jump
    of +-dead_band [V] at u = 0). The coefficients are arbitrary, chosen to give volts of order 1.

    Parameters
    ----------
    q, qd, qdd : array_like, shape (n, 2)
        Angles [rad], velocities [rad/s], accelerations [rad/s^2].
    dead_band : float, default 0.2
        Half-width of the synthetic dead zone [V].
    """
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    u1 = 0.02 * qdd[:, 0] + 0.004 * c2 * qdd[:, 1] + 0.3 * qd[:, 0] + 0.1 * np.tanh(qd[:, 0] / 0.05)
    u2 = (0.01 * qdd[:, 1] + 0.002 * c2 * qdd[:, 0] + 0.2 * qd[:, 1]
          + 0.05 * np.tanh(qd[:, 1] / 0.05) + 0.1 * s2)
    u = np.column_stack([u1, u2])
    return u + dead_band * np.tanh(u / 0.02)


def synthetic_dataset(n_samples: int = 600, *, dt: float = 0.01, seed: int = 0,
                      noise: float = 0.02, n_sines: int = 3) -> Dataset:
    """A reproducible synthetic dataset (smooth multi-sine motion, nonlinear noisy voltage).

    Parameters
    ----------
    n_samples : int, default 600
        Number of ticks (600 = 6 s at 100 Hz, the length of the default reach).
    dt : float, default 0.01
        Sample time [s].
    seed : int, default 0
        Seed of the numpy Generator (amplitudes, frequencies, phases, noise).
    noise : float, default 0.02
        Standard deviation of the voltage noise [V].
    n_sines : int, default 3
        Sines per joint; frequencies drawn in 0.1-1.5 Hz, amplitudes in 0.05-0.4 rad.

    Returns
    -------
    Dataset
        With exact (analytic) ``qd`` and ``qdd``; ``meta["source"] = "synthetic"``.
    """
    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 2):
        raise ParameterError(f"n_samples: expected an integer >= 2, got {n_samples!r}")
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) * dt
    amp = rng.uniform(0.05, 0.4, size=(n_sines, 2))
    freq = 2 * np.pi * rng.uniform(0.1, 1.5, size=(n_sines, 2))
    phase = rng.uniform(0, 2 * np.pi, size=(n_sines, 2))
    offset = np.array([0.52, 1.57])
    arg = t[:, None, None] * freq + phase                     # (n, n_sines, 2)
    q = offset + np.sum(amp * np.sin(arg), axis=1)
    qd = np.sum(amp * freq * np.cos(arg), axis=1)
    qdd = -np.sum(amp * freq**2 * np.sin(arg), axis=1)
    volts = synthetic_voltage(q, qd, qdd) + noise * rng.standard_normal((n_samples, 2))
    return Dataset(t=t, q=q, qd=qd, qdd=qdd, volts=volts,
                   meta={"source": "synthetic", "seed": seed, "noise": noise})
