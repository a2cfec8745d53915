"""Residual SVR feedforward (beyond the paper): mechanical model plus a learned correction.

The paper's SVR learns the whole voltage from that link's (angle, velocity) on the target
trajectory, so it is tied to the trajectory it was trained on. Here the mechanical-model
feedforward (rigid inverse dynamics + viscous friction through the known chain,
:class:`viscoarm.control.feedforward.MechanicalFeedforward`) supplies the part physics
knows, and the SVR learns only what it misses, the *residual*::

    v_FF(q, qd, qdd) = v_mech(q, qd, qdd) + G[ gate * (SVR(q, qd, qdd) - SVR(q, 0, 0)) ]
    training target:   v_applied - v_mech(q_meas, qd_meas, qdd_meas)

With the measured state, ``v_applied`` is what the arm needed to move that way (an inverse-model
sample, whatever the feedback was doing), so the residual is the dead zone, the Coulomb friction
and the model errors, functions of the state rather than of the trajectory. Three things make it
safe to use on movements it never saw:

- *Zero-phase training states*: the residual target needs the measured acceleration; the
  causal processing of the paper's dataset makes it wrong by more than the residual itself,
  so residual datasets use zero-phase derivatives (:mod:`viscoarm.learning.smoothing`).
- *Anchor and gate* (:class:`~viscoarm.learning.svr.SVRFeedforward` ``anchor``, ``gate``): no
  correction at rest, and none where the training data does not support the input
  (:mod:`viscoarm.learning.gate`), so the feedforward falls back to the mechanical model.
- *The loop it runs in* (``G``, :meth:`ResidualSVRFeedforward.in_loop`): the correction is
  learned on the bare plant (PD data), but the operator loop already cancels part of an input
  disturbance; ``G`` is the part it leaves
  (:meth:`viscoarm.control.operators.OperatorCompensator.feedforward_share`: 1 without the
  loop, ``1 - k`` for ``"coprime"``, the high-pass ``1 - F Delta`` for ``"observer"``). Without
  it the correction is applied 1/(1 - k) times too strongly inside the proposed controller.

:func:`viscoarm.control.system.make_controller` places the member in its loop.
"""
from __future__ import annotations

import copy

import numpy as np

from ..control.feedforward import MechanicalFeedforward
from ..errors import ParameterError
from .features import mechanical_coefficients, state_matrix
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
    loop : OperatorCompensator, optional
        The operator loop the feedforward runs in (None: none); see :meth:`in_loop`.
    """

    name = "svr"

    def __init__(self, params, model: SVRFeedforward, loop=None):
        self.params = params
        self.mech = MechanicalFeedforward(params)
        self.svr = SVRFeedforwardController(model)
        self.model = model
        self.loop = loop

    def in_loop(self, operator) -> "ResidualSVRFeedforward":
        """This feedforward inside ``operator``'s loop (an ``OperatorCompensator`` or None): its
        correction passes through ``operator.feedforward_share`` (module docstring)."""
        out = copy.copy(self)
        out.loop = operator
        return out

    def correction_parts(self, traj) -> tuple[np.ndarray, np.ndarray]:
        """The learned correction before the gate and the loop, and the gate, each (n, 2)
        (``SVRFeedforwardController.plan_parts``)."""
        return self.svr.plan_parts(traj)

    def through_loop(self, correction) -> np.ndarray:
        """``G(correction)`` [V], (n, 2): what of it the feedforward supplies in its loop."""
        correction = np.asarray(correction, float)
        return correction if self.loop is None else self.loop.feedforward_share(correction)

    def plan(self, traj) -> np.ndarray:
        """Voltages [V] (n, 2) for every tick of ``traj`` (target q, qd, qdd)."""
        return self.mech.plan(traj) + self.through_loop(self.svr.plan(traj))

    def voltage(self, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Voltage [V] (2,) for one reference sample (pointwise gate; the loop's share only
        when it is a static gain, i.e. no loop or ``"coprime"``: use :meth:`plan` otherwise)."""
        c = self.svr.voltage(q_ref, qd_ref, qdd_ref)
        if self.loop is not None:
            gain = self.loop.static_feedforward_share()
            if gain is None:
                raise ParameterError(f"voltage: expected a loop whose share of the correction "
                                     f"is a static gain (none or 'coprime'), got "
                                     f"{self.loop.structure!r}; use plan(traj)")
            c = gain * c
        return self.mech.voltage(q_ref, qd_ref, qdd_ref) + c

    def describe(self) -> dict:
        d = self.svr.describe()
        d["target"] = "residual over the mechanical model"
        d["loop_share"] = ("1 (no operator loop)" if self.loop is None
                           else self.loop.feedforward_share_text())
        return d


def fit_residual(ds, params, **hyper) -> ResidualSVRFeedforward:
    """Fit an :class:`SVRFeedforward` (``hyper`` = its keyword hyperparameters) on the residual
    of dataset ``ds`` and return the feedforward member.

    ``anchor`` defaults to True here (no correction at rest); with ``features="mechanical"``
    the mechanical-model coefficients come from ``params``."""
    if len(ds) < 2:
        raise ParameterError(f"dataset: expected at least 2 samples, got {len(ds)}")
    hyper = {"anchor": True, **hyper}
    if hyper.get("features") == "mechanical" and hyper.get("mechanical") is None:
        hyper["mechanical"] = tuple(mechanical_coefficients(params).tolist())
    X = state_matrix(ds.q, ds.qd, ds.qdd)
    model = SVRFeedforward(**hyper).fit(X, residual_targets(ds, params))
    return ResidualSVRFeedforward(params, model)
