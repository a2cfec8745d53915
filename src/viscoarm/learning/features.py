"""State columns and feature sets of the SVR feedforward (paper section 4.2 and an extended set).

Every learner input is one row of the *state matrix* ``X`` with the fixed column order
:data:`STATE_COLUMNS`::

    theta1, theta2 [rad]   omega1, omega2 [rad/s]   alpha1, alpha2 [rad/s^2]

A feature set says, for each link's SVR, which features are computed from that row. Features are
identified by integer codes so that the compiled fast path (:mod:`viscoarm.learning.fast`) can
build them without Python objects:

====  ===============  ==========
code  feature          unit
====  ===============  ==========
0     theta1           rad
1     theta2           rad
2     omega1           rad/s
3     omega2           rad/s
4     alpha1           rad/s^2
5     alpha2           rad/s^2
6     cos(theta2)      -
7     sin(theta2)      -
8     v_mech1          V
9     v_mech2          V
====  ===============  ==========

Codes 8 and 9 are the mechanical-model feedforward voltage of link 1 and link 2 at the state
row (:func:`mechanical_voltage`: rigid inverse dynamics plus viscous friction through the known
chain, the voltage :class:`~viscoarm.control.feedforward.MechanicalFeedforward` plans); they
need the model's coefficients (:func:`mechanical_coefficients`).

Feature sets
------------
``"paper"``
    Link i's SVR sees only its own angle and angular velocity, (theta_i, omega_i): paper
    section 4.2 ("the input/output relationship of the data to be learned by the SVR is the angle
    and angular velocity at the input and the voltage at the output").
``"extended"`` (our design, beyond the paper)
    Both SVRs see (cos theta2, sin theta2, omega1, omega2, alpha1, alpha2). Reason: the voltage a
    feedforward must supply is the inverse of the plant, v = g^-1(M(theta2) qdd + c(theta2, qd)
    + B qd + friction) through the motor driver's dead zone; for the horizontal arm that map
    depends on theta2 only through cos theta2 and sin theta2 (mass matrix and Coriolis terms),
    on both velocities (coupling, friction, dead-zone direction) and on both accelerations
    (inertia, coupling), and not at all on theta1 (no gravity in the plane of motion, paper
    section 3.2). Leaving theta1 out keeps the learner from memorising "where on the training
    trajectory" it is, which helps it generalise to other reach directions; cos/sin keep the
    feature bounded and periodic.
``"mechanical"`` (our design, for the residual learner)
    Link i's SVR sees the mechanical model's voltage of link i and link i's velocity,
    (v_mech_i, omega_i). Reason: what the mechanical model misses on this arm is the motor
    driver's dead zone, which acts on the sign of the voltage the motion needs (about v_mech_i),
    and the Coulomb friction, which acts on the sign of omega_i (REFERENCE.md section 1). Both
    are functions of these two numbers whatever the posture, the direction or the speed of the
    movement, so data from a few reaches covers every reach of similar size: measured on the
    generalisation study, this is the feature set of the learner that beats the mechanical model
    on held-out reaches (``viscoarm.studies.generalisation``).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError

#: Column order of the state matrix ``X`` (angle [rad], angular velocity [rad/s],
#: angular acceleration [rad/s^2] of links 1 and 2).
STATE_COLUMNS = ("theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2")

#: Names of the feature codes (index = code).
FEATURE_NAMES = STATE_COLUMNS + ("cos_theta2", "sin_theta2", "v_mech1", "v_mech2")
#: Number of feature codes (0 .. N_CODES - 1).
N_CODES = len(FEATURE_NAMES)
#: Length of the mechanical-model coefficient vector of :func:`mechanical_coefficients`.
N_MECH = 7

#: Feature codes of each link's SVR for every feature set (link 1, link 2).
FEATURE_SETS: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "paper": ((0, 2), (1, 3)),
    "extended": ((6, 7, 2, 3, 4, 5), (6, 7, 2, 3, 4, 5)),
    "mechanical": ((8, 2), (9, 3)),
}


def feature_codes(features: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Feature codes (link 1, link 2) of the feature set ``features`` ("paper" or "extended")."""
    if features not in FEATURE_SETS:
        raise ParameterError(
            f"features: expected one of {', '.join(FEATURE_SETS)}, got {features!r}")
    return FEATURE_SETS[features]


def feature_names(codes) -> list[str]:
    """Names of the features with the given codes, e.g. ``["theta1", "omega1"]``."""
    return [FEATURE_NAMES[c] for c in codes]


def uses_mechanical(codes) -> bool:
    """True if any link's feature codes need the mechanical-model coefficients (codes 8, 9)."""
    return any(c in (8, 9) for link in codes for c in (link if np.ndim(link) else [link]))


def mechanical_coefficients(params) -> np.ndarray:
    """The seven numbers of the mechanical-model voltage (codes 8, 9), shape (7,).

    ``(A, J2a, h, B1, B2, g1, g2)`` with ``M11 = A + 2 h cos theta2``, ``M12 = J2a + h cos
    theta2``, ``M22 = J2a`` [kg m^2] (``A = hub1 + J2a + m2 L1^2``, ``h = L1 S2``, the rigid
    model of :mod:`viscoarm.dynamics.rigid`), the viscous friction ``B1, B2`` [N m s/rad] and the
    known chain's torque per volt ``g = Kt servo_gain buffer_gain`` [N m/V]: exactly the model
    of :class:`~viscoarm.control.feedforward.MechanicalFeedforward` (tested).

    Parameters
    ----------
    params : Params
    """
    a, eq = params.arm, params.equipment
    g = (np.asarray(eq.Kt, float) * np.asarray(eq.servo_gain, float)
         * np.asarray(eq.buffer_gain, float))
    return np.array([a.hub1 + a.J2_axis + a.m2_total * a.L1**2, a.J2_axis, a.L1 * a.S2,
                     a.B1, a.B2, g[0], g[1]], dtype=float)


def mechanical_voltage(X: np.ndarray, coef) -> np.ndarray:
    """Mechanical-model feedforward voltage at the state rows ``X`` (features 8, 9).

    ``v = (M(theta2) alpha + c(theta2, omega) + B omega) / g`` (rigid inverse dynamics, paper
    eq. 48-49, plus viscous friction, through the known chain).

    Parameters
    ----------
    X : ndarray, shape (n, 6)
        State rows [rad, rad/s, rad/s^2].
    coef : array_like, shape (7,)
        :func:`mechanical_coefficients`.

    Returns
    -------
    ndarray, shape (n, 2)
        Voltages [V].
    """
    X = np.asarray(X, dtype=float)
    A, J2a, h, B1, B2, g1, g2 = (float(v) for v in np.asarray(coef, float).reshape(N_MECH))
    c2, s2 = np.cos(X[:, 1]), np.sin(X[:, 1])
    w1, w2, a1, a2 = X[:, 2], X[:, 3], X[:, 4], X[:, 5]
    m11, m12 = A + 2.0 * h * c2, J2a + h * c2
    tau1 = m11 * a1 + m12 * a2 - h * s2 * (2.0 * w1 * w2 + w2 * w2) + B1 * w1
    tau2 = m12 * a1 + J2a * a2 + h * s2 * w1 * w1 + B2 * w2
    return np.column_stack([tau1 / g1, tau2 / g2])


def build_features(X: np.ndarray, codes, mechanical=None) -> np.ndarray:
    """Compute one link's features from the state matrix (plain numpy; the reference).

    Parameters
    ----------
    X : ndarray, shape (n, 6)
        State rows in :data:`STATE_COLUMNS` order [rad, rad/s, rad/s^2].
    codes : sequence of int
        Feature codes (see the module table).
    mechanical : array_like, shape (7,), optional
        :func:`mechanical_coefficients`; required by codes 8 and 9.

    Returns
    -------
    ndarray, shape (n, len(codes))
        The features, in the units of the table.
    """
    X = np.asarray(X, dtype=float)
    cols = []
    vm = None
    for c in codes:
        if 0 <= c < 6:
            cols.append(X[:, c])
        elif c == 6:
            cols.append(np.cos(X[:, 1]))
        elif c == 7:
            cols.append(np.sin(X[:, 1]))
        elif c in (8, 9):
            if mechanical is None:
                raise ParameterError("mechanical: expected the mechanical-model coefficients "
                                     "(mechanical_coefficients(params)) for the v_mech "
                                     "features, got None")
            if vm is None:
                vm = mechanical_voltage(X, mechanical)
            cols.append(vm[:, c - 8])
        else:
            raise ParameterError(f"feature code: expected an integer 0..{N_CODES - 1}, got {c!r}")
    return np.column_stack(cols)


def state_matrix(q, qd, qdd) -> np.ndarray:
    """Stack angles, velocities and accelerations into ``X`` in :data:`STATE_COLUMNS` order.

    Parameters
    ----------
    q : array_like, shape (n, 2)
        Angles (theta1, theta2) [rad].
    qd : array_like, shape (n, 2)
        Angular velocities [rad/s].
    qdd : array_like, shape (n, 2)
        Angular accelerations [rad/s^2].

    Returns
    -------
    ndarray, shape (n, 6)
    """
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    for name, a in (("q", q), ("qd", qd), ("qdd", qdd)):
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] != q.shape[0]:
            raise ParameterError(
                f"{name}: expected an array of shape ({q.shape[0]}, 2), got shape {a.shape}")
    return np.column_stack([q, qd, qdd])
