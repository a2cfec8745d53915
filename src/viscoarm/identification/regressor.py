"""The voltage-level model of the arm that voltage and encoder data can identify.

The rigid horizontal two-link arm (:mod:`viscoarm.dynamics.rigid`) has three base inertial
parameters (no gravity in the plane)::

    a1 = hub1 + J2a + m2_total L1^2      (M11 at cos(theta2) = 0)
    a2 = J2a                             (M22)
    a3 = L1 S2                           (coupling)
    M(q) = [[a1 + 2 a3 c2, a2 + a3 c2], [a2 + a3 c2, a2]],   c2 = cos(theta2), s2 = sin(theta2)

The drive chain turns the DA command ``v`` [V] into joint torque ``g dz(v)`` with the chain
gain ``g = Kt servo_gain buffer_gain slope`` [N m/V] and the dead zone ``dz`` of the motor
driver (paper section 3.2.4): ``dz(v) = v - b_r`` above the right break, ``v - b_l`` below the
left one, ``0`` between (breaks in DA volts). With viscous ``B`` and Coulomb ``Fc`` joint
friction, joint ``j``'s equation divided by its gain is linear in the unknowns::

    dz1(v1) = Y1 theta1,
        Y1 = [qdd1, qdd2, c2 (2 qdd1 + qdd2) - s2 (2 qd1 qd2 + qd2^2), qd1, sgn qd1]
    dz2(v2) = Y2 theta2,  Y2 = [qdd1 + qdd2, c2 qdd1 + s2 qd1^2, qd2, sgn qd2]
    theta1 = (a1, a2, a3, B1, Fc1) / g1,   theta2 = (a2, a3, B2, Fc2) / g2

a2 and a3 appear in both rows, so the ratio ``rho = g1 / g2`` is identifiable too, but one scale
is not: multiplying every inertia and both gains by the same factor leaves every voltage and
every angle unchanged. The identified set is therefore :class:`VoltageModel`'s
``p = (A1, A2, A3, beta1, phi1, rho, beta2, phi2)`` with ``A = a / g1`` [V s^2/rad],
``beta = B / g`` [V s/rad], ``phi = Fc / g`` [V], plus the four dead-zone breaks [V]. The
voltage-level mass matrix (each joint's row of M divided by that joint's gain) follows from it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import Params

#: names of the identifiable parameters, in the order of :attr:`VoltageModel.p`, with units
P_NAMES = ("A1", "A2", "A3", "beta1", "phi1", "rho", "beta2", "phi2")
P_UNITS = ("V s^2/rad", "V s^2/rad", "V s^2/rad", "V s/rad", "V", "-", "V s/rad", "V")
#: names of the dead-zone breaks, in the order of :attr:`VoltageModel.breaks`
BREAK_NAMES = ("b_right1", "b_left1", "b_right2", "b_left2")


def base_inertias(params: Params) -> np.ndarray:
    """(a1, a2, a3) [kg m^2] of a parameter set (module docstring)."""
    a = params.arm
    return np.array([a.hub1 + a.J2_axis + a.m2_total * a.L1**2, a.J2_axis, a.L1 * a.S2])


def chain_gains(params: Params) -> np.ndarray:
    """Torque per DA volt beyond the dead zone, ``Kt servo_gain buffer_gain slope_right``
    [N m/V], (2,). The left slope is assumed equal to the right one (the shipped presets)."""
    eq = params.equipment
    return (np.asarray(eq.Kt, float) * np.asarray(eq.servo_gain, float)
            * np.asarray(eq.buffer_gain, float) * np.asarray(eq.deadzone_slope_right, float))


@dataclass(frozen=True)
class VoltageModel:
    """The identifiable voltage-level model (module docstring).

    Attributes
    ----------
    p : ndarray, shape (8,)
        ``(A1, A2, A3, beta1, phi1, rho, beta2, phi2)`` in the units of :data:`P_UNITS`.
    breaks : ndarray, shape (4,)
        Dead-zone breaks ``(b_right1, b_left1, b_right2, b_left2)`` in DA volts [V].
    """

    p: np.ndarray
    breaks: np.ndarray

    @classmethod
    def from_params(cls, params: Params) -> "VoltageModel":
        """The model of a parameter set (the truth of a simulated arm, or a preset's belief)."""
        a = base_inertias(params)
        g = chain_gains(params)
        arm, eq = params.arm, params.equipment
        buf = np.asarray(eq.buffer_gain, float)
        p = np.array([a[0] / g[0], a[1] / g[0], a[2] / g[0], arm.B1 / g[0],
                      eq.coulomb[0] / g[0], g[0] / g[1], arm.B2 / g[1], eq.coulomb[1] / g[1]])
        br = np.asarray(eq.deadzone_right, float) / buf
        bl = np.asarray(eq.deadzone_left, float) / buf
        return cls(p=p, breaks=np.array([br[0], bl[0], br[1], bl[1]]))

    # -- per-joint views -----------------------------------------------------------------
    @property
    def theta1(self) -> np.ndarray:
        """Joint 1's row parameters ``(a1, a2, a3, B1, Fc1) / g1``, (5,)."""
        return self.p[:5].copy()

    @property
    def theta2(self) -> np.ndarray:
        """Joint 2's row parameters ``(a2, a3, B2, Fc2) / g2``, (4,)."""
        A2, A3, rho = self.p[1], self.p[2], self.p[5]
        return np.array([rho * A2, rho * A3, self.p[6], self.p[7]])

    @property
    def viscous(self) -> np.ndarray:
        """Viscous friction in voltage units ``B / g`` [V s/rad], (2,)."""
        return np.array([self.p[3], self.p[6]])

    @property
    def coulomb(self) -> np.ndarray:
        """Coulomb friction in voltage units ``Fc / g`` [V], (2,)."""
        return np.array([self.p[4], self.p[7]])

    @property
    def deadzone_right(self) -> np.ndarray:
        """Right breaks per joint [V] (DA volts), (2,)."""
        return self.breaks[[0, 2]].copy()

    @property
    def deadzone_left(self) -> np.ndarray:
        """Left breaks per joint [V] (DA volts), (2,)."""
        return self.breaks[[1, 3]].copy()

    def voltage_mass_matrix(self, theta2) -> np.ndarray:
        """Each joint's row of M(q) divided by that joint's gain [V s^2/rad].

        Parameters
        ----------
        theta2 : array_like, shape (...,)
            Elbow angle [rad] (M does not depend on theta1).

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Row 1 ``(M11, M12) / g1``, row 2 ``(M21, M22) / g2``.
        """
        A1, A2, A3, rho = self.p[0], self.p[1], self.p[2], self.p[5]
        c = np.cos(np.asarray(theta2, float))
        r1 = np.stack([A1 + 2 * A3 * c, A2 + A3 * c], -1)
        r2 = rho * np.stack([A2 + A3 * c, np.full_like(c, A2)], -1)
        return np.stack([r1, r2], -2)


def regressors(q, qd, qdd, coulomb_sign) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the two joint equations (module docstring), without the gains.

    Parameters
    ----------
    q, qd, qdd : array_like, shape (n, 2)
        Joint angles [rad], velocities [rad/s], accelerations [rad/s^2].
    coulomb_sign : array_like, shape (n, 2)
        The sign of each joint's velocity (or a smoothed version in [-1, 1]) [-].

    Returns
    -------
    Y1 : ndarray, shape (n, 5)
        Columns of ``(a1, a2, a3, B1, Fc1)`` [rad/s^2, rad/s^2, rad/s^2, rad/s, -].
    Y2 : ndarray, shape (n, 4)
        Columns of ``(a2, a3, B2, Fc2)``.
    """
    q, qd, qdd, sg = (np.asarray(x, float) for x in (q, qd, qdd, coulomb_sign))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    Y1 = np.column_stack([qdd[:, 0], qdd[:, 1],
                          c2 * (2 * qdd[:, 0] + qdd[:, 1])
                          - s2 * (2 * qd[:, 0] * qd[:, 1] + qd[:, 1] ** 2),
                          qd[:, 0], sg[:, 0]])
    Y2 = np.column_stack([qdd[:, 0] + qdd[:, 1], c2 * qdd[:, 0] + s2 * qd[:, 0] ** 2,
                          qd[:, 1], sg[:, 1]])
    return Y1, Y2


def deadzone_da(v, right, left) -> np.ndarray:
    """The dead zone in DA volts (unit slope): ``v - right`` for ``v >= right``, ``v - left``
    for ``v <= left``, else 0 [V]."""
    v = np.asarray(v, float)
    return np.where(v >= right, v - right, np.where(v <= left, v - left, 0.0))
