"""A learned feedforward's plan for one reference, computed once and replayed.

Studies run one learner on one reference under many loops (the best-tracking search) or run it
with and without its gate (the held-out benchmark). :class:`PlannedFeedforward` holds the
plan's parts for one reference so that the SVR is evaluated once; its ``plan`` returns exactly
what the member's own ``plan`` would (tested), including the residual correction's passage
through the operator loop (:meth:`viscoarm.learning.residual.ResidualSVRFeedforward.in_loop`).
"""
from __future__ import annotations

import copy

import numpy as np

from ..errors import ParameterError
from .features import state_matrix
from .gate import per_movement


class PlannedFeedforward:
    """``base + G(correction)`` for one reference (``G`` = 1 unless a residual in a loop).

    Parameters
    ----------
    base : ndarray, shape (n, 2)
        The part that does not pass through the loop [V] (the mechanical model of a residual
        learner; the whole plan of a voltage learner).
    correction : ndarray, shape (n, 2), optional
        A residual learner's correction [V] (gated or not), or None.
    name : str
        Feedforward name (``"svr"`` for the learners).
    label : str
        What this plan is (e.g. ``"residual/mechanical/excitation (gated)"``).
    """

    def __init__(self, base, correction=None, *, name: str = "svr", label: str = "",
                 loop=None):
        self.base = np.asarray(base, float)
        self.correction = None if correction is None else np.asarray(correction, float)
        self.name = name
        self.label = label
        self.loop = loop

    def in_loop(self, operator) -> "PlannedFeedforward":
        """A copy whose correction passes through ``operator.feedforward_share``."""
        out = copy.copy(self)
        out.loop = operator if self.correction is not None else None
        return out

    def plan(self, traj) -> np.ndarray:
        """The stored plan [V], (n, 2), for the reference it was made for."""
        if len(traj.t) != self.base.shape[0]:
            raise ParameterError(f"traj: expected the reference of this plan "
                                 f"({self.base.shape[0]} ticks), got {len(traj.t)} ticks")
        if self.correction is None:
            return self.base.copy()
        c = self.correction if self.loop is None else self.loop.feedforward_share(self.correction)
        return self.base + c

    def voltage(self, q_ref, qd_ref, qdd_ref):
        raise ParameterError("voltage: expected plan(traj) for a planned feedforward, got a "
                             "per-tick call")

    def describe(self) -> dict:
        return {"name": self.name, "planned": self.label}


def plan_many(member, trajs, label: str = "") -> list[tuple[PlannedFeedforward, PlannedFeedforward,
                                                             np.ndarray]]:
    """Plans of a learned member (``SVRFeedforwardController`` or ``ResidualSVRFeedforward``)
    on every reference of ``trajs`` with one evaluation of the learner.

    Returns
    -------
    list of (raw, gated, gate)
        Per reference: the plan without the gate, the plan with it (as ``member.plan``), and the
        gate applied (n, 2) (per movement for ``gate_scope="movement"``).
    """
    svr = getattr(member, "svr", member)                 # the SVRFeedforwardController
    residual = svr is not member
    X = np.vstack([state_matrix(t.q, t.qd, t.qdd) for t in trajs])
    out_all, gate_all = svr.fast.predict_parts(X)
    res, i = [], 0
    for t in trajs:
        n = len(t.t)
        out, gate = out_all[i:i + n], gate_all[i:i + n]
        i += n
        if getattr(svr.model, "gate_scope", "point") == "movement" and svr.fast.gated:
            gate = per_movement(gate, t.qd, t.qdd)
        if residual:
            base = member.mech.plan(t)
            raw = PlannedFeedforward(base, out, label=f"{label} (no gate)")
            gated = PlannedFeedforward(base, out * gate, label=f"{label} (gated)")
        else:
            raw = PlannedFeedforward(out, label=f"{label} (no gate)")
            gated = PlannedFeedforward(out * gate, label=f"{label} (gated)")
        res.append((raw, gated, gate))
    return res
