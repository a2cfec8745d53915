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
====  ===============  ==========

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
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError

#: Column order of the state matrix ``X`` (angle [rad], angular velocity [rad/s],
#: angular acceleration [rad/s^2] of links 1 and 2).
STATE_COLUMNS = ("theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2")

#: Names of the feature codes (index = code).
FEATURE_NAMES = STATE_COLUMNS + ("cos_theta2", "sin_theta2")

#: Feature codes of each link's SVR for every feature set (link 1, link 2).
FEATURE_SETS: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "paper": ((0, 2), (1, 3)),
    "extended": ((6, 7, 2, 3, 4, 5), (6, 7, 2, 3, 4, 5)),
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


def build_features(X: np.ndarray, codes) -> np.ndarray:
    """Compute one link's features from the state matrix (plain numpy; the reference).

    Parameters
    ----------
    X : ndarray, shape (n, 6)
        State rows in :data:`STATE_COLUMNS` order [rad, rad/s, rad/s^2].
    codes : sequence of int
        Feature codes (see the module table).

    Returns
    -------
    ndarray, shape (n, len(codes))
        The features, in the units of the table.
    """
    X = np.asarray(X, dtype=float)
    cols = []
    for c in codes:
        if 0 <= c < 6:
            cols.append(X[:, c])
        elif c == 6:
            cols.append(np.cos(X[:, 1]))
        elif c == 7:
            cols.append(np.sin(X[:, 1]))
        else:
            raise ParameterError(f"feature code: expected an integer 0..7, got {c!r}")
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
