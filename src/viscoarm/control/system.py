"""The two-degree-of-freedom control system of the paper (section 4, Figures 5 and 9).

Per tick k (``q_meas`` the encoder angles [rad])::

    qd_est   = VelocityEstimator(q_meas)               backward difference + RC filter
    e, ed    = traj.q[k] - q_meas, traj.qd[k] - qd_est
    tau_C    = feedback.torque(e, ed)                  eq. 51, 52 (or PD)
    v_F      = plan[k]                                 feedforward, planned in reset()
    r        = tau_C + chain(v_F)                      torque command of the 2-DOF controller
    u        = operator.step(r, q_meas)  (or u = r)    operator design, eq. 53-59
    volts    = clip(chain^-1(u), +-volt_limit)

``parts`` (volts each, (2,)): ``feedback`` = chain^-1(tau_C), ``feedforward`` = v_F,
``operator`` = chain^-1(u - r) (what the operator loop adds), and ``q_est`` [rad],
``qd_est`` [rad/s]. Before clipping, feedback + feedforward + operator = volts.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from ..errors import ParameterError, expect
from ..params import Params
from .feedback import PDFeedback, ViscoelasticFeedback, torque_to_volts, volts_to_torque
from .feedforward import MechanicalFeedforward, NoFeedforward
from .operators import FC_DIFF, OperatorCompensator
from .velocity import FC_VELOCITY, VelocityEstimator

#: Operator design parameter k of the "proposed" control system. Assumed: the paper gives no
#: value. 0.3 is about half the critical k = 0.68 of the default differentiation filter
#: (:mod:`viscoarm.control.operators`) and keeps the loop stable with +-30 % inertia mismatch; the
#: report's k sweep shows the rest of the range.
DEFAULT_K = 0.3

class ControlSystem:
    """Feedback + feedforward (+ operator design) controller for the I/O-protocol runner.

    Parameters
    ----------
    params : Params
        Sample time, known chain (Kt, servo and buffer gains), DA range.
    traj : Trajectory
        Reference on the controller grid.
    feedback : object
        ``torque(e, ed) -> (2,)`` [N m] (:class:`ViscoelasticFeedback`, :class:`PDFeedback`).
    feedforward : object
        ``name``, ``plan(traj) -> (n, 2)`` [V], ``voltage(...)``.
    operator : OperatorCompensator, optional
        Operator-based loop working in torque; ``None`` for the plain 2-DOF controller.
    velocity : VelocityEstimator, optional
        Default ``VelocityEstimator(dt, fc=10 Hz)`` (assumed cut-off).
    volt_limit : float or array_like (2,), optional
        Output clip [V] (default ``params.equipment.da_range``).
    """

    def __init__(self, params: Params, traj, *, feedback, feedforward, operator=None,
                 velocity=None, volt_limit=None):
        for nm, obj, meth in (("feedback", feedback, "torque"),
                              ("feedforward", feedforward, "plan")):
            expect(callable(getattr(obj, meth, None)), nm, f"an object with a {meth}() method",
                   type(obj).__name__, ParameterError)
        if operator is not None:
            expect(callable(getattr(operator, "step", None)), "operator",
                   "an OperatorCompensator (step(r, q))", type(operator).__name__, ParameterError)
        self.params = params
        self.traj = traj
        self.feedback = feedback
        self.feedforward = feedforward
        self.operator = operator
        self.velocity = VelocityEstimator(params.sample_time) if velocity is None else velocity
        lim = params.equipment.da_range if volt_limit is None else volt_limit
        self.volt_limit = np.broadcast_to(np.asarray(lim, float), (2,)).copy()
        expect(np.all(self.volt_limit > 0), "volt_limit", "a positive voltage [V]", lim,
               ParameterError)
        if operator is not None and getattr(operator, "u_limit", 0) is None:
            operator.u_limit = volts_to_torque(self.volt_limit, params)
        self.label = self._label()
        self.meta: dict = {}
        self._plan = None

    def _label(self) -> str:
        ff = getattr(self.feedforward, "name", type(self.feedforward).__name__)
        fb = getattr(self.feedback, "name", type(self.feedback).__name__)
        s = f"{fb}+ff:{ff}"
        if self.operator is not None:
            s += f"+op:{self.operator.structure}(k={self.operator.k:g})"
        return s

    def reset(self, q0) -> None:
        """Rest at ``q0`` [rad]: estimator and operator states cleared, feedforward planned."""
        q0 = np.asarray(q0, float)
        self.velocity.reset(q0)
        if self.operator is not None:
            self.operator.reset(q0)
        plan = np.asarray(self.feedforward.plan(self.traj), float)
        expect(plan.shape == (len(self.traj.t), 2), "feedforward.plan(traj)",
               f"an array of shape ({len(self.traj.t)}, 2) [V]", plan.shape, ParameterError)
        self._plan = plan

    def step(self, k: int, q_meas) -> tuple[np.ndarray, dict]:
        """Volts (2,) for tick ``k`` and measured angles ``q_meas`` [rad] (2,), and the parts."""
        if self._plan is None:
            raise ParameterError("ControlSystem.step: expected reset(q0) before the first step, "
                                 "got step without reset")
        n = len(self.traj.t)
        if not (0 <= k < n):
            raise ParameterError(f"k: expected a tick index in [0, {n}), got {k!r}")
        q = np.asarray(q_meas, float)
        qd_est = self.velocity.update(q)
        e = self.traj.q[k] - q
        ed = self.traj.qd[k] - qd_est
        tau_c = np.asarray(self.feedback.torque(e, ed), float)
        v_c = torque_to_volts(tau_c, self.params)
        v_f = self._plan[k]
        if self.operator is not None:
            r = tau_c + volts_to_torque(v_f, self.params)
            u = self.operator.step(r, q)
            v_op = torque_to_volts(u - r, self.params)
        else:
            v_op = np.zeros(2)
        volts = np.clip(v_c + v_f + v_op, -self.volt_limit, self.volt_limit)
        parts = {"feedback": v_c, "feedforward": v_f.copy(), "operator": v_op,
                 "q_est": q.copy(), "qd_est": qd_est}
        return volts, parts

    def with_feedforward(self, feedforward) -> "ControlSystem":
        """This controller with another feedforward member, placed in its operator loop as
        :func:`make_controller` places it (``feedforward.in_loop(operator)`` if it has one).

        The copy shares the feedback, velocity estimator and operator objects (``reset``
        re-initialises their state), so a study can run many feedforwards through one
        controller design without rebuilding the operator each time; run the copies one
        after another, not at the same time.
        """
        expect(callable(getattr(feedforward, "plan", None)), "feedforward",
               "an object with a plan() method", type(feedforward).__name__, ParameterError)
        in_loop = getattr(feedforward, "in_loop", None)
        out = copy.copy(self)
        out.feedforward = in_loop(self.operator) if callable(in_loop) else feedforward
        out.label = out._label()
        out.meta = dict(self.meta)
        out._plan = None
        return out

    def describe(self) -> dict:
        """JSON-serialisable description of the controller (logged by the runner)."""
        d = {"label": self.label, "volt_limit": self.volt_limit.tolist(),
             "velocity_fc_hz": getattr(self.velocity, "fc", None)}
        for nm in ("feedback", "feedforward", "operator"):
            obj = getattr(self, nm)
            desc = getattr(obj, "describe", None)
            d[nm] = desc() if callable(desc) else (None if obj is None else type(obj).__name__)
        d.update(getattr(self, "meta", {}))
        return d


def default_feedback_gains(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Viscoelastic gains (R [N m/rad], D [N m s/rad]) of the default study:
    ``viscoarm.human.default_gains(params)`` (Shadmehr & Mussa-Ivaldi 1994 scaled to the robot;
    about [[0.49, 0.093], [0.093, 0.117]] and [[0.076, 0.014], [0.014, 0.017]])."""
    from ..human import default_gains   # imported here: the human package pulls in matplotlib
    R, D = default_gains(params)
    return np.asarray(R, float), np.asarray(D, float)


def make_controller(params: Params, traj, *, feedforward="none", feedback="viscoelastic",
                    k: float | None = None, R=None, D=None, structure: str = "coprime",
                    fc_diff: float | None = FC_DIFF, fc_velocity: float = FC_VELOCITY,
                    nominal=None, volt_limit=None) -> ControlSystem:
    """Build the default control system.

    Parameters
    ----------
    params : Params
    traj : Trajectory
    feedforward : {"none", "mechanical"} or object
        Feedforward member (an object with ``name``, ``plan``, ``voltage``). A member with an
        ``in_loop(operator)`` method (the residual SVR feedforward) is replaced by
        ``in_loop(op)``, the operator loop built here or None: its learned correction then
        passes through :meth:`OperatorCompensator.feedforward_share`.
    feedback : {"viscoelastic", "pd"} or object
        ``"viscoelastic"``: C(e) = D e_dot + R e with R, D (default: the human module's scaled
        gains, :func:`default_feedback_gains`). ``"pd"``: diagonal baseline with the
        diagonals of the same R, D (assumed: the same per-joint stiffness and damping without
        the cross terms).
    k : float, optional
        Operator design parameter in [0, 1); ``None`` for no operator loop.
    R, D : array_like (2, 2), optional
        Override the viscoelastic gains [N m/rad], [N m s/rad].
    structure : {"coprime", "observer", "both"}
        Operator structure (see :mod:`viscoarm.control.operators`); used when ``k`` is given,
        and ``"observer"`` ignores k.
    fc_diff : float or None
        Cut-off of the operator's differentiation filter [Hz] (assumed).
    fc_velocity : float
        Velocity RC filter cut-off [Hz] (assumed 10 Hz).
    nominal : NominalModel, optional
        Model used by the operator (default ``nominal_model(params)``).
    volt_limit : float, optional
        Output clip [V] (default DA range).

    Examples
    --------
    >>> from viscoarm.control.system import make_controller
    >>> from viscoarm.params import load_params
    >>> from viscoarm.trajectories import default_trajectory
    >>> p = load_params("paper")
    >>> traj = default_trajectory(p)
    >>> ctrl = make_controller(p, traj, feedforward="mechanical", k=0.3)
    >>> ctrl.label
    'viscoelastic+ff:mechanical+op:coprime(k=0.3)'
    >>> ctrl.reset(traj.q[0])
    >>> volts, parts = ctrl.step(0, traj.q[0])               # V, and the parts in V
    >>> sorted(parts)
    ['feedback', 'feedforward', 'operator', 'q_est', 'qd_est']
    """
    gains_source = "user"
    if R is None or D is None:
        R0, D0 = default_feedback_gains(params)
        gains_source = "viscoarm.human.default_gains"
        R = R0 if R is None else R
        D = D0 if D is None else D
    if isinstance(feedback, str):
        if feedback == "viscoelastic":
            fb = ViscoelasticFeedback(R, D)
        elif feedback == "pd":
            fb = PDFeedback(np.diag(np.asarray(R, float)), np.diag(np.asarray(D, float)))
        else:
            raise ParameterError(f"feedback: expected 'viscoelastic', 'pd' or an object, got "
                                 f"{feedback!r}")
    else:
        fb = feedback
    if isinstance(feedforward, str):
        if feedforward == "none":
            ff = NoFeedforward()
        elif feedforward == "mechanical":
            ff = MechanicalFeedforward(params)
        else:
            raise ParameterError(f"feedforward: expected 'none', 'mechanical' or an object, got "
                                 f"{feedforward!r}")
    else:
        ff = feedforward
    op = None
    if k is not None:
        expect(isinstance(k, (int, float)) and math.isfinite(k), "k",
               "a number in [0, 1) or None", k, ParameterError)
        op = OperatorCompensator(params, float(k), structure=structure, fc_diff=fc_diff,
                                 nominal=nominal)
    in_loop = getattr(ff, "in_loop", None)
    if callable(in_loop):        # a learned residual: its correction passes through the loop
        ff = in_loop(op)
    cs = ControlSystem(params, traj, feedback=fb, feedforward=ff, operator=op,
                       velocity=VelocityEstimator(params.sample_time, fc_velocity),
                       volt_limit=volt_limit)
    cs.meta = {"gains_source": gains_source}
    return cs
