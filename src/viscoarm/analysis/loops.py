"""The loops of the paper's controller as python-control systems, on the sampled linear arm.

Everything here is discrete at the controller's sample time ``dt`` and exact for the sampled
loop the simulated equipment runs: the angles are read at ``t_k``, the command computed from
them is held over ``[t_k, t_k+1)`` (the zero-order hold of :func:`viscoarm.analysis.linearize`
with ``discrete=True``: on average half a tick of delay), plus ``delay_ticks`` whole ticks of
computation delay (0 in the simulated equipment; a real PC loop whose DA output lags a tick
would use 1). The blocks, per joint where diagonal:

- ``P(z)``: the linear arm and its drive chain (:func:`~viscoarm.analysis.linear.linearize`),
  volts [V] -> joint angles [rad];
- ``V(z) = a (z - 1) / (dt (z - (1 - a)))``: the velocity estimator (backward difference
  through the RC filter, :class:`viscoarm.control.velocity.VelocityEstimator`), angles [rad] ->
  ``qd_est`` [rad/s];
- the viscoelastic feedback (paper eq. 51, 52) ``tau = R (q_ref - q) + D (qd_ref - qd_est)``
  [N m], turned into volts through the *known* chain ``v = tau / (Kt servo buffer)``
  (:func:`viscoarm.control.feedback.chain_gain`);
- the operator loop (paper eq. 53-59, Figure 9b, ``"coprime"`` structure of
  :class:`viscoarm.control.operators.OperatorCompensator`): ``u = (r - k S(y)) / (1 - k)`` in
  torque, ``S`` the operator's own filtered inverse of the nominal plant.

:func:`viscoelastic_loop` returns a :class:`Loop` with the loop transfer broken at the plant
input ``L(z) = K(z) P(z)`` (negative feedback convention, ``u = -K y`` + reference terms), the
per-joint loop-at-a-time transfers (the other joint's loop closed), the closed loop from the
reference ``(q_ref, qd_ref)`` to the angles, and the complementary sensitivity
``T = L (I + L)^-1`` at the plant output. ``control.margins``, ``control.bode_plot``,
``control.nyquist_plot`` and ``control.step_response`` work on all of them.

:func:`operator_loop` is the operator loop alone on the paper's nominal plant (eq. 53):
``L_op = k/(1 - k) S P_hat`` per joint, the loop whose stability is the unimodularity of
``M = A N_hat + B D_hat`` (eq. 58, 59). Its gain margin gives the critical k
(:func:`critical_k`), independently of the root-radius bisection of
:meth:`viscoarm.control.operators.CoprimeFactorisation.critical_k` (the plant here is
python-control's own zero-order-hold discretisation of ``m_hat s^2 + B s``; a test compares the
two).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..control.feedback import ViscoelasticFeedback, chain_gain
from ..control.operators import FC_DIFF, CoprimeFactorisation
from ..control.velocity import FC_VELOCITY, rc_coefficient
from ..dynamics.nominal import nominal_model
from ..errors import ParameterError, expect
from ..params import Params
from .linear import _control, linearize


@dataclass
class Loop:
    """A closed loop of the controller around the sampled linear arm (python-control systems).

    Attributes
    ----------
    plant : control.StateSpace
        ``P(z)``, inputs ``v1, v2`` [V], outputs ``theta1, theta2`` [rad].
    controller : control.StateSpace
        Feedback path ``K(z)`` from the angles [rad] to the command [V] (negative feedback:
        the controller applies ``-K y`` plus its reference terms).
    loop : control.StateSpace
        ``L(z) = K(z) P(z)`` broken at the plant input (2x2).
    loop_at_a_time : list of control.StateSpace
        ``L_j`` (SISO): joint j's loop broken at its input with the other joint's loop closed;
        the transfer whose gain and phase margins are the joint's.
    closed : control.StateSpace
        Inputs ``q_ref1, q_ref2, qd_ref1, qd_ref2`` [rad, rad/s], outputs the angles [rad].
    complementary : control.StateSpace
        ``T = P K (I + P K)^-1`` (2x2), how the feedback makes the angles follow at the plant
        output; its diagonal gives the closed-loop bandwidth.
    dt : float
        Sample time [s].
    description : dict
        The gains and settings (JSON-serialisable).
    """

    plant: object
    controller: object
    loop: object
    loop_at_a_time: list
    closed: object
    complementary: object
    dt: float
    description: dict

    def closed_poles(self) -> np.ndarray:
        """Poles of the closed loop (discrete, z-plane)."""
        return np.asarray(self.closed.poles())

    def stable(self) -> bool:
        """All closed-loop poles strictly inside the unit circle."""
        return bool(np.abs(self.closed_poles()).max(initial=0.0) < 1.0)


@lru_cache(maxsize=32)
def velocity_filter(dt: float, fc: float = FC_VELOCITY):
    """``V(z)`` of :class:`~viscoarm.control.velocity.VelocityEstimator` for both joints
    (diagonal, angles [rad] -> velocity estimate [rad/s])."""
    ct = _control()
    a = rc_coefficient(fc, dt)
    v = ct.tf([a, -a], [dt, -dt * (1.0 - a)], dt)
    return _diagonal([v, v], ["theta1", "theta2"], ["qd_est1", "qd_est2"], "velocity")


def _diagonal(tfs, inputs, outputs, name):
    """A diagonal MIMO state-space system of SISO transfer functions (each converted alone:
    python-control converts MIMO transfer functions only with Slycot)."""
    ct = _control()
    return ct.ss(ct.append(*[ct.ss(t) for t in tfs]), inputs=inputs, outputs=outputs, name=name)


def _delay(ticks: int, dt: float):
    ct = _control()
    expect(isinstance(ticks, (int, np.integer)) and not isinstance(ticks, bool) and ticks >= 0,
           "delay_ticks", "an integer >= 0", ticks, ParameterError)
    one = ct.tf([1.0], [1.0] + [0.0] * int(ticks), dt)
    return _diagonal([one, one], ["u1", "u2"], ["v1", "v2"], "delay")


def _feedback_gains(params: Params, R, D, feedback) -> tuple[np.ndarray, np.ndarray, str]:
    if feedback is not None:
        expect(isinstance(feedback, ViscoelasticFeedback), "feedback",
               "a ViscoelasticFeedback, PDFeedback or LQR feedback (2x2 R, D)",
               type(feedback).__name__, ParameterError)
        return (np.asarray(feedback.R, float), np.asarray(feedback.D, float),
                getattr(feedback, "name", "viscoelastic"))
    if R is None or D is None:
        from ..control.system import default_feedback_gains
        R0, D0 = default_feedback_gains(params)
        R = R0 if R is None else R
        D = D0 if D is None else D
    fb = ViscoelasticFeedback(R, D)        # validates shape, finiteness, definiteness
    return fb.R, fb.D, "viscoelastic"


def _assemble(params, plant, K_y, K_ref, description, dt):
    """The :class:`Loop` of ``u = K_ref [q_ref; qd_ref] - K_y y`` around ``plant``."""
    ct = _control()
    L = ct.series(plant, K_y)                 # P first, then K: L = K P (2x2, at the input)
    L.name = "loop"
    lat = []
    for j in range(2):
        close = np.zeros((2, 2))
        close[1 - j, 1 - j] = 1.0             # the other joint's loop closed
        Lj = ct.feedback(L, close)
        lat.append(ct.ss(Lj[j, j], name=f"loop_joint{j + 1}"))
    # u = K_ref r - K_y y, y = P u: the closed loop from r to y
    sum_u = ct.summing_junction(inputs=["ur", "uy"], outputs="u", dimension=2, name="sum_u")
    kr = ct.ss(K_ref, name="kref", inputs=[f"r{i}" for i in range(4)],
               outputs=["ur[0]", "ur[1]"])
    ky = ct.ss(-1.0 * K_y, name="ky", inputs=["y[0]", "y[1]"], outputs=["uy[0]", "uy[1]"])
    pl = ct.ss(plant, name="plant", inputs=["u[0]", "u[1]"], outputs=["y[0]", "y[1]"])
    closed = ct.interconnect([kr, ky, pl, sum_u],
                             inplist=[f"r{i}" for i in range(4)], outlist=["y[0]", "y[1]"],
                             inputs=["q_ref1", "q_ref2", "qd_ref1", "qd_ref2"],
                             outputs=["theta1", "theta2"], name="closed_loop")
    PK = ct.series(K_y, plant)                # P K: at the plant output
    T = ct.feedback(PK, np.eye(2))
    T.name = "complementary"
    return Loop(plant=plant, controller=K_y, loop=L, loop_at_a_time=lat, closed=closed,
                complementary=T, dt=dt, description=description)


def viscoelastic_loop(params: Params, q, *, R=None, D=None, feedback=None, gain: float = 1.0,
                      n_modes: int | None = None, fc_velocity: float = FC_VELOCITY,
                      delay_ticks: int = 0, k: float | None = None,
                      fc_diff: float | None = FC_DIFF) -> Loop:
    """The viscoelastic feedback loop (paper eq. 51, 52) about posture ``q``, with the velocity
    RC filter and the sampling delay, optionally inside the operator loop.

    Parameters
    ----------
    params : Params
    q : array_like (2,)
        Posture [rad] of the linearisation.
    R, D : array_like (2, 2), optional
        Stiffness [N m/rad] and viscosity [N m s/rad] (default: the study's default gains,
        :func:`viscoarm.control.system.default_feedback_gains`).
    feedback : ViscoelasticFeedback, optional
        Instead of ``R, D``: a feedback object with 2x2 ``R, D`` (PD, LQR).
    gain : float
        Factor on R and D together (1: the design; the gain margin of the loop is the factor
        at which it loses stability).
    n_modes : int, optional
        Retained modes of link 2 (default ``params.arm.n_modes``).
    fc_velocity : float
        RC cut-off of the velocity estimator [Hz] (assumed 10 Hz).
    delay_ticks : int
        Whole ticks of computation delay on the command (0: the simulated equipment).
    k : float, optional
        Operator design parameter in [0, 1): the feedback inside the operator loop
        ``u = (r - k S(y)) / (1 - k)`` (the proposed controller without feedforward); None: the
        feedback alone.
    fc_diff : float or None
        Cut-off of the operator's differentiation filter [Hz] (assumed 10 Hz).

    Returns
    -------
    Loop

    Examples
    --------
    >>> import control
    >>> from viscoarm.analysis import margins, viscoelastic_loop
    >>> from viscoarm.params import load_params
    >>> loop = viscoelastic_loop(load_params("paper"), (0.5236, 1.5708), n_modes=0)
    >>> loop.stable()
    True
    >>> gm, pm, wg, wp = control.margin(loop.loop_at_a_time[1])   # elbow: factor, deg, rad/s
    >>> round(float(gm), 2), round(float(pm), 1)
    (5.17, 43.9)
    >>> m = margins(loop.loop_at_a_time[1])     # the same, and robust to a stiff mode
    >>> round(m["gain_margin"], 2), round(m["phase_crossover_hz"], 2)
    (5.17, 14.24)
    """
    ct = _control()
    expect(isinstance(gain, (int, float)) and np.isfinite(gain) and gain > 0, "gain",
           "a positive factor on R and D", gain, ParameterError)
    Rm, Dm, fb_name = _feedback_gains(params, R, D, feedback)
    dt = params.sample_time
    plant = linearize(params, q, n_modes=n_modes, discrete=True)
    n_plant_modes = plant.nstates // 2 - 2
    if delay_ticks:
        plant = ct.series(_delay(delay_ticks, dt), plant)
        plant.name = "arm_delayed"
    K_y, K_ref = feedback_path(params, Rm, Dm, gain=gain, fc_velocity=fc_velocity, k=k,
                               fc_diff=fc_diff)
    desc = {"feedback": fb_name, "R": (gain * Rm).tolist(), "D": (gain * Dm).tolist(),
            "gain": float(gain), "fc_velocity_hz": float(fc_velocity), "dt": dt,
            "delay_ticks": int(delay_ticks), "posture": np.asarray(q, float).tolist(),
            "n_modes": int(n_plant_modes), "k": k,
            "fc_diff_hz": fc_diff if k is not None else None}
    return _assemble(params, plant, K_y, K_ref, desc, dt)


def feedback_path(params: Params, R, D, *, gain: float = 1.0, fc_velocity: float = FC_VELOCITY,
                  k: float | None = None, fc_diff: float | None = FC_DIFF):
    """The controller's feedback path ``K_y`` (angles [rad] -> command [V], negative feedback)
    and reference path ``K_ref`` (``(q_ref, qd_ref)`` -> command [V]) for gains ``R, D``
    [N m/rad, N m s/rad] scaled by ``gain``, with the velocity estimator and, for ``k`` not
    None, inside the operator loop ``u = (r - k S(y)) / (1 - k)`` (module docstring)."""
    ct = _control()
    dt = params.sample_time
    Ginv = np.diag(1.0 / chain_gain(params))
    Rm, Dm = np.asarray(R, float), np.asarray(D, float)
    V = velocity_filter(dt, fc_velocity)
    Kp = ct.ss([], [], [], gain * Ginv @ Rm, dt=dt)
    Kd = ct.ss([], [], [], gain * Ginv @ Dm, dt=dt)
    K_y = ct.parallel(Kp, ct.series(V, Kd))
    K_ref = ct.ss([], [], [], np.hstack([gain * Ginv @ Rm, gain * Ginv @ Dm]), dt=dt)
    if k is not None:
        expect(isinstance(k, (int, float)) and 0.0 <= k < 1.0, "k",
               "a design parameter in [0, 1) (eq. 58, 59)", k, ParameterError)
        S = operator_S(params, k, fc_diff)            # angle [rad] -> torque [N m]
        # u = (r - k S y) / (1 - k) with r = tau_C: in volts through the known chain
        Kop = ct.series(S, ct.ss([], [], [], Ginv * (k / (1.0 - k)), dt=dt))
        scale = ct.ss([], [], [], np.eye(2) / (1.0 - k), dt=dt)
        K_y = ct.parallel(ct.series(K_y, scale), Kop)
        K_ref = ct.series(K_ref, scale)
    K_y = ct.ss(K_y, inputs=["theta1", "theta2"], outputs=["v1", "v2"], name="controller")
    return K_y, K_ref


def closed_loop_poles(plant, K_y, gain: float = 1.0) -> np.ndarray:
    """Poles of ``u = -gain K_y y`` around ``plant`` (both discrete state-space systems, K_y
    from angles to volts), from the closed-loop state matrix (numpy; cheap for sweeps)."""
    Ap, Bp, Cp = (np.asarray(M, float) for M in (plant.A, plant.B, plant.C))
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (K_y.A, K_y.B, K_y.C, K_y.D))
    nk = Ak.shape[0]
    top = np.hstack([Ap - gain * Bp @ Dk @ Cp, -gain * Bp @ Ck]) if nk else Ap - gain * Bp @ Dk @ Cp
    if not nk:
        return np.linalg.eigvals(top)
    A = np.vstack([top, np.hstack([Bk @ Cp, Ak])])
    return np.linalg.eigvals(A)


def operator_S(params: Params, k: float, fc_diff: float | None = FC_DIFF, nominal=None):
    """The operator ``S`` of the design (eq. 54), angles [rad] -> torque [N m], per joint, as a
    python-control system (coefficients of :class:`~viscoarm.control.operators.CoprimeFactorisation`;
    S does not depend on k, which only scales it in A = k S)."""
    if nominal is None:
        return _operator_S(params, fc_diff)
    return _build_S(nominal, params.sample_time, fc_diff)


@lru_cache(maxsize=32)
def _operator_S(params: Params, fc_diff):
    return _build_S(nominal_model(params), params.sample_time, fc_diff)


def _build_S(nominal, dt, fc_diff):
    ct = _control()
    ops = CoprimeFactorisation(nominal, dt, 0.5, fc_diff)
    tfs = [ct.tf(ops.S.b[j], ops.S.a[j], dt) for j in range(2)]
    return _diagonal(tfs, ["y1", "y2"], ["s1", "s2"], "S")


def nominal_plant(params: Params, nominal=None) -> list:
    """The paper's nominal plant ``m_hat s^2 + B s`` per joint (eq. 53, 57), torque [N m] ->
    angle [rad], discretised by python-control's zero-order hold at the sample time (SISO
    transfer functions, joint 1 and joint 2)."""
    ct = _control()
    nominal = nominal_model(params) if nominal is None else nominal
    return [ct.c2d(ct.tf([1.0], [float(nominal.m_hat[j]), float(nominal.B[j]), 0.0]),
                   params.sample_time, method="zoh") for j in range(2)]


def operator_loop(params: Params, k: float, *, fc_diff: float | None = FC_DIFF,
                  nominal=None) -> list:
    """The operator loop alone on the nominal plant, per joint: ``L_op = k/(1 - k) S P_hat``
    (SISO, the integrator of ``P_hat`` cancelled against the zero of ``S`` by ``minreal``).

    The loop ``u = (r - k S P_hat u) / (1 - k)`` is ``M u = r`` with ``M = (1 - k) + k S P_hat``
    (eq. 58, 59): stable exactly when ``1 + L_op`` has no zero outside the unit circle, i.e.
    when ``M`` is unimodular.
    """
    ct = _control()
    expect(isinstance(k, (int, float)) and 0.0 <= k < 1.0, "k",
           "a design parameter in [0, 1) (eq. 58, 59)", k, ParameterError)
    S = operator_S(params, k, fc_diff, nominal)
    P = nominal_plant(params, nominal)
    out = []
    for j in range(2):
        Sj = ct.tf(S[j, j])
        L = ct.minreal(Sj * P[j], tol=1e-9, verbose=False) * (k / (1.0 - k))
        out.append(L)
    return out


def critical_k(params: Params, *, fc_diff: float | None = FC_DIFF, nominal=None) -> dict:
    """Critical k of the operator loop from python-control's gain margin of ``S P_hat``.

    With ``g = k / (1 - k)`` the loop ``1 + g S P_hat`` loses stability at ``g = GM`` (the gain
    margin of ``S P_hat``), so ``k_crit = GM / (1 + GM)``; the smaller over the two joints.

    Returns
    -------
    dict
        ``{"k_crit": float, "per_joint": [k1, k2], "gain_margin": [GM1, GM2],
        "crossover_hz": [f1, f2]}`` (phase crossover frequencies [Hz]).
    """
    ct = _control()
    Ls = operator_loop(params, 0.5, fc_diff=fc_diff, nominal=nominal)   # g = 1: L = S P_hat
    gms, fs, ks = [], [], []
    for L in Ls:
        gm, _, wg, _ = ct.margin(L)
        gms.append(float(gm))
        fs.append(float(wg) / (2 * np.pi))
        ks.append(float(gm / (1.0 + gm)) if np.isfinite(gm) else 1.0)
    return {"k_crit": min(ks), "per_joint": ks, "gain_margin": gms, "crossover_hz": fs}
