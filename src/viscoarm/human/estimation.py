"""Estimating joint stiffness R and viscosity D from a perturbation log.

Linearised model about the unperturbed posture or trajectory (REFERENCE.md section 3; Gomi &
Kawato 1997)::

    dtau = M dqdd + D dqd + R dq        (2 equations per sample)

Unknowns ``x = [Rss, Rse, Res, Ree, Dss, Dse, Des, Dee]`` (``R = [[Rss, Rse], [Res, Ree]]``,
s = shoulder, e = elbow; the off-diagonal terms are estimated separately, so their agreement is a
check of the data), with regressor rows

    [dq1 dq2 0 0 dqd1 dqd2 0 0] -> dtau1 - (M dqdd)_1,   [0 0 dq1 dq2 0 0 dqd1 dqd2] -> dtau2 - (M dqdd)_2.

The inertia ``M`` is the log's (the simulator's known ``M(q0)``, or a lab's model of the subject's
arm) unless ``estimate_inertia=True``, which appends ``M11, M12, M22`` to the unknowns and
moves ``M dqdd`` into the regressors. ``intercept=True`` appends a constant torque per joint
(an offset of the torque sensor or of the posture).

Estimators, each returning an :class:`Estimate` with its covariance:

* :func:`estimate_ls`: weighted batch least squares. Pass 1 (ordinary LS) gives the residual
  variance of each joint's equation; pass 2 weights each equation by it. The covariance is the
  Newey-West (Bartlett window, :data:`HAC_WINDOW` = 0.1 s) sandwich: the residuals are not white,
  because the linearised model leaves out the arm's nonlinear terms (``M(q)`` changing with the
  elbow angle, Coriolis torques), which follow the arm's own 0.1-0.3 s dynamics. On the simulated
  experiment the white-residual formula ``s^2 (A^T W A)^-1`` (``hac_window=0``) understates the
  error by a factor of about 1.4 (rms of error/std over 20 seeds); the sandwich gives 1.0.
* :func:`estimate_kalman`: a Kalman filter with the random-walk parameter model
  ``x_{k+1} = x_k + w_k``, ``w_k ~ N(0, q_rw I)``, conventional (``method="kf"``) or
  UD-factorised (``method="ud"``, Bierman / Thornton, :mod:`viscoarm.human.kalman`). Its
  measurement noise variances default to the least-squares residual variances times the
  least-squares ratio (sandwich variance / white-residual variance, averaged over the
  parameters), an effective variance that lets the white-noise filter report the same
  uncertainty for correlated residuals (documented choice; pass ``noise_var`` to override).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputFileError, ParameterError
from .kalman import KalmanFilter, UDKalmanFilter
from .library import Viscoelasticity, viscoelasticity_from_matrices
from .logfile import PerturbationLog

PARAM_NAMES = ("Rss", "Rse", "Res", "Ree", "Dss", "Dse", "Des", "Dee")
INERTIA_NAMES = ("M11", "M12", "M22")
INTERCEPT_NAMES = ("c1", "c2")
PARAM_UNITS = {"R": "N m/rad", "D": "N m s/rad", "M": "kg m^2", "c": "N m"}
METHODS = ("ls", "kf", "ud")
#: Default random-walk variance per sample of each parameter (assumed: small enough that a
#: constant R, D is tracked with little extra variance over a few thousand samples, large enough
#: to keep the filter open to slow changes) [unit^2 / sample].
Q_RANDOM_WALK = 1e-9
#: Default prior standard deviation of every parameter (assumed: vague against human values
#: of 0.1-20) [unit].
PRIOR_STD = 100.0
#: Newey-West lag window of the least-squares covariance [s] (assumed: the arm's fastest time
#: constant, over which linearisation residuals stay correlated; 0.05-0.4 s give the same
#: calibration on the simulated experiment).
HAC_WINDOW = 0.1


@dataclass(frozen=True)
class Estimate:
    """Estimated parameters with their uncertainty.

    Attributes
    ----------
    method : str
        ``"ls"``, ``"kf"`` or ``"ud"``.
    names : tuple of str
        Parameter names, ``PARAM_NAMES`` (+ ``INERTIA_NAMES``) (+ ``INTERCEPT_NAMES``).
    x : ndarray, shape (p,)
        Estimates (units: R [N m/rad], D [N m s/rad], M [kg m^2], c [N m]).
    cov : ndarray, shape (p, p)
        Covariance of the estimate.
    n_samples : int
        Samples used.
    noise_var : ndarray, shape (2,)
        Measurement (equation) noise variance per joint [N^2 m^2] used / estimated.
    history : ndarray, shape (n_samples, p) or None
        Filter estimates after each sample (Kalman filters only).
    std_history : ndarray, shape (n_samples, p) or None
        Filter standard deviations after each sample.
    info : dict
        Method details (weights, q_rw, ...).
    """

    method: str
    names: tuple
    x: np.ndarray
    cov: np.ndarray
    n_samples: int
    noise_var: np.ndarray
    history: np.ndarray | None = None
    std_history: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation per parameter, shape (p,)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def _get(self, key: str) -> float:
        return self.x[self.names.index(key)]

    @property
    def R(self) -> np.ndarray:
        """Estimated stiffness [[Rss, Rse], [Res, Ree]] [N m/rad] (not symmetrised)."""
        return self.x[:4].reshape(2, 2)

    @property
    def D(self) -> np.ndarray:
        """Estimated viscosity [[Dss, Dse], [Des, Dee]] [N m s/rad] (not symmetrised)."""
        return self.x[4:8].reshape(2, 2)

    @property
    def R_std(self) -> np.ndarray:
        """Standard deviation of each entry of R [N m/rad], shape (2, 2)."""
        return self.std[:4].reshape(2, 2)

    @property
    def D_std(self) -> np.ndarray:
        """Standard deviation of each entry of D [N m s/rad], shape (2, 2)."""
        return self.std[4:8].reshape(2, 2)

    @property
    def M(self) -> np.ndarray | None:
        """Estimated inertia [kg m^2] if it was estimated, else None."""
        if "M11" not in self.names:
            return None
        m11, m12, m22 = (self._get(k) for k in INERTIA_NAMES)
        return np.array([[m11, m12], [m12, m22]])

    def as_dict(self) -> dict:
        """``{name: (value, std)}``."""
        return {k: (float(v), float(s)) for k, v, s in zip(self.names, self.x, self.std)}

    def viscoelasticity(self, name: str = "estimate", posture=None) -> Viscoelasticity:
        """The symmetrised estimate ``(R + R^T)/2``, ``(D + D^T)/2`` as a validated
        :class:`Viscoelasticity` (ParameterError if it is not positive definite)."""
        R = 0.5 * (self.R + self.R.T)
        D = 0.5 * (self.D + self.D.T)
        return viscoelasticity_from_matrices(R, D, name=name, posture=posture,
                                             citation=f"estimated ({self.method}) from a "
                                                      "perturbation log", kind="user")

    def to_dict(self) -> dict:
        """JSON-serialisable summary (no history)."""
        out = {"method": self.method, "n_samples": self.n_samples,
               "R": self.R.tolist(), "R_std": self.R_std.tolist(),
               "D": self.D.tolist(), "D_std": self.D_std.tolist(),
               "units": {"R": PARAM_UNITS["R"], "D": PARAM_UNITS["D"]},
               "parameters": {k: {"value": v, "std": s} for k, (v, s) in self.as_dict().items()},
               "noise_std_Nm": np.sqrt(self.noise_var).tolist(), "info": self.info}
        if self.M is not None:
            out["M"] = self.M.tolist()
        return out


def regressors(log: PerturbationLog, *, inertia=None, estimate_inertia: bool = False,
               intercept: bool = False):
    """Regressor matrices and targets of the linearised model (module docstring).

    Parameters
    ----------
    log : PerturbationLog
    inertia : array_like, shape (2, 2), optional
        Arm inertia [kg m^2]; default ``log.inertia``. Ignored with ``estimate_inertia``.
    estimate_inertia : bool
        Add ``M11, M12, M22`` to the unknowns.
    intercept : bool
        Add a constant torque per joint ``c1, c2`` [N m].

    Returns
    -------
    H : ndarray, shape (n, 2, p)
        Regressor rows per sample and joint.
    y : ndarray, shape (n, 2)
        Targets [N m].
    names : tuple of str
        Parameter names (length p).

    Raises
    ------
    InputFileError
        If the inertia is needed and not known.
    """
    dq, dqd, dqdd, dtau = (np.asarray(a, dtype=float) for a in
                           (log.dq, log.dqd, log.dqdd, log.dtau))
    n = len(dq)
    names = list(PARAM_NAMES)
    blocks_1 = [dq, np.zeros((n, 2)), dqd, np.zeros((n, 2))]
    blocks_2 = [np.zeros((n, 2)), dq, np.zeros((n, 2)), dqd]
    y = dtau.copy()
    if estimate_inertia:
        names += list(INERTIA_NAMES)
        z = np.zeros((n, 1))
        blocks_1.append(np.column_stack([dqdd[:, 0], dqdd[:, 1], z[:, 0]]))
        blocks_2.append(np.column_stack([z[:, 0], dqdd[:, 0], dqdd[:, 1]]))
    else:
        M = log.inertia if inertia is None else inertia
        if M is None:
            raise InputFileError("perturbation log: inertia: expected the arm inertia at the "
                                 "posture (sidecar \"inertia\" or --inertia M11,M12,M22) or "
                                 "estimate_inertia, got none")
        M = np.asarray(M, dtype=float)
        if M.shape != (2, 2) or not np.all(np.isfinite(M)):
            raise InputFileError(f"inertia: expected a finite 2x2 matrix [kg m^2], got {M.tolist()!r}")
        y = y - dqdd @ M.T
    if intercept:
        names += list(INTERCEPT_NAMES)
        one, zero = np.ones((n, 1)), np.zeros((n, 1))
        blocks_1.append(np.hstack([one, zero]))
        blocks_2.append(np.hstack([zero, one]))
    H = np.stack([np.hstack(blocks_1), np.hstack(blocks_2)], axis=1)
    return H, y, tuple(names)


def _hac_meat(Z, e, lags: int) -> np.ndarray:
    """Newey-West (Bartlett) estimate of sum_{s,t} z_s e_s e_t z_t^T for time-ordered rows."""
    g = Z * e[:, None]
    S = g.T @ g
    for lag in range(1, lags + 1):
        w = 1.0 - lag / (lags + 1.0)
        G = g[lag:].T @ g[:-lag]
        S += w * (G + G.T)
    return S


def estimate_ls(log: PerturbationLog, *, inertia=None, estimate_inertia: bool = False,
                intercept: bool = False, hac_window: float = HAC_WINDOW) -> Estimate:
    """Weighted batch least-squares estimate of R and D (module docstring).

    Parameters
    ----------
    log : PerturbationLog
    inertia, estimate_inertia, intercept
        See :func:`regressors`.
    hac_window : float
        Newey-West lag window [s] for residual autocorrelation in the covariance (converted to
        samples with the median sample time); 0 = the white-residual covariance.

    Returns
    -------
    Estimate
    """
    H, y, names = regressors(log, inertia=inertia, estimate_inertia=estimate_inertia,
                             intercept=intercept)
    n, _, p = H.shape
    if 2 * n <= p:
        raise InputFileError(f"perturbation log: expected more than {p // 2} samples, got {n}")
    A = H.reshape(2 * n, p)
    b = y.reshape(2 * n)
    x0, *_ = np.linalg.lstsq(A, b, rcond=None)
    res0 = (b - A @ x0).reshape(n, 2)
    var = np.maximum(np.sum(res0**2, axis=0) / max(n - p / 2.0, 1.0), np.finfo(float).tiny)
    w = np.tile(1.0 / np.sqrt(var), n)
    Aw, bw = A * w[:, None], b * w
    x, _, rank, sv = np.linalg.lstsq(Aw, bw, rcond=None)
    if rank < p:
        raise InputFileError(f"perturbation log: expected perturbations that excite every "
                             f"parameter (regressor rank {p}), got rank {rank}")
    ew = bw - Aw @ x
    s2 = float(ew @ ew) / (2 * n - p)
    AtA_inv = np.linalg.inv(Aw.T @ Aw)
    cov_white = s2 * AtA_inv
    if not (np.isfinite(hac_window) and hac_window >= 0):
        raise ParameterError(f"hac_window: expected a time >= 0 [s], got {hac_window!r}")
    lags = int(round(hac_window / float(np.median(np.diff(log.t))))) if hac_window > 0 else 0
    lags = min(lags, n // 4)
    if lags > 0:
        # time-ordered rows: sum both equations of a sample, then lag over samples
        g = (Aw * ew[:, None]).reshape(n, 2, p).sum(axis=1)
        S = _hac_meat(g, np.ones(n), lags)
        cov = AtA_inv @ S @ AtA_inv
        cov = 0.5 * (cov + cov.T)
    else:
        cov = cov_white
    ratio = float(np.mean(np.diag(cov) / np.diag(cov_white)))
    res = (b - A @ x).reshape(n, 2)
    noise_var = np.sum(res**2, axis=0) / max(n - p / 2.0, 1.0)
    return Estimate(method="ls", names=names, x=x, cov=cov, n_samples=n, noise_var=noise_var,
                    info={"weights_Nm": np.sqrt(var).tolist(), "chi2_per_dof": s2,
                          "hac_window_s": float(hac_window), "hac_lags": lags,
                          "variance_ratio": ratio, "condition": float(sv[0] / sv[-1])})


def run_filter(H, y, r, *, method: str = "ud", q_rw=Q_RANDOM_WALK, prior_std=PRIOR_STD,
               x0=None, dtype=np.float64, keep_history: bool = True):
    """Run a Kalman filter over regressor rows ``H (n, m, p)`` and targets ``y (n, m)``.

    Parameters
    ----------
    H : ndarray, shape (n, m, p)
    y : ndarray, shape (n, m)
    r : array_like, shape (m,)
        Measurement noise variances.
    method : {"kf", "ud"}
    q_rw : float or array_like, shape (p,)
        Random-walk variance per sample.
    prior_std : float or array_like, shape (p,)
        Prior standard deviation (prior mean ``x0``, default 0).
    dtype : numpy dtype
    keep_history : bool

    Returns
    -------
    filt : KalmanFilter or UDKalmanFilter
        The filter after the last sample.
    history, std_history : ndarray, shape (n, p) or None
    """
    n, m, p = H.shape
    x0 = np.zeros(p) if x0 is None else np.asarray(x0, dtype=float)
    P0 = np.diag(np.broadcast_to(np.asarray(prior_std, dtype=float) ** 2, (p,)))
    if method == "kf":
        filt = KalmanFilter(x0, P0, q_rw, dtype=dtype)
    elif method == "ud":
        filt = UDKalmanFilter(x0, P0, q_rw, dtype=dtype)
    else:
        raise ParameterError(f"method: expected 'kf' or 'ud', got {method!r}")
    H = np.asarray(H, dtype=dtype)
    y = np.asarray(y, dtype=dtype)
    r = np.asarray(r, dtype=dtype)
    hist = np.empty((n, p)) if keep_history else None
    shist = np.empty((n, p)) if keep_history else None
    for k in range(n):
        if k:
            filt.predict()
        filt.update(H[k], y[k], r)
        if keep_history:
            hist[k] = filt.x
            if method == "ud":
                shist[k] = np.sqrt((filt.U**2) @ filt.d)
            else:
                shist[k] = np.sqrt(np.clip(np.diag(filt.P), 0, None))
    return filt, hist, shist


def estimate_kalman(log: PerturbationLog, *, method: str = "ud", inertia=None,
                    estimate_inertia: bool = False, intercept: bool = False,
                    noise_var=None, q_rw=Q_RANDOM_WALK, prior_std=PRIOR_STD,
                    dtype=np.float64, keep_history: bool = True) -> Estimate:
    """Kalman-filter estimate of R and D with a random-walk parameter model.

    Parameters
    ----------
    log : PerturbationLog
    method : {"ud", "kf"}
        UD-factorised (Bierman / Thornton) or conventional filter.
    inertia, estimate_inertia, intercept
        See :func:`regressors`.
    noise_var : array_like, shape (2,), optional
        Equation noise variance per joint [N^2 m^2]; default: the residual variances of
        :func:`estimate_ls` times its ``variance_ratio`` if > 1 (module docstring; the filter needs
        them and the log does not carry them).
    q_rw : float or array_like
        Random-walk variance per sample [unit^2] (default :data:`Q_RANDOM_WALK`, assumed).
    prior_std : float or array_like
        Prior standard deviation around 0 (default :data:`PRIOR_STD`, assumed).
    dtype : numpy dtype
        Arithmetic precision.
    keep_history : bool
        Keep the estimate and its std after every sample.

    Returns
    -------
    Estimate
        ``cov`` is the filter's final covariance.
    """
    if method not in ("kf", "ud"):
        raise ParameterError(f"method: expected 'kf' or 'ud', got {method!r}")
    H, y, names = regressors(log, inertia=inertia, estimate_inertia=estimate_inertia,
                             intercept=intercept)
    if noise_var is None:
        ls = estimate_ls(log, inertia=inertia, estimate_inertia=estimate_inertia,
                         intercept=intercept)
        noise_var = ls.noise_var * max(ls.info["variance_ratio"], 1.0)
    noise_var = np.asarray(noise_var, dtype=float)
    if noise_var.shape != (2,) or not np.all(noise_var > 0):
        raise ParameterError(f"noise_var: expected 2 positive variances [N^2 m^2], got {noise_var!r}")
    filt, hist, shist = run_filter(H, y, noise_var, method=method, q_rw=q_rw,
                                   prior_std=prior_std, dtype=dtype, keep_history=keep_history)
    cov = np.asarray(filt.cov, dtype=float)
    return Estimate(method=method, names=names, x=np.asarray(filt.x, dtype=float), cov=cov,
                    n_samples=len(y), noise_var=noise_var, history=hist, std_history=shist,
                    info={"q_rw": float(np.max(q_rw)), "prior_std": float(np.max(prior_std)),
                          "dtype": str(np.dtype(dtype))})


def estimate(log: PerturbationLog, method: str = "ls", **kwargs) -> Estimate:
    """Dispatch to :func:`estimate_ls` (``"ls"``) or :func:`estimate_kalman` (``"kf"``, ``"ud"``)."""
    if method == "ls":
        return estimate_ls(log, **kwargs)
    if method in ("kf", "ud"):
        return estimate_kalman(log, method=method, **kwargs)
    raise ParameterError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
