"""Numerical estimate of the robust-stability condition of the operator design.

Deng, Inoue & Ishikawa (2006): the loop ``u = B^-1 (r - A(y))`` around ``P + dP = (N + dN) D^-1``
stays stable if ``||[A(N + dN) - A N] M^-1||_Lip < 1``, ``M = A N + B D``. Here (D = I)::

    Q(w) = A(P_true(omega)) - A(N_hat(omega)),   omega = M^-1(w)

with ``A = k S`` and ``M = (1 - k) I + k F Delta`` of :class:`~.operators.CoprimeFactorisation`,
and ``P_true`` the "real" plant, zero-order-held at the controller sample time:

- ``plant="rigid"``: the rigid coupled arm (``viscoarm.dynamics.forward_dynamics``) plus the
  viscous friction B, with every inertia multiplied by ``mismatch`` (``mismatch = 1.3``: the
  arm is 30 % heavier than the nominal model believes, on top of the coupling and the
  cos(theta2) dependence the nominal model leaves out). Integrated with RK4 (``n_sub``
  steps per sample), from rest at ``q0``.
- ``plant="nominal"``: the decoupled nominal model with ``m_hat * mismatch``. The operator is
  then linear time-invariant and its Lipschitz norm is the H-infinity norm, computed from the
  frequency response (``linear_hinf``), so the sampled estimate can be checked against it.

The Lipschitz norm on truncated signals, ``sup_T sup_{w1 != w2} ||[Q(w1) - Q(w2)]_T|| /
||[w1 - w2]_T||`` (L2 over time and both joints), is estimated from below by pairs of input
signals: a random smooth base ``w1`` of size ``amplitude`` and ``w2 = w1 + delta`` with
``delta`` either a sinusoid at a frequency of a log grid up to the Nyquist frequency (on each
joint and on both) or band-limited noise; for each pair the largest ratio over all truncation
times is kept. The estimate is a lower bound of the true norm: it is only as good as the
signal set, which is why the LTI case is checked against its exact value in the tests.
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics.nominal import nominal_model
from ..dynamics.rigid import forward_dynamics
from ..errors import ParameterError, expect
from ..params import Params
from .operators import FC_DIFF, CoprimeFactorisation, nominal_plant_operator


def simulate_rigid_zoh(params: Params, tau, q0, *, mismatch: float = 1.0, n_sub: int = 4,
                       dt: float | None = None) -> np.ndarray:
    """Sampled angles of the rigid arm driven by zero-order-held torques (batched).

    ``mismatch * (M(q) qdd + c(q, qd)) + B qd = tau`` (rigid model, viscous friction only).

    Parameters
    ----------
    params : Params
    tau : ndarray, shape (..., n, 2)
        Joint torques [N m], ``tau[..., k, :]`` held over [t_k, t_k+1).
    q0 : array_like, shape (2,)
        Rest posture at t = 0 [rad].
    mismatch : float
        Factor on all inertias (1 = the model of ``params``).
    n_sub : int
        RK4 steps per sample.
    dt : float, optional
        Sample time [s] (default ``params.sample_time``).

    Returns
    -------
    ndarray, shape (..., n, 2)
        Angles [rad] at t_0 ... t_n-1 (``[..., 0, :] = q0``).
    """
    dt = params.sample_time if dt is None else dt
    tau = np.asarray(tau, float)
    Bv = np.array([params.arm.B1, params.arm.B2])
    h = dt / n_sub
    q = np.broadcast_to(np.asarray(q0, float), tau.shape[:-2] + (2,)).copy()
    qd = np.zeros_like(q)
    out = np.empty_like(tau)

    def f(q, qd, u):
        return forward_dynamics(q, qd, (u - Bv * qd) / mismatch, params)

    for k in range(tau.shape[-2]):
        out[..., k, :] = q
        u = tau[..., k, :]
        for _ in range(n_sub):
            a1 = f(q, qd, u)
            a2 = f(q + 0.5 * h * qd, qd + 0.5 * h * a1, u)
            a3 = f(q + 0.5 * h * (qd + 0.5 * h * a1), qd + 0.5 * h * a2, u)
            a4 = f(q + h * (qd + 0.5 * h * a2), qd + h * a3, u)
            q = q + h * qd + h * h / 6.0 * (a1 + a2 + a3)
            qd = qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out


def _apply_batch(op, x) -> np.ndarray:
    """Apply an LTIOperator along axis -2 of x (..., n, 2)."""
    from scipy.signal import lfilter
    return np.stack([lfilter(op.b[j], op.a[j], x[..., j], axis=-1) for j in range(2)], -1)


def _max_truncated_ratio(dout, din) -> np.ndarray:
    """max_T ||dout_[0,T]|| / ||din_[0,T]|| per signal (arrays (..., n, 2))."""
    num = np.cumsum((dout**2).sum(-1), -1)
    den = np.cumsum((din**2).sum(-1), -1)
    tiny = 1e-30 + 1e-12 * den[..., -1:]
    ratio = np.where(den > tiny, np.sqrt(num / np.maximum(den, tiny)), 0.0)
    return ratio.max(-1)


def linear_hinf(params: Params, k: float, *, mismatch: float = 1.3, fc_diff=FC_DIFF,
                order: int = 2, n_freq: int = 4096) -> float:
    """Exact H-infinity norm of Q for the decoupled plant ``m_hat * mismatch`` (max over joints)."""
    cf = CoprimeFactorisation(nominal_model(params), params.sample_time, k, fc_diff, order)
    Ntrue = nominal_plant_operator(nominal_model(params).scaled(mismatch), params.sample_time)
    # k S N_true - k F Delta, the shared integrator cancelled exactly, then M^-1
    Q = (_cancel_integrator(cf, Ntrue) + cf.SP.scaled(-k)) @ cf.M.inverse()
    w = np.linspace(1e-4, np.pi, n_freq)
    from scipy.signal import freqz
    g = [np.abs(freqz(Q.b[j], Q.a[j], worN=w)[1]).max() for j in range(2)]
    return float(max(g))


def _cancel_integrator(cf: CoprimeFactorisation, Ntrue):
    """k S N_true with the shared (1 - z^-1) factor removed from numerator and denominator."""
    from .operators import LTIOperator
    b, a = [], []
    for j in range(2):
        # S = F * aN / sum(bN); N_true = bT / aT; aN = (1 - z^-1)(1 - alpha z^-1),
        # aT = (1 - z^-1)(1 - alpha_T z^-1): the (1 - z^-1) factors cancel.
        alpha_n = cf.N_hat.a[j, 2]
        alpha_t = Ntrue.a[j, 2]
        num = np.convolve(np.convolve(cf.F.b[j], [1.0, -alpha_n]), Ntrue.b[j]) / cf.N_hat.b[j].sum()
        den = np.convolve(cf.F.a[j], [1.0, -alpha_t])
        b.append(cf.k * num)
        a.append(den)
    return LTIOperator(b, a, "A.N_true")


def lipschitz_estimate(params: Params, k: float, *, mismatch: float = 1.3, plant: str = "rigid",
                       fc_diff=FC_DIFF, order: int = 2, horizon: float = 2.0,
                       amplitude=None, n_random: int = 8, n_freq: int = 12, q0=None,
                       n_sub: int = 4, seed: int = 0, compiled: bool = True) -> dict:
    """Estimate ``||[A(N + dN) - A N] M^-1||_Lip`` for one k (see the module docstring).

    Parameters
    ----------
    params : Params
    k : float
        Design parameter in [0, 1).
    mismatch : float
        True inertia / model inertia (> 0); 1.3 = 30 % heavier than modelled.
    plant : {"rigid", "nominal"}
        Coupled rigid arm, or the decoupled nominal model (LTI; exact value known).
    fc_diff, order
        Differentiation filter of S (see :class:`~.operators.CoprimeFactorisation`).
    horizon : float
        Length of the truncated signals [s].
    amplitude : array_like (2,), optional
        Size of the base signals [N m]; default (6e-3, 1.7e-3), the peak torques of the
        default reach.
    n_random : int
        Pairs with band-limited random differences.
    n_freq : int
        Frequencies of the sinusoidal differences (log grid 0.2 Hz ... 0.98 Nyquist, on joint
        1, joint 2 and both: ``3 n_freq`` pairs), then two refinements of 8 frequencies each
        around the worst one.
    q0 : array_like (2,), optional
        Rest posture [rad] (default the default reach's start, (30 deg, 90 deg)).
    n_sub : int
        RK4 steps per sample for the rigid plant.
    seed : int
        Seed of the random signals.
    compiled : bool
        Integrate the rigid plant with the compiled kernel
        (:func:`~.zoh_kernel.simulate_rigid_zoh_compiled`, equal to the numpy reference
        :func:`simulate_rigid_zoh` to 1e-12, tested) or with the reference itself.

    Returns
    -------
    dict
        ``k, mismatch, plant, estimate`` (the largest ratio found), ``worst`` (which
        difference gave it: kind, frequency [Hz], joints), ``unimodular`` (M and M^-1
        stable), ``k_crit``, ``linear_hinf`` (exact norm of the decoupled LTI case with the
        same mismatch), ``robust`` (estimate < 1 and M unimodular), ``n_pairs``, ``horizon``.
    """
    expect(plant in ("rigid", "nominal"), "plant", "'rigid' or 'nominal'", plant, ParameterError)
    expect(math.isfinite(mismatch) and mismatch > 0, "mismatch", "a positive factor", mismatch,
           ParameterError)
    dt = params.sample_time
    nm = nominal_model(params)
    cf = CoprimeFactorisation(nm, dt, k, fc_diff, order)
    n = int(round(horizon / dt))
    expect(n >= 10, "horizon", f"at least 10 samples ({10 * dt} s)", horizon, ParameterError)
    amp = np.array([6e-3, 1.7e-3]) if amplitude is None else np.asarray(amplitude, float)
    q0 = np.radians([30.0, 90.0]) if q0 is None else np.asarray(q0, float)
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt

    def smooth_noise(count, fmax):
        x = rng.standard_normal((count, n, 2))
        from scipy.signal import lfilter
        b, a = _butter_lp(fmax, dt)
        x = lfilter(b, a, x, axis=1)
        return x / np.maximum(np.abs(x).max(1, keepdims=True), 1e-300)

    Minv = cf.M.inverse()
    Ntrue = nominal_plant_operator(nm.scaled(mismatch), dt)
    if compiled and plant == "rigid":
        from .zoh_kernel import simulate_rigid_zoh_compiled as rigid_zoh
    else:
        rigid_zoh = simulate_rigid_zoh

    def ratios_of(deltas):
        deltas = np.asarray(deltas)
        scale = rng.uniform(0.05, 1.0, (len(deltas), 1, 1))
        w1 = smooth_noise(len(deltas), 2.0) * amp
        w2 = w1 + scale * deltas
        with np.errstate(all="ignore"):
            om = _apply_batch(Minv, np.concatenate([w1, w2]))
            if plant == "rigid":
                y = rigid_zoh(params, om, q0, mismatch=mismatch, n_sub=n_sub) - q0
            else:
                y = _apply_batch(Ntrue, om)
            out = _apply_batch(cf.A, y) - _apply_batch(cf.A, _apply_batch(cf.N_hat, om))
            m = len(deltas)
            r = _max_truncated_ratio(out[m:] - out[:m], w2 - w1)
        return np.nan_to_num(r, nan=np.inf)

    masks = {"1": (1.0, 0.0), "2": (0.0, 1.0), "1+2": (1.0, 1.0)}

    def sinusoids(freqs, joints):
        d, inf = [], []
        for f in freqs:
            ph = rng.uniform(0, 2 * np.pi, 2)
            s = np.sin(2 * np.pi * f * t[:, None] + ph)
            for j in joints:
                d.append(s * np.asarray(masks[j]) * amp)
                inf.append({"kind": "sinusoid", "frequency_hz": float(f), "joints": j})
        return d, inf

    fny = 0.5 / dt
    freqs = np.geomspace(0.2, 0.98 * fny, n_freq)
    deltas, info = sinusoids(freqs, masks)
    for i in range(n_random):
        fmax = float(rng.uniform(1.0, 0.9 * fny))
        deltas.append(smooth_noise(1, fmax)[0] * amp)
        info.append({"kind": "noise", "frequency_hz": fmax, "joints": "1+2"})
    ratios = list(ratios_of(deltas))
    # refine around the best sinusoid twice (8 frequencies between its grid neighbours)
    grid = freqs
    for _ in range(2):
        sin_idx = [i for i, d in enumerate(info) if d["kind"] == "sinusoid"]
        best = max(sin_idx, key=lambda i: ratios[i])
        fb, jb = info[best]["frequency_hz"], info[best]["joints"]
        pos = int(np.argmin(np.abs(grid - fb)))
        lo = grid[max(pos - 1, 0)] if pos > 0 else fb / 1.5
        hi = grid[pos + 1] if pos + 1 < len(grid) else min(fb * 1.5, 0.999 * fny)
        grid = np.geomspace(lo, hi, 8)
        d, inf = sinusoids(grid, [jb])
        ratios += list(ratios_of(d))
        info += inf
    ratios = np.asarray(ratios)
    i = int(np.argmax(ratios))
    est = float(ratios[i])
    m = len(ratios)
    uni = cf.unimodular()
    return {"k": float(k), "mismatch": float(mismatch), "plant": plant, "estimate": est,
            "worst": info[i], "unimodular": uni,
            "k_crit": CoprimeFactorisation.critical_k(nm, dt, fc_diff, order),
            "linear_hinf": linear_hinf(params, k, mismatch=mismatch, fc_diff=fc_diff,
                                       order=order) if uni else math.inf,
            "robust": bool(uni and est < 1.0), "n_pairs": m, "horizon": n * dt,
            "fc_diff": fc_diff, "order": order}


def _butter_lp(fc, dt):
    from scipy.signal import butter
    return butter(2, min(fc, 0.49 / dt), fs=1.0 / dt)
