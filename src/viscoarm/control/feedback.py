"""Feedback controllers in torque and the known torque -> voltage chain (paper section 4.1).

The paper's follow-up controller is the human arm's multi-joint viscoelasticity (eq. 51, 52)::

    C(e) = D e_dot + R e,   R, D full 2x2 matrices,

with ``e = q_ref - q`` [rad] and ``e_dot = qd_ref - qd_est`` [rad/s]. A diagonal PD controller is
the baseline. Both return joint torques [N m]; the voltage is obtained through the *known*
chain ``v = tau / (Kt * servo_gain * buffer_gain)`` (DA volts -> buffer -> servo amplifier
[A/V] -> torque constant [N m/A]); the dead zone of the motor driver is not part of it.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..params import Params


def chain_gain(params: Params) -> np.ndarray:
    """Torque per DA volt of the known chain, ``Kt * servo_gain * buffer_gain`` [N m/V], (2,)."""
    eq = params.equipment
    return np.asarray(eq.Kt, float) * np.asarray(eq.servo_gain, float) * np.asarray(
        eq.buffer_gain, float)


def torque_to_volts(tau, params: Params) -> np.ndarray:
    """DA voltage [V] asking the known chain for joint torque ``tau`` [N m], shape (..., 2)."""
    return np.asarray(tau, float) / chain_gain(params)


def volts_to_torque(volts, params: Params) -> np.ndarray:
    """Joint torque [N m] the known chain makes of DA voltage ``volts`` [V] (no dead zone)."""
    return np.asarray(volts, float) * chain_gain(params)


def _matrix(A, what: str, unit: str, *, diagonal_ok: bool = False) -> np.ndarray:
    try:
        M = np.array(A, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{what}: expected a 2x2 matrix of numbers [{unit}], got {A!r}") from None
    if diagonal_ok and M.shape == (2,):
        M = np.diag(M)
    if M.shape != (2, 2) or not np.all(np.isfinite(M)):
        raise ParameterError(f"{what}: expected a finite 2x2 matrix [{unit}], got "
                             f"{np.asarray(A).tolist()!r}")
    return M


class ViscoelasticFeedback:
    """C(e) = D e_dot + R e with full 2x2 matrices (paper eq. 51, 52).

    Parameters
    ----------
    R : array_like, shape (2, 2)
        Elasticity (stiffness) matrix [N m/rad].
    D : array_like, shape (2, 2)
        Viscosity matrix [N m s/rad].

    Raises
    ------
    ParameterError
        Not finite 2x2 matrices, or a symmetric part that is not positive semi-definite
        (a feedback that would push the arm away from the reference).
    """

    name = "viscoelastic"

    def __init__(self, R, D):
        self.R = _matrix(R, "R", "N m/rad")
        self.D = _matrix(D, "D", "N m s/rad")
        for nm, M in (("R", self.R), ("D", self.D)):
            lam = np.linalg.eigvalsh(0.5 * (M + M.T)).min()
            if lam < 0:
                raise ParameterError(f"{nm}: expected a positive semi-definite symmetric part, "
                                     f"got smallest eigenvalue {lam:.4g}")

    def torque(self, e, ed) -> np.ndarray:
        """Feedback torque [N m], (2,) or (..., 2), for error ``e`` [rad], ``ed`` [rad/s]."""
        e = np.asarray(e, float)
        ed = np.asarray(ed, float)
        return e @ self.R.T + ed @ self.D.T

    def describe(self) -> dict:
        """JSON-serialisable description."""
        return {"name": self.name, "R": self.R.tolist(), "D": self.D.tolist()}


class PDFeedback(ViscoelasticFeedback):
    """Diagonal PD baseline ``tau = Kp e + Kd e_dot``.

    Parameters
    ----------
    Kp : array_like, shape (2,)
        Proportional gains per joint [N m/rad], >= 0.
    Kd : array_like, shape (2,)
        Derivative gains per joint [N m s/rad], >= 0.
    """

    name = "pd"

    def __init__(self, Kp, Kd):
        for nm, g, unit in (("Kp", Kp, "N m/rad"), ("Kd", Kd, "N m s/rad")):
            try:
                a = np.asarray(g, float)
            except (TypeError, ValueError):
                a = np.array([np.nan])
            if a.shape != (2,) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ParameterError(f"{nm}: expected two finite gains >= 0 [{unit}], got {g!r}")
        self.Kp = np.asarray(Kp, float)
        self.Kd = np.asarray(Kd, float)
        super().__init__(np.diag(self.Kp), np.diag(self.Kd))

    def describe(self) -> dict:
        """JSON-serialisable description."""
        return {"name": self.name, "Kp": self.Kp.tolist(), "Kd": self.Kd.tolist()}
