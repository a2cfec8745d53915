"""Segment data of a human arm as a two-link model in the horizontal plane.

A human arm entry publishes its segments as lengths ``l1, l2`` [m], masses ``m1, m2`` [kg],
moments of inertia about each segment's own centre of mass ``I1, I2`` [kg m^2] and the distance
of each centre of mass from the proximal joint ``lc1, lc2`` [m] (upper arm: shoulder to elbow;
forearm + hand: elbow to hand).

:class:`ArmSegments` exposes the same inertial constants as the robot's
:class:`viscoarm.params.ArmParams` (``L1, L2, hub1, J2_axis, S2, m2_total``) so that the
*same* two-link formulas of :mod:`viscoarm.dynamics.rigid` (mass matrix, bias forces, Jacobian,
kinematics) serve the human arm and the robot:

- ``hub1 = I1 + m1 lc1^2`` (inertia turning with the upper arm only, about the shoulder),
- ``J2_axis = I2 + m2 lc2^2`` (forearm about the elbow), ``S2 = m2 lc2``, ``m2_total = m2``,

which give the textbook ``M11 = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2)``,
``M12 = I2 + m2 (lc2^2 + l1 lc2 cos q2)``, ``M22 = I2 + m2 lc2^2``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError

#: field name -> unit, in file order
SEGMENT_FIELDS = {"l1": "m", "l2": "m", "m1": "kg", "m2": "kg", "I1": "kg m^2",
                  "I2": "kg m^2", "lc1": "m", "lc2": "m"}


@dataclass(frozen=True)
class ArmSegments:
    """Two-link human arm segment data (SI units).

    Attributes
    ----------
    l1, l2 : float
        Upper-arm and forearm(+hand) lengths [m].
    m1, m2 : float
        Segment masses [kg].
    I1, I2 : float
        Moments of inertia about each segment's centre of mass [kg m^2].
    lc1, lc2 : float
        Distance of each centre of mass from its proximal joint [m].
    """

    l1: float
    l2: float
    m1: float
    m2: float
    I1: float
    I2: float
    lc1: float
    lc2: float

    # ---- the attribute names viscoarm.dynamics.rigid reads (duck-typed ArmParams) ----
    @property
    def L1(self) -> float:
        """Upper-arm length [m] (ArmParams name)."""
        return self.l1

    @property
    def L2(self) -> float:
        """Forearm length [m] (ArmParams name)."""
        return self.l2

    @property
    def hub1(self) -> float:
        """I1 + m1 lc1^2, upper-arm inertia about the shoulder [kg m^2]."""
        return self.I1 + self.m1 * self.lc1**2

    @property
    def J2_axis(self) -> float:
        """I2 + m2 lc2^2, forearm inertia about the elbow [kg m^2]."""
        return self.I2 + self.m2 * self.lc2**2

    @property
    def S2(self) -> float:
        """m2 lc2, first moment of the forearm about the elbow [kg m]."""
        return self.m2 * self.lc2

    @property
    def m2_total(self) -> float:
        """Forearm mass [kg]."""
        return self.m2

    def to_dict(self) -> dict:
        """Plain dict ``{"l1": ..., ...}`` in SI units."""
        return asdict(self)

    @classmethod
    def from_mapping(cls, data, origin: str = "segments") -> "ArmSegments":
        """Build validated segments from a mapping with the keys of :data:`SEGMENT_FIELDS`.

        Raises
        ------
        ParameterError
            Missing or unknown key, a value that is not a positive finite number, or a centre
            of mass outside its segment (``0 < lc <= l``).
        """
        if not isinstance(data, dict):
            raise ParameterError(f"{origin}: expected a table of segment data, got {data!r}")
        unknown = sorted(set(data) - set(SEGMENT_FIELDS))
        if unknown:
            raise ParameterError(f"{origin}: unknown key {unknown[0]!r}; expected "
                                 f"{', '.join(SEGMENT_FIELDS)}")
        vals = {}
        for key, unit in SEGMENT_FIELDS.items():
            if key not in data:
                raise ParameterError(f"{origin}.{key}: missing value (expected a number in [{unit}])")
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(v)) or not float(v) > 0:
                raise ParameterError(f"{origin}.{key}: expected a positive finite number [{unit}], "
                                     f"got {v!r}")
            vals[key] = float(v)
        for j in ("1", "2"):
            if vals["lc" + j] > vals["l" + j]:
                raise ParameterError(f"{origin}.lc{j}: expected a centre of mass within the segment "
                                     f"(<= l{j} = {vals['l' + j]} m), got {vals['lc' + j]}")
        return cls(**vals)


def human_mass_matrix(q, segments: ArmSegments) -> np.ndarray:
    """Joint-space inertia of the human two-link arm.

    The same formula as the robot's (:func:`viscoarm.dynamics.mass_matrix`), fed with the
    segment constants (module docstring).

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Shoulder and elbow angles [rad].
    segments : ArmSegments

    Returns
    -------
    ndarray, shape (..., 2, 2)
        M(q) [kg m^2].
    """
    from ..dynamics import mass_matrix
    return mass_matrix(q, segments)
