"""The numbers of a linear analysis: margins, bandwidth, flexible-mode damping, critical k.

:func:`margins` is python-control's ``stability_margins`` on the loop's frequency response
(an FRD evaluated from the state-space system on a dense grid up to the Nyquist frequency),
plus the Nyquist frequency itself, where a discrete loop is real and often crosses -180 deg (the
grid's interior search cannot see a crossing at its end point). Why not ``control.margin`` on
the state-space loop directly: it converts the loop to a transfer function and finds the
crossings as polynomial roots, which fails when the sampled arm keeps a mode that decays within
a tick (the paper preset's free-joint mode at 3.3 kHz has discrete poles at |z| ~ 1e-18): it
then reports spurious crossings (for the elbow a gain margin of 0.62 at 3.6 Hz instead of 5.2
at 14 Hz). On the rigid arm both agree (a test).

:func:`analyze` gathers, per joint, the gain and phase margins and the closed-loop bandwidth of
the feedback loop alone and of the proposed loop (the feedback inside the operator loop, k),
the damping of each retained flexible mode in closed loop, the factor on R and D at which each
loop loses stability, and the critical k: from python-control's gain margin of the operator
loop on the nominal plant (:func:`viscoarm.analysis.loops.critical_k`), from the operator
design's own root-radius bisection (:meth:`~viscoarm.control.operators.CoprimeFactorisation.critical_k`)
and, for the whole proposed loop on the linear arm, by bisection on its closed-loop poles.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..control.operators import FC_DIFF, CoprimeFactorisation
from ..control.velocity import FC_VELOCITY
from ..dynamics.nominal import nominal_model
from ..errors import ParameterError, expect
from ..params import Params
from .linear import _control, check_posture, linear_matrices
from .loops import (Loop, closed_loop_poles, critical_k, feedback_path, viscoelastic_loop,
                    _feedback_gains)

#: Frequency grid of :func:`margins` and :func:`bandwidth`: points per decade and decades below
#: the Nyquist frequency (assumed: the crossings are refined by python-control's root finder on
#: the interpolated response; 200 per decade gives the margins of 800 per decade to 1e-9).
GRID_PER_DECADE = 200
GRID_DECADES = 4.0


def frequency_grid(dt: float) -> np.ndarray:
    """Log-spaced angular frequencies [rad/s] up to the Nyquist frequency pi/dt."""
    top = math.pi / dt
    n = int(GRID_PER_DECADE * GRID_DECADES) + 1
    return np.logspace(math.log10(top) - GRID_DECADES, math.log10(top), n)


def margins(L, *, omega=None) -> dict:
    """Gain and phase margins of a discrete SISO loop transfer ``L`` (negative feedback).

    Parameters
    ----------
    L : control.StateSpace or TransferFunction
        Discrete SISO loop transfer (e.g. ``Loop.loop_at_a_time[j]``).
    omega : array_like, optional
        Grid [rad/s] (default :func:`frequency_grid`).

    Returns
    -------
    dict
        ``gain_margin`` (factor; inf if the phase never crosses -180 deg), ``gain_margin_db``,
        ``phase_crossover_hz`` (where the gain margin is read), ``phase_margin_deg``,
        ``gain_crossover_hz``, ``stability_margin`` (least distance of the Nyquist curve to
        -1), python-control's selection (the gain margin nearest 1 in log, the phase margin
        smallest in magnitude).
    """
    ct = _control()
    dt = float(L.dt)
    expect(dt > 0, "L", "a discrete loop transfer", f"dt={L.dt!r}", ParameterError)
    w = frequency_grid(dt) if omega is None else np.asarray(omega, float)
    gm, pm, sm, w180, wc, ws = ct.stability_margins(ct.frd(L, w), returnall=True)
    gm, w180 = list(np.atleast_1d(gm)), list(np.atleast_1d(w180))
    end = complex(np.squeeze(L(-1.0)))                 # z = -1: the Nyquist frequency
    if end.real < 0 and abs(end.imag) <= 1e-9 * max(abs(end), 1e-300):
        gm.append(1.0 / abs(end))
        w180.append(math.pi / dt)
    gm = np.asarray(gm, float)
    pm = np.atleast_1d(np.asarray(pm, float))
    out = {"gain_margin": math.inf, "gain_margin_db": math.inf, "phase_crossover_hz": None,
           "phase_margin_deg": math.inf, "gain_crossover_hz": None,
           "stability_margin": float(np.min(sm)) if np.size(sm) else None}
    if gm.size:
        with np.errstate(divide="ignore"):
            i = int(np.argmin(np.abs(np.log(gm))))
        out.update(gain_margin=float(gm[i]), gain_margin_db=float(20 * np.log10(gm[i])),
                   phase_crossover_hz=float(w180[i]) / (2 * math.pi))
    if pm.size:
        i = int(np.argmin(np.abs(pm)))
        out.update(phase_margin_deg=float(pm[i]),
                   gain_crossover_hz=float(np.atleast_1d(wc)[i]) / (2 * math.pi))
    return out


def bandwidth(T, *, omega=None, dbdrop: float = -3.0) -> float:
    """First frequency [Hz] where the discrete SISO ``T`` drops ``dbdrop`` dB below its DC gain
    (``inf`` if it never does up to the Nyquist frequency). Computed from the frequency
    response: python-control 0.10's ``bandwidth`` evaluates a discrete system at z = j omega."""
    dt = float(T.dt)
    w = frequency_grid(dt) if omega is None else np.asarray(omega, float)
    dc = abs(complex(np.squeeze(T(1.0))))
    level = dc * 10 ** (dbdrop / 20.0)

    def f(x):
        return abs(complex(np.squeeze(T(np.exp(1j * x * dt))))) - level
    mag = np.abs(np.squeeze(T(np.exp(1j * w * dt))))
    below = np.nonzero(mag < level)[0]
    if not below.size:
        return math.inf
    i = int(below[0])
    if i == 0:
        return float(w[0]) / (2 * math.pi)
    return brentq(f, w[i - 1], w[i]) / (2 * math.pi)


def flexible_modes(params: Params, q, *, n_modes: int | None = None) -> list[dict]:
    """The retained flexible modes of the linear arm at rest about ``q``, free joints: natural
    frequency [Hz] and damping ratio of each complex pair of the continuous model, slowest
    first (the rigid-body and friction poles are real)."""
    A, _, _, _ = linear_matrices(params, q, n_modes=n_modes)
    lam = np.linalg.eigvals(A)
    pairs = sorted((s for s in lam if s.imag > 1e-6), key=abs)
    return [{"mode": i + 1, "s": complex(s), "frequency_hz": float(abs(s) / (2 * math.pi)),
             "damping": float(-s.real / abs(s))} for i, s in enumerate(pairs)]


def closed_loop_mode(loop: Loop, s_open: complex, dt: float) -> dict:
    """The closed-loop pole of ``loop`` that continues the open-loop flexible mode ``s_open``
    [1/s]: each discrete pole ``z`` is mapped to ``s = ln(z) / dt + 2 pi j m / dt`` with the
    alias ``m`` nearest ``s_open`` (a mode above the Nyquist frequency is aliased in the
    sampled loop), and the pole nearest ``s_open`` is taken. A mode with ``|exp(s_open dt)|``
    below 1e-9 decays within a tick: the sampled loop cannot act on it (its discrete poles are
    below the eigenvalue solver's resolution), and it is reported unchanged."""
    z_open = np.exp(s_open * dt)
    if abs(z_open) < 1e-9:
        return {"frequency_hz": float(abs(s_open) / (2 * math.pi)),
                "damping": float(-s_open.real / abs(s_open)), "decays_within_tick": True}
    best, best_d = None, math.inf
    for z in loop.closed_poles():
        if abs(z) < 1e-12:
            continue
        s = np.log(complex(z)) / dt
        m = round((s_open.imag - s.imag) * dt / (2 * math.pi))
        s = s + 2j * math.pi * m / dt
        d = abs(s - s_open)
        if d < best_d:
            best, best_d = s, d
    return {"frequency_hz": float(abs(best) / (2 * math.pi)),
            "damping": float(-best.real / abs(best)), "decays_within_tick": False}


def gain_limit(params: Params, q, R, D, *, k=None, n_modes=None, fc_velocity=FC_VELOCITY,
               fc_diff=FC_DIFF, lo: float = 1e-3, hi: float = 1e3, tol: float = 1e-4) -> float:
    """The factor on R and D together at which the loop loses stability (bisection in log on
    the largest closed-loop pole radius); ``inf`` if it is stable up to ``hi``."""
    from .linear import linearize
    plant = linearize(params, q, n_modes=n_modes, discrete=True)

    def stable(g):
        K_y, _ = feedback_path(params, R, D, gain=g, fc_velocity=fc_velocity, k=k,
                               fc_diff=fc_diff)
        return np.abs(closed_loop_poles(plant, K_y)).max() < 1.0
    if not stable(lo):
        return 0.0
    if stable(hi):
        return math.inf
    while hi / lo > 1 + tol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def critical_k_on_arm(params: Params, q, R, D, *, n_modes=None, fc_velocity=FC_VELOCITY,
                      fc_diff=FC_DIFF, tol: float = 1e-4) -> float:
    """The largest k in [0, 1) for which the proposed loop (feedback inside the operator loop)
    on the linear arm is stable (bisection on its closed-loop poles; 0 if unstable at k = 0)."""
    from .linear import linearize
    plant = linearize(params, q, n_modes=n_modes, discrete=True)

    def stable(k):
        K_y, _ = feedback_path(params, R, D, fc_velocity=fc_velocity, k=k, fc_diff=fc_diff)
        return np.abs(closed_loop_poles(plant, K_y)).max() < 1.0
    lo, hi = 0.0, 1.0 - 1e-9
    if not stable(lo):
        return 0.0
    if stable(hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _loop_summary(loop: Loop) -> dict:
    joints = []
    for j in range(2):
        m = margins(loop.loop_at_a_time[j])
        m["bandwidth_hz"] = bandwidth(loop.complementary[j, j])
        joints.append(m)
    return {"joints": joints, "stable": loop.stable(),
            "pole_radius": float(np.abs(loop.closed_poles()).max())}


def _build(params, posture, k, feedback, R, D, n_modes, fc_velocity, fc_diff):
    """The posture, gains, feedback name and the loops (``feedback``, and ``proposed`` if
    ``k`` is not None) that :func:`analyze` analyses."""
    if posture is None:
        from ..trajectories import Q_START
        posture = Q_START
    q = check_posture(posture, params)
    Rm, Dm, fb_name = _feedback_gains(params, R, D, feedback)
    common = dict(R=Rm, D=Dm, n_modes=n_modes, fc_velocity=fc_velocity)
    built = {"feedback": viscoelastic_loop(params, q, **common)}
    if k is not None:
        built["proposed"] = viscoelastic_loop(params, q, k=k, fc_diff=fc_diff, **common)
    return q, Rm, Dm, fb_name, built


def analysis_loops(params: Params, *, posture=None, k: float | None = 0.3, feedback=None,
                   R=None, D=None, n_modes: int | None = None,
                   fc_velocity: float = FC_VELOCITY, fc_diff: float | None = FC_DIFF) -> dict:
    """The :class:`Loop` objects :func:`analyze` analyses with the same arguments (name ->
    Loop: ``feedback`` and, if ``k`` is not None, ``proposed``), for plots: what
    ``analyze(..., loops=True)["_loops"]`` holds, without the analysis (python-control's
    systems cannot be pickled, so a process that analyses elsewhere builds them here)."""
    return _build(params, posture, k, feedback, R, D, n_modes, fc_velocity, fc_diff)[-1]


def analyze(params: Params, *, posture=None, k: float | None = 0.3, feedback=None, R=None,
            D=None, n_modes: int | None = None, fc_velocity: float = FC_VELOCITY,
            fc_diff: float | None = FC_DIFF, loops: bool = False) -> dict:
    """The linear analysis of the paper's loops about a posture (module docstring).

    Parameters
    ----------
    params : Params
    posture : array_like (2,), optional
        Posture [rad] (default: the default reach's start, (30 deg, 90 deg)).
    k : float or None
        Operator design parameter of the proposed loop (0.3, the study's
        :data:`viscoarm.control.system.DEFAULT_K`); None: the feedback loop only.
    feedback : ViscoelasticFeedback, optional
        The feedback (PD, LQR); default the viscoelastic one with ``R, D``.
    R, D : array_like (2, 2), optional
        Viscoelastic gains [N m/rad], [N m s/rad] (default: the study's default gains).
    n_modes : int, optional
        Retained modes of link 2 (default ``params.arm.n_modes``).
    fc_velocity, fc_diff : float
        Cut-offs of the velocity RC filter and of the operator's differentiation filter [Hz].
    loops : bool
        Also return the :class:`Loop` objects under ``"_loops"`` (for plots; not JSON).

    Returns
    -------
    dict
        JSON-serialisable (``"_loops"`` aside): ``posture_rad``, ``n_modes``, ``dt``,
        ``feedback``, ``k``, ``loops`` {``feedback``, ``proposed``: per-joint margins and
        bandwidth, stability, the gain factor that destabilises}, ``flexible_modes`` (open and
        closed loop), ``critical_k`` (three ways).

    Examples
    --------
    >>> from viscoarm.analysis import analyze
    >>> from viscoarm.params import load_params
    >>> res = analyze(load_params("paper"))
    >>> round(res["critical_k"]["python_control"], 3), round(res["critical_k"]["bezout"], 3)
    (0.683, 0.683)
    """
    q, Rm, Dm, fb_name, built = _build(params, posture, k, feedback, R, D, n_modes,
                                       fc_velocity, fc_diff)
    dt = params.sample_time
    out = {"posture_rad": q.tolist(), "n_modes": built["feedback"].description["n_modes"],
           "dt": dt, "feedback": fb_name, "R": Rm.tolist(), "D": Dm.tolist(),
           "k": None if k is None else float(k), "fc_velocity_hz": float(fc_velocity),
           "fc_diff_hz": fc_diff, "loops": {}}
    for name, loop in built.items():
        kk = None if name == "feedback" else k
        s = _loop_summary(loop)
        s["gain_limit"] = gain_limit(params, q, Rm, Dm, k=kk, n_modes=n_modes,
                                     fc_velocity=fc_velocity, fc_diff=fc_diff)
        out["loops"][name] = s
    modes = []
    for m in flexible_modes(params, q, n_modes=n_modes):
        row = {"mode": m["mode"], "open_loop_hz": m["frequency_hz"],
               "open_loop_damping": m["damping"]}
        for name, loop in built.items():
            c = closed_loop_mode(loop, m["s"], dt)
            row[f"{name}_hz"] = c["frequency_hz"]
            row[f"{name}_damping"] = c["damping"]
            row["decays_within_tick"] = c["decays_within_tick"]
        modes.append(row)
    out["flexible_modes"] = modes
    ck = critical_k(params, fc_diff=fc_diff)
    out["critical_k"] = {
        "python_control": ck["k_crit"], "per_joint": ck["per_joint"],
        "operator_gain_margin": ck["gain_margin"], "crossover_hz": ck["crossover_hz"],
        "bezout": CoprimeFactorisation.critical_k(nominal_model(params), dt, fc_diff),
        "proposed_loop_on_arm": critical_k_on_arm(params, q, Rm, Dm, n_modes=n_modes,
                                                  fc_velocity=fc_velocity, fc_diff=fc_diff)}
    if loops:
        out["_loops"] = built
    return out
