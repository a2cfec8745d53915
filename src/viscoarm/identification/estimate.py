"""Inertia, friction, dead zone (and a soft link's mode) by separable nonlinear least squares.

The equations of :mod:`.regressor`, conditioned by :mod:`.signals`, are for every used sample
``k`` and joint ``j``::

    F[zoh(dz_j(v_j; b_right_j, b_left_j))]_k - corr_j(EI2, C1)_k / g_j  =  Y_j,k theta_j(p) + e_jk

with the same zero-phase low-pass ``F`` on both sides (the Coulomb column is ``F[sgn(qd_f)]``)
and, when the link's modes are fitted, the modal correction ``corr`` of :mod:`.flexible`
(computed with the link geometry of the current estimate and the absolute scale ``g1`` of the
preset). A joint's slow samples (below :data:`MIN_FIT_SPEED`) are left out of that joint's
equation: around a reversal, or while a joint sticks, friction is whatever the torque is, not
the Coulomb law's +-Fc, and keeping them biases viscous against Coulomb friction by 5-40 %.

The equations are linear in ``p`` for fixed breaks and modal parameters, piecewise linear in
the breaks (derivative ``-F[zoh(1[v >= b_right])]``), and smooth in ``log EI2``, ``log C1``.
The estimator

1. checks the excitation (:func:`check_data`, :func:`check_excitation`);
2. solves each joint alone (its row parameters and its two breaks) from the prior's breaks,
   which gives each joint's equation-error scale ``sigma_j`` [V];
3. solves the joint problem (``rho = g1 / g2`` from the two estimates of a2 and a3), rows
   weighted by ``1 / sigma_j``, with ``scipy.optimize.least_squares`` (trust region, bounds:
   breaks in ``[0, MAX_BREAK]`` resp. ``[-MAX_BREAK, 0]``, ``rho > 0``); with modes, the link
   geometry of the correction is updated from the estimate and the problem solved again
   (:data:`OUTER` passes), or, with a :attr:`Modes.provider` (deflections from simulation),
   followed at every evaluation.

Standard errors: the filtered residuals are correlated over a few filter time constants, so
the plain ``(J^T J)^-1`` would understate them; the covariance is the heteroscedasticity- and
autocorrelation-consistent sandwich ``H^-1 S H^-1`` (Newey & West 1987, Bartlett weights,
:data:`HAC_LAG` seconds of lags, within each record). It holds what the data say about noise,
not what the equations leave out (the smooth Coulomb law, terms of second order in the
deflection): on the rigid test arms the errors stay within about 3 standard errors, on the
soft-link arm within about 4.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputFileError
from ..dynamics.modes import modal_data
from .flexible import flexible_correction, with_stiffness
from .regressor import BREAK_NAMES, P_NAMES, VoltageModel, deadzone_da, regressors
from .signals import Conditioned, zoh_pair_mean

#: Length of the lag window of the Newey-West covariance [s]. Assumed: four time constants of
#: the 4 Hz filter is 0.16 s; model errors correlate longer; 0.5 s covers both.
HAC_LAG = 0.5
#: Every how many filtered ticks a sample enters the fit [-]: the 4 Hz low-pass leaves nothing
#: above 8 Hz, so a sample every 0.03 s (33 Hz) keeps the information and cuts the cost
#: threefold (the covariance accounts for the correlation either way).
DECIMATE = 3
#: Fewest usable samples per joint for the fit [-]: 300 samples 0.03 s apart (9 s of motion;
#: assumed: the slowest excitation component needs about that to pass both ways).
MIN_SAMPLES = 300
#: Speed each joint must reach both ways to separate viscous from Coulomb friction [rad/s]
#: (assumed: ten times the resolution of a 1024-line encoder differenced at 100 Hz).
MIN_SPEED = 0.1
#: Largest condition number of a joint's column-normalised regressor [-] (assumed: above it a
#: combination of the parameters is not excited independently and its error explodes).
MAX_CONDITION = 1e3
#: Largest dead-zone break considered [V] (assumed: REFERENCE.md gives 0.1-0.3 V; 1 V leaves
#: room and keeps the trivial solution "everything in the dead zone" out of reach).
MAX_BREAK = 1.0
#: Speed below which a sample is left out of its joint's equation [rad/s]. Assumed: around a
#: reversal or while a joint sticks, the friction is whatever the torque is, not the Coulomb
#: law's +-Fc; leaving those samples out removes the bias it causes (with exact angles, the
#: Coulomb estimate of a simulated arm moves from 11 % to 1 % off at 0.2 rad/s).
MIN_FIT_SPEED = 0.2
#: Passes of the outer loop that updates the link geometry of the modal correction [-].
OUTER = 2
#: Column names of the two joint regressors (for the excitation messages).
COLUMNS1 = ("a1 (acceleration of joint 1)", "a2 (acceleration of joint 2)",
            "a3 (coupling: elbow angle times accelerations)", "B1 (velocity of joint 1)",
            "Fc1 (direction of joint 1)")
COLUMNS2 = ("a2 (sum of accelerations)", "a3 (coupling: elbow angle times joint 1)",
            "B2 (velocity of joint 2)", "Fc2 (direction of joint 2)")
#: Names of the modal unknowns (natural logarithms of EI2 [N m^2] and C1 [s]).
MODAL_NAMES = ("log_EI2", "log_C1")


@dataclass
class Modes:
    """How to fit link 2's modes.

    Attributes
    ----------
    arm_for : callable
        ``arm_for(p, EI2, C1) -> ArmParams``: the link geometry implied by an estimate ``p``
        (with the preset's absolute scale, :mod:`.preset`) and the modal parameters.
    g1 : float
        Absolute chain gain of joint 1 [N m/V] (the preset's; the scale of the geometry).
    EI2, C1 : float
        Starting values [N m^2], [s].
    provider : callable, optional
        ``provider(x, EI2, C1) -> (n, 2)``: the modal correction [N m / g1] on the used samples
        for the current estimate ``x = (p, breaks)`` and the modal parameters, instead of
        the one driven by the measured motion (:mod:`.flexible`); e.g. from free runs driven
        by the commands (:mod:`.identify`).
    """

    arm_for: object
    g1: float
    EI2: float
    C1: float
    provider: object = None


@dataclass
class Fit:
    """Result of :func:`fit_voltage_model`.

    Attributes
    ----------
    model : VoltageModel
        The estimate.
    cov : ndarray, shape (k, k)
        Covariance of ``x = (p, breaks[, log_EI2, log_C1])`` (Newey-West sandwich).
    names : tuple of str
        The names of ``x``.
    x : ndarray, shape (k,)
        The estimate as one vector.
    sigma : ndarray, shape (2,)
        Equation-error scale per joint [V] (RMS of the filtered residual).
    cost : float
        Mean of the squared weighted residuals [-].
    n_samples : int
        Samples used per joint.
    condition : ndarray, shape (2,)
        Condition number of each joint's column-normalised regressor [-].
    modal : dict
        With modes: ``EI2`` [N m^2], ``C1`` [s]; else empty.
    """

    model: VoltageModel
    cov: np.ndarray
    names: tuple
    x: np.ndarray
    sigma: np.ndarray
    cost: float
    n_samples: int
    condition: np.ndarray
    modal: dict = field(default_factory=dict)

    @property
    def std_errors(self) -> np.ndarray:
        """Standard errors of :attr:`x`."""
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def std_error(self, name: str) -> float:
        """Standard error of one entry of :attr:`names`."""
        return float(self.std_errors[self.names.index(name)])


class _Problem:
    """Stacked signals of the fit records (used samples only) and the residual function."""

    def __init__(self, records: list[Conditioned]):
        self.records = records
        self.dt = records[0].dt
        self.step = self.dt * DECIMATE        # spacing of the samples used
        Y1s, Y2s, seg, self.idx = [], [], [], []
        for i, c in enumerate(records):
            sign = c.filt(np.sign(c.qd))
            Y1, Y2 = regressors(c.q, c.qd, c.qdd, sign)
            idx = np.flatnonzero(c.use)[::DECIMATE]
            Y1s.append(Y1[idx])
            Y2s.append(Y2[idx])
            seg.append(np.full(idx.size, i))
            self.idx.append(idx)
        self.Y1, self.Y2 = np.vstack(Y1s), np.vstack(Y2s)
        self.segment = np.concatenate(seg)
        self.qd = np.vstack([c.qd[idx] for c, idx in zip(records, self.idx)])
        # each joint's equation leaves out its slow samples (module docstring)
        self.weight = (np.abs(self.qd) > MIN_FIT_SPEED).astype(float)
        self.n_used = self.weight.sum(axis=0).astype(int)
        self.n = self.Y1.shape[0]
        self._cache = {}

    def targets(self, j: int, right: float, left: float):
        """F[zoh(dz_j)] and its derivatives by the two breaks, stacked over used samples."""
        key = (j, right, left)
        if key in self._cache:
            return self._cache[key]
        outs, drs, dls = [], [], []
        for c, idx in zip(self.records, self.idx):
            def col(fn):
                return c.filt(zoh_pair_mean(c, lambda v: fn(v[:, j])))[idx]
            outs.append(col(lambda v: deadzone_da(v, right, left)))
            drs.append(col(lambda v: -(v >= right).astype(float)))
            dls.append(col(lambda v: -(v <= left).astype(float)))
        out = (np.concatenate(outs), np.concatenate(drs), np.concatenate(dls))
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = out
        return out

    def correction(self, arm, md) -> np.ndarray:
        """Modal correction torques [N m] (n, 2) of ``arm`` (modal data ``md``) on the used
        samples."""
        parts = [flexible_correction(arm, c.q, c.qd, c.qdd, c.dt, md)[idx]
                 for c, idx in zip(self.records, self.idx)]
        return np.vstack(parts)


def check_excitation(prob: _Problem, what: str) -> np.ndarray:
    """Refuse data that cannot identify the model (one line naming what is missing); returns
    each joint's condition number."""
    n_used = int(prob.n_used.min()) if prob.n else 0
    if n_used < MIN_SAMPLES:
        j = int(np.argmin(prob.n_used)) + 1 if prob.n else 1
        raise InputFileError(f"{what}: expected at least {MIN_SAMPLES} usable ticks "
                             f"({MIN_SAMPLES * prob.step:g} s) of logged motion of each joint "
                             f"faster than {MIN_FIT_SPEED} rad/s for identification, got "
                             f"{n_used} for joint {j} (a log too short or without excitation)")
    qd = prob.qd
    for j in range(2):
        lo, hi = qd[:, j].min(), qd[:, j].max()
        if hi < MIN_SPEED or lo > -MIN_SPEED:
            raise InputFileError(f"{what}: expected joint {j + 1} to move both ways faster than "
                                 f"{MIN_SPEED} rad/s (excitation), got speeds from {lo:.3g} to "
                                 f"{hi:.3g} rad/s")
    conds = []
    for Y, cols, j in ((prob.Y1, COLUMNS1, 1), (prob.Y2, COLUMNS2, 2)):
        Y = Y[prob.weight[:, j - 1] > 0]
        scale = np.sqrt(np.mean(Y**2, axis=0))
        weakest = int(np.argmin(scale))
        if not (np.all(np.isfinite(scale)) and scale[weakest] > 0):
            raise InputFileError(f"{what}: expected excitation of every parameter of joint {j}, "
                                 f"got no signal for {cols[weakest]}")
        _, s, vt = np.linalg.svd(Y / scale, full_matrices=False)
        cond = s[0] / s[-1] if s[-1] > 0 else np.inf
        if cond > MAX_CONDITION:
            k = int(np.argmax(np.abs(vt[-1])))
            raise InputFileError(f"{what}: expected an exciting log (regressor of joint {j} "
                                 f"condition number <= {MAX_CONDITION:g}), got {cond:.3g}: "
                                 f"{cols[k]} is not excited independently of the others")
        conds.append(cond)
    return np.array(conds)


def _joint_alone(prob: _Problem, j: int, b0, corr=None):
    w = prob.weight[:, j]
    Y = (prob.Y1 if j == 0 else prob.Y2) * w[:, None]
    npar = Y.shape[1]
    extra = 0.0 if corr is None else corr

    def res(x):
        y, _, _ = prob.targets(j, x[npar], x[npar + 1])
        return (y - extra) * w - Y @ x[:npar]

    def jac(x):
        _, dr, dl = prob.targets(j, x[npar], x[npar + 1])
        return np.column_stack([-Y, dr * w, dl * w])

    b0 = np.clip(np.asarray(b0, float), [1e-6, -MAX_BREAK + 1e-6], [MAX_BREAK - 1e-6, -1e-6])
    y0, _, _ = prob.targets(j, b0[0], b0[1])
    theta0 = np.linalg.lstsq(Y, (y0 - extra) * w, rcond=None)[0]
    lo = np.r_[np.full(npar, -np.inf), 0.0, -MAX_BREAK]
    hi = np.r_[np.full(npar, np.inf), MAX_BREAK, 0.0]
    sol = least_squares(res, np.r_[theta0, b0], jac=jac, method="trf", bounds=(lo, hi),
                        x_scale="jac")
    return sol.x, float(np.sqrt(np.sum(sol.fun**2) / max(w.sum(), 1.0)))


def _start(prob: _Problem, breaks, corr, rho=None) -> np.ndarray:
    """Each joint alone (step 2 of the module docstring) from ``breaks``, with the modal
    correction ``corr`` [V per g1] (n, 2) if given; sets ``prob.sigma0``; returns the
    starting ``(p, breaks)``."""
    c1 = None if corr is None else corr[:, 0]
    x1, s1 = _joint_alone(prob, 0, breaks[0:2], corr=c1)
    if corr is not None:             # joint 2's correction scales with rho = g1 / g2
        x2, s2 = _joint_alone(prob, 1, breaks[2:4], corr=rho * corr[:, 1])
    else:
        x2, s2 = _joint_alone(prob, 1, breaks[2:4])
    prob.sigma0 = np.maximum([s1, s2], 1e-12)
    r1, r2 = x2[0] / x1[1], x2[1] / x1[2]
    good = [r for r in (r1, r2) if np.isfinite(r) and r > 0]
    rho0 = float(np.median(good)) if good else 1.0
    return np.r_[x1[:5], rho0, x2[2:4], x1[5:7], x2[4:6]]


def _theta(p):
    return p[:5], np.array([p[5] * p[1], p[5] * p[2], p[6], p[7]])


def check_data(records: list[Conditioned], what: str = "identification data") -> "_Problem":
    """The fit records stacked for :func:`fit_voltage_model`, after :func:`check_excitation`
    (the cheap checks every bad log must fail before the fit starts)."""
    if not records:
        raise InputFileError(f"{what}: expected at least one log to fit, got none")
    prob = _Problem(records)
    prob.condition = check_excitation(prob, what)
    return prob


def fit_voltage_model(records, prior: VoltageModel, *, modes: Modes | None = None,
                      start=None, what: str = "identification data") -> Fit:
    """Estimate the :class:`VoltageModel` (and with ``modes``, EI2 and C1) from conditioned
    records (module docstring).

    Parameters
    ----------
    records : list of Conditioned, or the result of :func:`check_data`
        The fit records (:func:`~.signals.condition`), all with the same tick.
    prior : VoltageModel
        Starting breaks (the preset's dead zone); nothing else of it is used.
    modes : Modes, optional
        Fit link 2's modes too.
    start : ndarray, optional
        Starting ``(p, breaks)`` when ``records`` is a problem already fitted (its error scales
        are kept); default: each joint alone from the prior's breaks.
    what : str
        How error messages name the data.

    Returns
    -------
    Fit

    Raises
    ------
    InputFileError
        Too few usable samples, or data without excitation (one line naming what is missing).
    """
    prob = records if isinstance(records, _Problem) else check_data(records, what)
    cond = prob.condition
    if start is not None and getattr(prob, "sigma0", None) is not None:
        x = np.asarray(start, float)             # a previous fit's estimate and error scales
    else:
        x = _start(prob, prior.breaks, None)
        if modes is not None:        # start again with the starting mode's correction
            arm0 = modes.arm_for(x[:8], modes.EI2, modes.C1)
            x = _start(prob, x[8:12], prob.correction(arm0, modal_data(arm0)) / modes.g1, x[5])
    sig = prob.sigma0
    names = P_NAMES + BREAK_NAMES
    if modes is None:
        sol, J = _solve(prob, x, sig, None)
        x = sol.x
    else:
        names = names + MODAL_NAMES
        x = np.r_[x, np.log(modes.EI2), np.log(modes.C1)]
        for _ in range(1 if modes.provider is not None else OUTER):
            arm0 = modes.arm_for(x[:8], np.exp(x[12]), np.exp(x[13]))
            sol, J = _solve(prob, x, sig, (modes, arm0))
            x = sol.x
    r = sol.fun
    cov = _newey_west(J, r, prob.n, prob.segment, int(round(HAC_LAG / prob.step)))
    n = prob.n
    used = np.maximum(prob.n_used, 1)
    sigma = np.array([np.sqrt(np.sum((r[:n] * sig[0]) ** 2) / used[0]),
                      np.sqrt(np.sum((r[n:] * sig[1]) ** 2) / used[1])])
    model = VoltageModel(p=x[:8].copy(), breaks=x[8:12].copy())
    modal = {} if modes is None else {"EI2": float(np.exp(x[12])), "C1": float(np.exp(x[13]))}
    return Fit(model=model, cov=cov, names=names, x=x.copy(), sigma=sigma,
               cost=float(np.sum(r**2) / used.sum()), n_samples=int(used.min()),
               condition=cond, modal=modal)


def _solve(prob: _Problem, x0, sig, modal):
    """The joint weighted least-squares problem from ``x0``; ``modal = (Modes, arm)`` adds the
    two modal unknowns with the link geometry of ``arm`` (a :attr:`Modes.provider` follows
    the current estimate instead)."""
    n = prob.n
    Y1, Y2 = prob.Y1, prob.Y2
    k = 12 if modal is None else 14
    corr_cache = {}
    if modal is not None:
        ms, arm = modal
        md_unit = modal_data(dataclasses.replace(arm, EI2=1.0, C1=0.0))

    def corr(x):
        if modal is None:
            return 0.0, 0.0
        lx = x[12:14]
        # a provider's correction follows the whole current estimate (its Jacobian only the
        # modal unknowns': the rest's influence on the deflections is of second order)
        key = tuple(float(v) for v in (x[:14] if ms.provider is not None else lx))
        if key not in corr_cache:
            EI2, C1 = float(np.exp(lx[0])), float(np.exp(lx[1]))
            if ms.provider is not None:
                c = ms.provider(x[:12], EI2, C1)
            else:
                c = prob.correction(arm, with_stiffness(md_unit, EI2, C1)) / ms.g1
            if len(corr_cache) > 8:
                corr_cache.clear()
            corr_cache[key] = c
        c = corr_cache[key]
        return c[:, 0], c[:, 1]

    def res(x):
        p, b = x[:8], x[8:12]
        t1, t2 = _theta(p)
        y1, _, _ = prob.targets(0, b[0], b[1])
        y2, _, _ = prob.targets(1, b[2], b[3])
        c1, c2 = corr(x)
        return np.concatenate([(y1 - c1 - Y1 @ t1) / sig[0] * prob.weight[:, 0],
                               (y2 - p[5] * c2 - Y2 @ t2) / sig[1] * prob.weight[:, 1]])

    def jac(x):
        p, b = x[:8], x[8:12]
        _, dr1, dl1 = prob.targets(0, b[0], b[1])
        _, dr2, dl2 = prob.targets(1, b[2], b[3])
        J = np.zeros((2 * n, k))
        J[:n, 0:5] = -Y1 / sig[0]
        J[:n, 8] = dr1 / sig[0]
        J[:n, 9] = dl1 / sig[0]
        J[n:, 1] = -p[5] * Y2[:, 0] / sig[1]
        J[n:, 2] = -p[5] * Y2[:, 1] / sig[1]
        c1, c2 = corr(x)
        J[n:, 5] = -(p[1] * Y2[:, 0] + p[2] * Y2[:, 1] + c2) / sig[1]
        J[n:, 6] = -Y2[:, 2] / sig[1]
        J[n:, 7] = -Y2[:, 3] / sig[1]
        J[n:, 10] = dr2 / sig[1]
        J[n:, 11] = dl2 / sig[1]
        if k == 14:
            # differences in the log parameters: central for the cheap correction, forward
            # for a provider's (a simulation per evaluation)
            central = ms.provider is None
            c01, c02 = corr(x)
            for i in (12, 13):
                h = 1e-3
                xp, xm = x.copy(), x.copy()
                xp[i] += h
                xm[i] -= h
                cp1, cp2 = corr(xp)
                cm1, cm2 = corr(xm) if central else (c01, c02)
                hh = 2 * h if central else h
                J[:n, i] = -(cp1 - cm1) / hh / sig[0]
                J[n:, i] = -p[5] * (cp2 - cm2) / hh / sig[1]
        J[:n] *= prob.weight[:, :1]
        J[n:] *= prob.weight[:, 1:]
        return J

    lo = np.r_[np.full(5, -np.inf), 1e-6, -np.inf, -np.inf, 0.0, -MAX_BREAK, 0.0, -MAX_BREAK]
    hi = np.r_[np.full(8, np.inf), MAX_BREAK, 0.0, MAX_BREAK, 0.0]
    if k == 14:
        lo = np.r_[lo, -np.inf, -np.inf]
        hi = np.r_[hi, np.inf, np.inf]
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    sol = least_squares(res, x0, jac=jac, method="trf", bounds=(lo, hi), x_scale="jac")
    return sol, jac(sol.x)


def _newey_west(J: np.ndarray, r: np.ndarray, n: int, segment: np.ndarray, lag: int) -> np.ndarray:
    """Sandwich covariance of a least-squares estimate whose residuals ``r`` (two equations of
    ``n`` samples each, stacked) are correlated in time within each segment."""
    s = J[:n] * r[:n, None] + J[n:] * r[n:, None]      # score of each time sample
    H = J.T @ J
    S = s.T @ s
    for lag_k in range(1, lag + 1):
        w = 1.0 - lag_k / (lag + 1.0)
        same = segment[lag_k:] == segment[:-lag_k]
        G = (s[lag_k:][same]).T @ (s[:-lag_k][same])
        S += w * (G + G.T)
    Hinv = np.linalg.pinv(H)
    return Hinv @ S @ Hinv


def screen_modes(records: list[Conditioned], fit: Fit, modes: Modes, frequencies,
                 zeta: float = 0.05) -> list[tuple[float, float, float]]:
    """How much a flexible link would lower the cost of the rigid fit: for each clamped first
    mode frequency [Hz] of ``frequencies`` (damping ratio ``zeta``, link geometry of ``fit``),
    each joint's equation is solved again with the modal correction (row parameters and
    breaks), and the summed weighted cost compared with the same without it.

    Returns
    -------
    list of (frequency [Hz], EI2 [N m^2], cost ratio [-])
        A ratio well below 1 says the data see the link bend inside the band.
    """
    prob = records if isinstance(records, _Problem) else _Problem(records)
    p, b = fit.model.p, fit.model.breaks
    arm = modes.arm_for(p, 1.0, 0.0)
    md_unit = modal_data(arm)
    w_unit = float(md_unit.clamped_frequencies()[0])
    sig = np.maximum(fit.sigma, 1e-12)

    def cost(corr):
        total = 0.0
        for j in range(2):
            c = None if corr is None else (corr[:, 0] if j == 0 else p[5] * corr[:, 1])
            x, s_j = _joint_alone(prob, j, b[2 * j:2 * j + 2], corr=c)
            total += (s_j / sig[j]) ** 2
        return total

    base = cost(None)
    out = []
    for f in frequencies:
        w = 2 * np.pi * float(f)
        EI2 = (w / w_unit) ** 2
        corr = prob.correction(arm, with_stiffness(md_unit, EI2, 2 * zeta / w)) / modes.g1
        out.append((float(f), float(EI2), cost(corr) / base))
    return out
