"""The SVR feedforward as a member of the control system's feedforward family (paper Fig. 5).

Implements the feedforward call shape of ``docs/ARCHITECTURE.md``: ``name``, ``plan(traj)`` and
``voltage(q_ref, qd_ref, qdd_ref)``. As the paper deploys it (section 4.2), the learner's input
is the *target* angle, velocity (and, for the ``extended`` features, acceleration), not the
measured state: a feedforward sees only the reference. Both calls go through the compiled fast
path (:class:`~viscoarm.learning.fast.FastSVRPredictor`), which equals ``SVR.predict`` to 1e-9 V.

A learner with an out-of-distribution gate (:mod:`viscoarm.learning.gate`) is gated here too:
``plan`` applies the gate per movement of the reference (``gate_scope="movement"``) or
pointwise, ``voltage`` pointwise.

The plan of a reference is kept (by the content of its target states): studies and benchmarks
run one controller on one reference many times, and the plan is most of a fast run's work outside
its compiled loop.
"""
from __future__ import annotations

import hashlib

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from ..errors import ParameterError
from .features import state_matrix
from .gate import per_movement
from .svr import SVRFeedforward


class SVRFeedforwardController:
    """Feedforward voltage from a fitted :class:`~viscoarm.learning.svr.SVRFeedforward`.

    Parameters
    ----------
    model : SVRFeedforward
        A fitted learner (from ``fit`` or :func:`~viscoarm.learning.modelfile.load_model`).

    Attributes
    ----------
    name : str
        ``"svr"``.
    model : SVRFeedforward
    fast : FastSVRPredictor
        The compiled evaluator used by :meth:`plan` and :meth:`voltage`.
    """

    name = "svr"
    #: plans kept, by the content of the reference's states (a few references per controller)
    PLANS_KEPT = 8

    def __init__(self, model: SVRFeedforward):
        if not isinstance(model, SVRFeedforward):
            raise ParameterError(
                f"model: expected a fitted SVRFeedforward, got {type(model).__name__}")
        try:
            check_is_fitted(model)
        except NotFittedError:
            raise ParameterError("model: expected a fitted SVRFeedforward, got an unfitted one "
                                 "(call fit or load_model first)") from None
        self.model = model
        self.fast = model.fast_predictor()
        self._plans: dict = {}

    def plan(self, traj) -> np.ndarray:
        """Feedforward voltage for every tick of a reference.

        Parameters
        ----------
        traj : Trajectory-like
            Has ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2], each of shape (n, 2): the target.

        Returns
        -------
        ndarray, shape (n, 2)
            Voltages [V].
        """
        out, gate = self.plan_parts(traj)
        return out * gate

    def plan_parts(self, traj) -> tuple[np.ndarray, np.ndarray]:
        """The learner's output [V] and the gate it is multiplied by in :meth:`plan`, each
        (n, 2), for every tick of ``traj`` (the gate per movement with
        ``gate_scope="movement"``; ones without a gate). Kept by the content of the target
        states (copies are returned)."""
        X = np.ascontiguousarray(state_matrix(traj.q, traj.qd, traj.qdd))
        if not np.all(np.isfinite(X)):
            raise ParameterError("traj: expected finite q, qd, qdd, got NaN or inf")
        # the predictor's arrays are read-only: the parts are a function of X and this predictor
        key = (X.shape, hashlib.blake2b(X.tobytes(), digest_size=16).digest())
        hit = self._plans.get(key)
        if hit is None or hit[0] is not self.fast:
            out, gate = self.fast.predict_parts(X)
            if getattr(self.model, "gate_scope", "point") == "movement" and self.fast.gated:
                gate = per_movement(gate, traj.qd, traj.qdd)
            hit = (self.fast, out, gate)
            if len(self._plans) >= self.PLANS_KEPT:     # bounded; single dict operations only
                self._plans.clear()                     # (threads may share a controller)
            self._plans[key] = hit
        return hit[1].copy(), hit[2].copy()

    def voltage(self, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Feedforward voltage for one tick, shape (2,) [V].

        Parameters
        ----------
        q_ref : array_like, shape (2,)
            Target angles [rad].
        qd_ref : array_like, shape (2,)
            Target angular velocities [rad/s].
        qdd_ref : array_like, shape (2,)
            Target angular accelerations [rad/s^2] (ignored by the ``paper`` features).
        """
        return self.fast.voltage(q_ref, qd_ref, qdd_ref)

    def describe(self) -> dict:
        """JSON-serialisable description (logged by the closed-loop runner)."""
        m = self.model
        return {"name": self.name, "features": m.features, "C": m.C_.tolist(),
                "epsilon": m.epsilon_.tolist(), "gamma_rule": m.gamma if isinstance(m.gamma, str)
                else "fixed", "gamma": m.gamma_.tolist(), "standardize": bool(m.standardize),
                "n_support": m.n_support_.tolist(), "anchor": bool(m.anchor),
                "gate": m.gate, "gate_scope": m.gate_scope}

    def __repr__(self) -> str:
        m = self.model
        return (f"SVRFeedforwardController(features={m.features!r}, C={m.C!r}, "
                f"n_support={m.n_support_.tolist()})")


class PerLinkFeedforward:
    """Link j's voltage from feedforward member j (per-link hyperparameter rules; two members)."""

    name = "svr"

    def __init__(self, members):
        self.members = members

    def in_loop(self, operator) -> "PerLinkFeedforward":
        """The members placed in ``operator``'s loop (see ``ResidualSVRFeedforward.in_loop``)."""
        return PerLinkFeedforward([m.in_loop(operator) if hasattr(m, "in_loop") else m
                                   for m in self.members])

    def plan(self, traj):
        plans = [m.plan(traj) for m in self.members]
        return np.column_stack([plans[0][:, 0], plans[1][:, 1]])

    def voltage(self, q, qd, qdd):
        return np.array([self.members[0].voltage(q, qd, qdd)[0],
                         self.members[1].voltage(q, qd, qdd)[1]])
