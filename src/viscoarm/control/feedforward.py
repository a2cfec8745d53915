"""Feedforward controllers F of the two-degree-of-freedom system (paper section 4, Figure 5).

Interface shared with the SVR feedforward (learning): ``name``; ``plan(traj) -> (n, 2)`` [V],
the voltage for every tick of the reference (a feedforward sees only the reference);
``voltage(q_ref, qd_ref, qdd_ref) -> (2,)`` [V] for one tick.

Members here:

- :class:`NoFeedforward`: zero volts.
- :class:`MechanicalFeedforward`: the paper's model-based baseline, the inverse dynamics of the
  target with the mechanical model, ``tau = M(q) qdd + c(q, qd) + B qd`` (eq. 48, 49 rigid, plus
  the viscous friction of Table 2), turned into volts through the known chain
  ``v = tau / (Kt servo_gain buffer_gain)``. It knows nothing of the driver's dead zone nor of
  Coulomb friction: that is why the paper found it poor on the real arm.
"""
from __future__ import annotations

import numpy as np

from ..dynamics.nominal import NominalModel
from ..dynamics.rigid import inverse_dynamics
from ..errors import ParameterError
from ..params import Params
from .feedback import torque_to_volts


class NoFeedforward:
    """No feedforward: 0 V on both joints."""

    name = "none"

    def plan(self, traj) -> np.ndarray:
        """Zeros of shape (n, 2) [V]."""
        return np.zeros((len(traj.t), 2))

    def voltage(self, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Zeros of shape (2,) [V]."""
        return np.zeros(2)

    def describe(self) -> dict:
        """JSON-serialisable description."""
        return {"name": self.name}


class MechanicalFeedforward:
    """Inverse dynamics of the reference with the mechanical model, in volts.

    Parameters
    ----------
    params : Params
        Gives the known chain (Kt, servo and buffer gains) and, unless ``nominal`` says
        otherwise, the arm model.
    nominal : Params or NominalModel, optional
        The model the feedforward believes in: ``None`` for the rigid coupled model of
        ``params`` (``inverse_dynamics`` + B qd); another ``Params`` for the rigid model with
        those (e.g. mismatched) arm parameters; a :class:`~viscoarm.dynamics.nominal.NominalModel`
        for the paper's decoupled nominal model ``m_hat qdd + B qd`` (eq. 53).
    """

    name = "mechanical"

    def __init__(self, params: Params, nominal=None):
        if nominal is not None and not isinstance(nominal, (Params, NominalModel)):
            raise ParameterError("nominal: expected None, a Params or a NominalModel, got "
                                 f"{type(nominal).__name__}")
        self.params = params
        self.nominal = nominal

    def torque(self, q, qd, qdd) -> np.ndarray:
        """Model torque [N m], shape (..., 2), for reference angles, velocities, accelerations."""
        q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
        if isinstance(self.nominal, NominalModel):
            return self.nominal.torque(qd, qdd)
        model = self.params if self.nominal is None else self.nominal
        B = np.array([model.arm.B1, model.arm.B2])
        return inverse_dynamics(q, qd, qdd, model) + B * qd

    def plan(self, traj) -> np.ndarray:
        """Feedforward voltage [V] of every tick of ``traj``, shape (n, 2)."""
        return torque_to_volts(self.torque(traj.q, traj.qd, traj.qdd), self.params)

    def voltage(self, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Feedforward voltage [V] (2,) for one reference sample."""
        return torque_to_volts(self.torque(q_ref, qd_ref, qdd_ref), self.params)

    def describe(self) -> dict:
        """JSON-serialisable description."""
        kind = ("rigid" if self.nominal is None else
                "nominal" if isinstance(self.nominal, NominalModel) else "rigid (other params)")
        return {"name": self.name, "model": kind}
