"""Joint viscoelasticity seen at the hand (paper Figure 7).

At zero hand force the hand stiffness and viscosity are the congruences (REFERENCE.md section 3)

    K_hand = J^-T R J^-1  [N/m],        B_hand = J^-T D J^-1  [N s/m],

with ``J(q)`` the hand Jacobian (:func:`viscoarm.dynamics.jacobian`; a static hand force F would
add ``-J^-T (dJ^T/dq F) J^-1``, not included). ``params`` may be the robot's
:class:`~viscoarm.params.Params` / :class:`~viscoarm.params.ArmParams` or a human arm's
:class:`~viscoarm.human.segments.ArmSegments` (anything with link lengths ``L1``, ``L2``).
"""
from __future__ import annotations

import numpy as np

from ..dynamics import jacobian
from ..errors import ParameterError

#: |sin(theta2)| below this is treated as the stretched/folded singularity (assumed).
SINGULAR_SIN = 1e-6


def _inv_jacobian(q, params) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (2,):
        raise ParameterError(f"q: expected joint angles of shape (..., 2) [rad], got shape {q.shape}")
    s2 = np.abs(np.sin(q[..., 1]))
    if np.any(s2 < SINGULAR_SIN):
        bad = np.asarray(q).reshape(-1, 2)[np.argmin(s2.reshape(-1))]
        raise ParameterError(f"q: expected postures away from the singularity sin(theta2) = 0, "
                             f"got theta2 = {bad[1]:.6g} rad")
    return np.linalg.inv(jacobian(q, params))


def _congruence(q, A, params) -> np.ndarray:
    Ji = _inv_jacobian(q, params)
    A = np.asarray(A, dtype=float)
    if A.shape[-2:] != (2, 2):
        raise ParameterError(f"matrix: expected shape (..., 2, 2), got {A.shape}")
    K = np.swapaxes(Ji, -1, -2) @ A @ Ji
    return 0.5 * (K + np.swapaxes(K, -1, -2))


def hand_stiffness(q, R, params) -> np.ndarray:
    """Hand stiffness ``K_hand = J^-T R J^-1`` along a trajectory.

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Joint angles [rad] (one row per time step for a trajectory).
    R : array_like, shape (2, 2) or (..., 2, 2)
        Joint stiffness [N m/rad].
    params : Params, ArmParams or ArmSegments
        Link lengths of the arm.

    Returns
    -------
    ndarray, shape (..., 2, 2)
        Hand stiffness in the (x, y) frame of the shoulder [N/m].
    """
    return _congruence(q, R, params)


def hand_viscosity(q, D, params) -> np.ndarray:
    """Hand viscosity ``B_hand = J^-T D J^-1`` along a trajectory.

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Joint angles [rad].
    D : array_like, shape (2, 2) or (..., 2, 2)
        Joint viscosity [N m s/rad].
    params : Params, ArmParams or ArmSegments

    Returns
    -------
    ndarray, shape (..., 2, 2)
        Hand viscosity [N s/m].
    """
    return _congruence(q, D, params)


def ellipse(K):
    """Axes and orientation of the ellipse of a symmetric 2x2 matrix.

    Parameters
    ----------
    K : array_like, shape (..., 2, 2)
        Symmetric matrix, e.g. hand stiffness [N/m].

    Returns
    -------
    major : float or ndarray, shape (...)
        Largest eigenvalue (same unit as K).
    minor : float or ndarray, shape (...)
        Smallest eigenvalue.
    angle : float or ndarray, shape (...)
        Direction of the major axis from the x axis [rad], in (-pi/2, pi/2].
    """
    K = np.asarray(K, dtype=float)
    if K.shape[-2:] != (2, 2):
        raise ParameterError(f"K: expected shape (..., 2, 2), got {K.shape}")
    ev, vec = np.linalg.eigh(0.5 * (K + np.swapaxes(K, -1, -2)))
    v = vec[..., :, 1]
    angle = np.arctan2(v[..., 1], v[..., 0])
    angle = np.where(angle > np.pi / 2, angle - np.pi, angle)
    angle = np.where(angle <= -np.pi / 2, angle + np.pi, angle)
    major, minor = ev[..., 1], ev[..., 0]
    if K.ndim == 2:
        return float(major), float(minor), float(angle)
    return major, minor, angle


def ellipses_along_path(t, q, hand, R, D, params, *, n: int = 7) -> list[dict]:
    """Hand stiffness and viscosity ellipses at ``n`` postures evenly spaced in arc length
    along a hand path (as the paper's Figure 7 draws them).

    Parameters
    ----------
    t : array_like, shape (m,)
        Time [s] of the path samples.
    q : array_like, shape (m, 2)
        Joint angles [rad].
    hand : array_like, shape (m, 2)
        Hand positions [m] (``forward_kinematics(q)``).
    R, D : array_like, shape (2, 2)
        Joint stiffness [N m/rad] and viscosity [N m s/rad].
    params : Params
    n : int
        Number of postures.

    Returns
    -------
    list of dict
        Per posture: ``t`` [s], ``q`` [rad], ``hand`` [m], ``K_hand`` [N/m], ``B_hand``
        [N s/m], ``major``, ``minor`` [N/m] and ``angle_deg`` [deg] of the stiffness ellipse.
    """
    t, q, hand = (np.asarray(a, float) for a in (t, q, hand))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(hand, axis=0), axis=1))])
    idx = np.unique(np.searchsorted(arc, np.linspace(0.0, arc[-1], n)).clip(0, len(q) - 1))
    K = hand_stiffness(q[idx], R, params)
    B = hand_viscosity(q[idx], D, params)
    major, minor, angle = ellipse(K)
    return [{"t": float(t[i]), "q": q[i].tolist(), "hand": hand[i].tolist(),
             "K_hand": K[k].tolist(), "B_hand": B[k].tolist(), "major": float(major[k]),
             "minor": float(minor[k]), "angle_deg": float(np.degrees(angle[k]))}
            for k, i in enumerate(idx)]
