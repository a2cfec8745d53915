"""An LQR baseline designed on the linear model: a static gain on (e, e_dot) that runs as 2x2
R, D matrices in the same controller (and in the fused compiled loop) as the viscoelastic
feedback.

Design (discrete LQR at the controller's sample time, python-control's ``dlqr``) on the
zero-order-hold discretisation of the *rigid* linear arm (:func:`~viscoarm.analysis.linearize`
with ``n_modes=0``) about a posture, state ``x = (q - q_ref, qd - qd_ref)`` [rad, rad/s], input
the DA voltage ``v`` [V]; it minimises ``sum x^T Q x + v^T W v`` with Bryson's weights::

    Q = diag(1/e_max^2, 1/e_max^2, 1/ed_max^2, 1/ed_max^2),   W = diag(1/v_max^2, 1/v_max^2)

and gives ``v = K_p e + K_d e_dot`` (``e = q_ref - q``). In torque, through the known chain
``G = Kt servo buffer``: ``R = G K_p``, ``D = G K_d`` [N m/rad, N m s/rad], full 2x2 matrices
like the viscoelastic ones. What the design leaves out: the link's modes (their states are not
measured), the velocity estimator (the design assumes the true velocity; the controller feeds
it the RC-filtered estimate, as it does the viscoelastic feedback: the loop analysis of
:func:`viscoarm.analysis.viscoelastic_loop` with ``feedback=`` gives the margins that remain),
and the equipment's nonlinearities (:mod:`viscoarm.analysis.linear`).
"""
from __future__ import annotations

import numpy as np

from ..control.feedback import ViscoelasticFeedback, chain_gain
from ..errors import ParameterError, expect
from ..params import Params
from .linear import _control, check_posture, linearize

#: Bryson weights of the LQR baseline; assumed (the paper has no LQR): a tracking error of
#: 5 mrad, a velocity error of 0.1 rad/s and 1 V of command cost alike. With them the design
#: has about the viscoelastic loop's bandwidth on the elbow and a stiffer shoulder, and keeps
#: gain and phase margins above 3 and 35 deg with the 10 Hz velocity filter it did not see
#: (the report's linear-analysis section prints them).
LQR_ERROR_MAX = 1e-2          # rad
LQR_VELOCITY_ERROR_MAX = 0.1  # rad/s
LQR_VOLT_MAX = 1.0            # V


class LQRFeedback(ViscoelasticFeedback):
    """``tau = R e + D e_dot`` with ``R, D`` from an LQR design (:func:`lqr_feedback`).

    A :class:`~viscoarm.control.feedback.ViscoelasticFeedback` (so the controller, the fused
    loop and the loop analysis take it as they are), whose matrices need not be symmetric.

    Parameters
    ----------
    R : array_like (2, 2)
        Stiffness [N m/rad].
    D : array_like (2, 2)
        Damping [N m s/rad].
    design : dict
        JSON-serialisable record of the design (weights, posture, closed-loop poles).
    """

    name = "lqr"

    def __init__(self, R, D, design: dict | None = None):
        super().__init__(R, D)
        self.design = dict(design or {})

    def describe(self) -> dict:
        """JSON-serialisable description (gains and design)."""
        return {"name": self.name, "R": self.R.tolist(), "D": self.D.tolist(),
                "design": self.design}


def lqr_gains(params: Params, q, *, error_max=LQR_ERROR_MAX,
              velocity_error_max=LQR_VELOCITY_ERROR_MAX, volt_max=LQR_VOLT_MAX):
    """The LQR gain ``K = [K_p K_d]`` [V/rad, V s/rad] (2, 4) on the sampled rigid linear arm
    about ``q`` [rad], with the closed-loop poles of the design (z-plane, state feedback).

    Parameters
    ----------
    params : Params
    q : array_like (2,)
        Posture [rad].
    error_max, velocity_error_max, volt_max : float or array_like (2,)
        Bryson's rule [rad], [rad/s], [V] (see the module docstring).
    """
    ct = _control()
    q = check_posture(q, params)
    vals = {}
    for nm, v in (("error_max", error_max), ("velocity_error_max", velocity_error_max),
                  ("volt_max", volt_max)):
        try:
            a = np.broadcast_to(np.asarray(v, float), (2,)).copy()
        except (TypeError, ValueError):
            a = np.array([np.nan, np.nan])
        expect(bool(np.all(np.isfinite(a)) and np.all(a > 0)), nm,
               "a positive number or two (joint 1, joint 2)", v, ParameterError)
        vals[nm] = a
    sys = linearize(params, q, n_modes=0, discrete=True)
    Q = np.diag(np.concatenate([1.0 / vals["error_max"]**2,
                                1.0 / vals["velocity_error_max"]**2]))
    W = np.diag(1.0 / vals["volt_max"]**2)
    K, _, poles = ct.dlqr(sys.A, sys.B, Q, W)
    return np.asarray(K, float), np.asarray(poles), vals


def lqr_feedback(params: Params, q=None, **weights) -> LQRFeedback:
    """The LQR baseline as a feedback object for :func:`viscoarm.control.system.make_controller`
    (``feedback=lqr_feedback(params)``).

    Parameters
    ----------
    params : Params
    q : array_like (2,), optional
        Design posture [rad] (default: the default reach's start, (30 deg, 90 deg)).
    **weights
        ``error_max`` [rad], ``velocity_error_max`` [rad/s], ``volt_max`` [V] (Bryson's rule;
        defaults :data:`LQR_ERROR_MAX`, :data:`LQR_VELOCITY_ERROR_MAX`, :data:`LQR_VOLT_MAX`).

    Examples
    --------
    >>> from viscoarm.analysis import lqr_feedback
    >>> from viscoarm.params import load_params
    >>> fb = lqr_feedback(load_params("paper"))
    >>> fb.name, fb.R.shape, fb.D.shape                  # N m/rad, N m s/rad
    ('lqr', (2, 2), (2, 2))
    """
    if q is None:
        from ..trajectories import Q_START
        q = Q_START
    K, poles, vals = lqr_gains(params, q, **weights)
    G = np.diag(chain_gain(params))
    R = G @ K[:, :2]
    D = G @ K[:, 2:]
    design = {"method": "discrete LQR (python-control dlqr) on the sampled rigid linear arm",
              "posture": np.asarray(q, float).tolist(), "dt": params.sample_time,
              "error_max_rad": vals["error_max"].tolist(),
              "velocity_error_max_rad_s": vals["velocity_error_max"].tolist(),
              "volt_max_V": vals["volt_max"].tolist(), "K_V_per_rad": K[:, :2].tolist(),
              "K_V_s_per_rad": K[:, 2:].tolist(),
              "poles_abs_max": float(np.abs(poles).max())}
    try:
        return LQRFeedback(R, D, design)
    except ParameterError as exc:       # the design gave a gain the feedback class refuses
        raise ParameterError(f"LQR design: expected gains with a positive semi-definite "
                             f"symmetric part, got {exc}") from None
