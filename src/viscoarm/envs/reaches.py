"""Many straight minimum-jerk reaches at once: the vectorised twin of
:func:`viscoarm.trajectories.reach` (the same operations on a leading axis of reaches, so the
same numbers; a test compares them), for the environments' resets."""
from __future__ import annotations

import numpy as np

from ..dynamics.rigid import forward_kinematics, inverse_kinematics, jacobian
from ..errors import ParameterError
from ..trajectories import jacobian_dot, minimum_jerk


def straight_reaches(params, q_start, displacements, duration: float, *,
                     t_hold_before: float = 0.0, t_hold_after: float = 0.0, elbow: float = 1.0):
    """Joint references of M reaches from ``q_start`` [rad] by hand displacements
    ``displacements`` (M, 2) [m], minimum jerk over ``duration`` [s] between holds [s].

    Returns
    -------
    t : ndarray (n,) [s]
    q, qd, qdd : ndarray (M, n, 2) [rad, rad/s, rad/s^2]

    Raises
    ------
    ParameterError
        A reach out of the workspace, through the singularity or beyond the joint or speed
        limits (naming its displacement).
    """
    dt = params.sample_time
    total = t_hold_before + duration + t_hold_after
    t = np.arange(int(round(total / dt)) + 1) * dt
    D = np.asarray(displacements, float).reshape(-1, 2)
    x0 = forward_kinematics(np.asarray(q_start, float), params)
    s, ds, dds = minimum_jerk((t - t_hold_before) / duration)
    x = x0 + s[None, :, None] * D[:, None, :]
    xd = (ds / duration)[None, :, None] * D[:, None, :]
    xdd = (dds / duration**2)[None, :, None] * D[:, None, :]
    try:
        q = inverse_kinematics(x, params, elbow=elbow)
    except ValueError as exc:
        raise ParameterError(f"reach: {exc}") from None
    q = np.unwrap(q, axis=1)
    J = jacobian(q, params)
    det = np.min(np.abs(np.linalg.det(J)), axis=1)
    a = params.arm
    bad = det <= 1e-3 * a.L1 * a.L2
    qd = np.linalg.solve(J, xd[..., None])[..., 0]
    rhs = xdd - (jacobian_dot(q, qd, params) @ qd[..., None])[..., 0]
    qdd = np.linalg.solve(J, rhs[..., None])[..., 0]
    lo, hi, vmax = np.asarray(a.q_min), np.asarray(a.q_max), np.asarray(a.qd_max)
    bad |= np.any((q < lo) | (q > hi) | (np.abs(qd) > vmax), axis=(1, 2))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ParameterError(f"reach: expected a displacement inside the workspace, away from "
                             f"the singularity and within the joint and speed limits, got "
                             f"{D[i].tolist()} m")
    return t, q, qd, qdd
