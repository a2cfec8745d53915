"""A device behind the I/O protocol that *is* the paper's nominal plant (eq. 53).

Per joint ``m_hat qdd + B qd = tau`` with ``tau = v Kt servo_gain buffer_gain`` (the known
chain; no dead zone, no current limit, no Coulomb friction, no coupling), integrated exactly
for the zero-order-held command (closed-form solution of the linear ODE, any time step). Used
to test controllers where the answer is known: on this device the operator loop of
:mod:`viscoarm.control.operators` is transparent.

Encoders are ``"quantised"`` (the equipment's counts per revolution, no noise) or ``"ideal"``
(2^40 counts per revolution, 5.7e-12 rad per count: the protocol keeps integer counts, and the
rounding stays far below any tolerance we test).
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics.nominal import NominalModel, nominal_model, zoh_phi
from ..errors import ParameterError, expect
from ..params import Params
from .protocol import STATUS_DA_SATURATED, STATUS_OK, Reading, angle_to_counts

IDEAL_COUNTS = 2**40


class NominalPlantEquipment:
    """The nominal model as an :class:`~viscoarm.equipment.protocol.Equipment`.

    Parameters
    ----------
    params : Params
        Gives the chain gains, the DA range, the encoder resolution and (by default) the model.
    nominal : NominalModel, optional
        The plant's own ``m_hat`` [kg m^2] and ``B`` [N m s/rad] (default
        ``nominal_model(params)``; pass ``.scaled(1.3)`` for a plant heavier than the model).
    encoders : {"ideal", "quantised"}
        Encoder model (see module docstring).
    saturate : bool
        Clip commands to +-``da_range`` (raising ``STATUS_DA_SATURATED``), like the DA board.
    """

    def __init__(self, params: Params, *, nominal: NominalModel | None = None,
                 encoders: str = "ideal", saturate: bool = True):
        expect(encoders in ("ideal", "quantised"), "encoders", "'ideal' or 'quantised'", encoders,
               ParameterError)
        self.params = params
        self.model = nominal_model(params) if nominal is None else nominal
        self.encoders = encoders
        self.saturate = saturate
        eq = params.equipment
        self.counts_per_rev = ((IDEAL_COUNTS, IDEAL_COUNTS) if encoders == "ideal"
                               else tuple(int(c) for c in eq.encoder_counts))
        self._gain = (np.asarray(eq.Kt, float) * np.asarray(eq.servo_gain, float)
                      * np.asarray(eq.buffer_gain, float))
        self.reset()

    def reset(self, *, q0=None, seed: int | None = None) -> Reading:
        """Rest at ``q0`` [rad] (default 0), t = 0, zero command. ``seed`` is unused (no noise)."""
        self._q = np.zeros(2) if q0 is None else np.array(q0, dtype=float)
        expect(self._q.shape == (2,) and np.all(np.isfinite(self._q)), "q0",
               "two finite angles [rad]", self._q.tolist(), ParameterError)
        self._qd = np.zeros(2)
        self._t = 0.0
        self._tau = np.zeros(2)
        self._status = STATUS_OK
        return self.read()

    def write(self, volts) -> None:
        """Hold DA command ``volts`` [V] (2,) until the next write."""
        v = np.asarray(volts, float)
        expect(v.shape == (2,) and np.all(np.isfinite(v)), "volts", "two finite voltages [V]",
               np.asarray(volts).tolist(), ParameterError)
        self._status = STATUS_OK
        if self.saturate:
            lim = self.params.equipment.da_range
            if np.any(np.abs(v) > lim):
                self._status |= STATUS_DA_SATURATED
            v = np.clip(v, -lim, lim)
        self._tau = v * self._gain

    def wait_until(self, t: float) -> None:
        """Integrate exactly to device time ``t`` [s] (no-op if ``t`` is not in the future)."""
        h = float(t) - self._t
        expect(math.isfinite(h), "t", "a finite time [s]", t, ParameterError)
        if h <= 0:
            return
        m, Bv = self.model.m_hat, self.model.B
        a = Bv / m
        phi1, phi2 = zoh_phi(a, h)
        acc = self._tau / m
        self._q = self._q + phi1 * self._qd + phi2 * acc
        self._qd = np.exp(-a * h) * self._qd + phi1 * acc
        self._t = float(t)

    def read(self) -> Reading:
        """Counts of the current angles; ``info`` holds q_true, qd_true [rad, rad/s], tau [N m]."""
        return Reading(t=self._t, counts=angle_to_counts(self._q, self.counts_per_rev),
                       status=self._status,
                       info={"q_true": self._q.copy(), "qd_true": self._qd.copy(),
                             "tau": self._tau.copy()})

    def close(self) -> None:
        """Zero the outputs (nothing to release)."""
        self.write(np.zeros(2))
