"""Residual SVR feedforward (beyond the paper): mechanical model plus a learned correction.

The paper's SVR learns the whole voltage from that link's (angle, velocity) on the target
trajectory, so it is tied to the trajectory it was trained on. Here the mechanical-model
feedforward (rigid inverse dynamics + viscous friction through the known chain,
:class:`viscoarm.control.feedforward.MechanicalFeedforward`) supplies the part physics
knows, and the SVR learns only what it misses, the *residual*::

    v_FF(q, qd, qdd) = v_mech(q, qd, qdd) + SVR(q, qd, qdd)
    training target:   v_applied - v_mech(q_meas, qd_meas, qdd_meas)

With the measured state, ``v_applied`` is what the arm needed to move that way (an inverse-model
sample, whatever the feedback was doing), so the residual is the dead zone, the Coulomb friction
and the model errors, functions of the state rather than of the trajectory. Measured on the
generalisation study (``viscoarm reproduce``): trained on an excitation set with the
``extended`` features it beats no feedforward on every unseen reach; the paper's learner does
not.
"""
from __future__ import annotations

import numpy as np

from ..control.feedforward import MechanicalFeedforward
from ..errors import ParameterError
from .features import state_matrix
from .feedforward import SVRFeedforwardController
from .svr import SVRFeedforward


def residual_targets(ds, params) -> np.ndarray:
    """Residual voltages v_applied - v_mech(measured state) [V], shape (n, 2)."""
    mech = MechanicalFeedforward(params)
    return np.asarray(ds.volts, float) - mech.voltage(ds.q, ds.qd, ds.qdd)


class ResidualSVRFeedforward:
    """Feedforward = mechanical model + SVR residual (see module docstring).

    Parameters
    ----------
    params : Params
        The controller's model of the arm and chain.
    model : SVRFeedforward
        Fitted on :func:`residual_targets`.
    """

    name = "svr"

    def __init__(self, params, model: SVRFeedforward):
        self.params = params
        self.mech = MechanicalFeedforward(params)
        self.svr = SVRFeedforwardController(model)
        self.model = model

    def plan(self, traj) -> np.ndarray:
        """Voltages [V] (n, 2) for every tick of ``traj`` (target q, qd, qdd)."""
        return self.mech.plan(traj) + self.svr.plan(traj)

    def voltage(self, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Voltage [V] (2,) for one reference sample."""
        return self.mech.voltage(q_ref, qd_ref, qdd_ref) + self.svr.voltage(q_ref, qd_ref, qdd_ref)

    def describe(self) -> dict:
        d = self.svr.describe()
        d["target"] = "residual over the mechanical model"
        return d


def fit_residual(ds, params, **hyper) -> ResidualSVRFeedforward:
    """Fit an :class:`SVRFeedforward` (``hyper`` = its keyword hyperparameters) on the residual
    of dataset ``ds`` and return the feedforward member."""
    if len(ds) < 2:
        raise ParameterError(f"dataset: expected at least 2 samples, got {len(ds)}")
    X = state_matrix(ds.q, ds.qd, ds.qdd)
    model = SVRFeedforward(**hyper).fit(X, residual_targets(ds, params))
    return ResidualSVRFeedforward(params, model)
