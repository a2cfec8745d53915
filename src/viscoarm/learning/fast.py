"""Fast evaluation of a fitted :class:`~viscoarm.learning.svr.SVRFeedforward` for the control loop.

``SVR.predict`` costs about 100 us per call whatever the model size (input validation and the
libsvm call), which dominates a simulated 100 Hz loop. A fitted RBF epsilon-SVR is just
(paper eq. 43-44)::

    f(x) = sum_k dual_coef[k] * exp(-gamma * ||z - sv[k]||^2) + intercept,
    z = (features(x) - mean) / scale

so :class:`FastSVRPredictor` packs the support vectors, dual coefficients, intercepts, kernel
widths, feature codes and standardisation of both links into plain float64/int64 arrays and
evaluates them in a numba-compiled kernel. :func:`rbf_reference` and :func:`reference_predict`
are the slow, obvious numpy versions of the same sum (the check used in scikit-learn's own
tests: ``np.dot(rbfs, dual_coef.T) + intercept``); the tests compare all three.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import ParameterError
from .features import build_features

MAX_FEATURES = 8   # feature codes 0..7 (features.py); a link uses each at most once

# exp(-x) kernel constants: Cody-Waite split of ln 2 (fdlibm's values) and the clamp below
# which exp is treated as exp(-700) ~ 1e-304 (contributions < 1e-300 V, far below 1e-9 V)
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_EXP_CLAMP = 700.0


@njit(cache=True, error_model="numpy")
def exp_neg_inplace(x):
    """Overwrite ``x`` (1-D, finite, >= 0) with ``exp(-x)``, vectorisable (no libm call).

    numba calls libm's scalar ``exp`` (about 4.5 ns each; no SVML here); this range-reduced
    version, ``exp(a) = 2^k p(r)``, ``a = k ln2 + r``, ``|r| <= ln2 / 2``, ``p`` the degree-13
    Taylor polynomial (truncation < 5e-18), vectorises to SIMD and agrees with ``np.exp`` to
    about 2 ulp (tested). Arguments beyond 700 give exp(-700).
    """
    n = x.shape[0]
    k = np.empty(n, dtype=np.int64)
    for i in range(n):
        a = -x[i]
        if a < -_EXP_CLAMP:
            a = -_EXP_CLAMP
        kf = np.floor(a * _LOG2E + 0.5)
        r = (a - kf * _LN2_HI) - kf * _LN2_LO
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        x[i] = p * r + 1.0
        k[i] = np.int64(kf) << 52
    bits = x.view(np.int64)          # multiply by 2^k: add k to the exponent field
    for i in range(n):
        bits[i] += k[i]


@njit(cache=True, fastmath={"reassoc", "contract"})
def _dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def _eval_row(x, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, out):
    """Evaluate both links at one state row ``x`` (6,) into ``out`` (2,) [V].

    A link whose standardised features are not finite (NaN or inf in ``x``) gives NaN.
    """
    z = np.empty(MAX_FEATURES)
    d2 = np.empty(max(start[1] - start[0], start[2] - start[1]))
    for link in range(2):
        nf = nfeat[link]
        finite = True
        for j in range(nf):
            c = codes[link, j]
            if c < 6:
                v = x[c]
            elif c == 6:
                v = np.cos(x[1])
            else:
                v = np.sin(x[1])
            z[j] = (v - mean[link, j]) / scale[link, j]
            finite = finite and np.isfinite(z[j])
        if not finite:
            out[link] = np.nan
            continue
        s0, s1 = start[link], start[link + 1]
        n = s1 - s0
        d = d2[:n]
        d[:] = 0.0
        for j in range(nf):               # squared distances, contiguous over support vectors
            zj = z[j]
            row = svT[j, s0:s1]
            for k in range(n):
                e = zj - row[k]
                d[k] += e * e
        g = gamma[link]
        for k in range(n):
            d[k] *= g
        exp_neg_inplace(d)                # d <- exp(-gamma ||z - sv_k||^2)
        out[link] = _dot(coef[s0:s1], d) + intercept[link]


@njit(cache=True)
def _eval_rows(X, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, out):
    """Evaluate both links at every row of ``X`` (n, 6) into ``out`` (n, 2)."""
    for i in range(X.shape[0]):
        _eval_row(X[i], codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, out[i])


@njit(cache=True)
def _eval_state(q, qd, qdd, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept):
    """Evaluate both links at the state (q, qd, qdd), each (2,); returns (2,)."""
    x = np.empty(6)
    x[0] = q[0]
    x[1] = q[1]
    x[2] = qd[0]
    x[3] = qd[1]
    x[4] = qdd[0]
    x[5] = qdd[1]
    out = np.empty(2)
    _eval_row(x, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, out)
    return out


class FastSVRPredictor:
    """Compiled evaluator of a fitted two-link SVR feedforward (no scikit-learn per call).

    Build it with :meth:`SVRFeedforward.fast_predictor` or :meth:`from_links`.

    Attributes (packed, read-only)
    ------------------------------
    codes : ndarray of int64, shape (2, 8)
        Feature codes per link (padded with -1).
    nfeat : ndarray of int64, shape (2,)
        Number of features per link.
    mean, scale : ndarray, shape (2, 8)
        Standardisation per link and feature [feature units] (padded with 0 and 1).
    svT : ndarray, shape (8, S1 + S2)
        Support vectors of link 1 then link 2, one per column [standardised features]
        (transposed so that the kernel runs over contiguous memory; padded with 0).
    coef : ndarray, shape (S1 + S2,)
        Dual coefficients [V].
    start : ndarray of int64, shape (3,)
        Link ``l``'s support vectors are rows ``start[l]:start[l + 1]``.
    gamma : ndarray, shape (2,)
        Kernel coefficients.
    intercept : ndarray, shape (2,)
        Intercepts [V].
    """

    def __init__(self, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept):
        arrays = dict(codes=(codes, np.int64), nfeat=(nfeat, np.int64), mean=(mean, np.float64),
                      scale=(scale, np.float64), svT=(svT, np.float64), coef=(coef, np.float64),
                      start=(start, np.int64), gamma=(gamma, np.float64),
                      intercept=(intercept, np.float64))
        for name, (a, dtype) in arrays.items():
            a = np.ascontiguousarray(a, dtype=dtype).copy()
            a.setflags(write=False)
            setattr(self, name, a)
        self._args = (self.codes, self.nfeat, self.mean, self.scale, self.svT, self.coef,
                      self.start, self.gamma, self.intercept)

    @classmethod
    def from_links(cls, links) -> "FastSVRPredictor":
        """Pack two links' arrays (dicts as returned by ``SVRFeedforward.link_arrays``)."""
        links = list(links)
        if len(links) != 2:
            raise ParameterError(f"links: expected 2 (link 1, link 2), got {len(links)}")
        codes = -np.ones((2, MAX_FEATURES), dtype=np.int64)
        mean = np.zeros((2, MAX_FEATURES))
        scale = np.ones((2, MAX_FEATURES))
        nfeat = np.zeros(2, dtype=np.int64)
        n_sv = [np.asarray(d["support_vectors"]).shape[0] for d in links]
        svT = np.zeros((MAX_FEATURES, sum(n_sv)))
        coef = np.zeros(sum(n_sv))
        start = np.array([0, n_sv[0], n_sv[0] + n_sv[1]], dtype=np.int64)
        for k, d in enumerate(links):
            c = np.asarray(d["codes"], dtype=np.int64)
            nf = c.shape[0]
            S = np.asarray(d["support_vectors"], dtype=float)
            if not (1 <= nf <= MAX_FEATURES and np.all((c >= 0) & (c < MAX_FEATURES))
                    and S.ndim == 2 and S.shape[1] == nf
                    and np.asarray(d["dual_coef"]).shape == (S.shape[0],)):
                raise ParameterError(
                    f"link {k + 1} arrays: expected codes (F,) in 0..7, support_vectors (S, F) "
                    f"and dual_coef (S,), got codes {c.tolist()}, support_vectors {S.shape}, "
                    f"dual_coef {np.asarray(d['dual_coef']).shape}")
            nfeat[k] = nf
            codes[k, :nf] = c
            mean[k, :nf] = d["mean"]
            scale[k, :nf] = d["scale"]
            svT[:nf, start[k]:start[k + 1]] = S.T
            coef[start[k]:start[k + 1]] = d["dual_coef"]
        gamma = np.array([float(d["gamma"]) for d in links])
        intercept = np.array([float(d["intercept"]) for d in links])
        return cls(codes, nfeat, mean, scale, svT, coef, start, gamma, intercept)

    @classmethod
    def from_model(cls, model) -> "FastSVRPredictor":
        """Pack a fitted :class:`~viscoarm.learning.svr.SVRFeedforward`."""
        return cls.from_links([model.link_arrays(k) for k in range(2)])

    @property
    def n_support(self) -> np.ndarray:
        """Number of support vectors per link, shape (2,)."""
        return np.diff(self.start)

    def __call__(self, x) -> np.ndarray:
        """Voltages (2,) [V] at one state row ``x`` (6,) in ``STATE_COLUMNS`` order."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (6,):
            raise ParameterError(f"x: expected a state row of shape (6,), got shape {x.shape}")
        out = np.empty(2)
        _eval_row(x, *self._args, out)
        return out

    def voltage(self, q, qd, qdd) -> np.ndarray:
        """Voltages (2,) [V] at angle ``q`` [rad], velocity ``qd`` [rad/s], accel ``qdd``
        [rad/s^2], each shape (2,). The per-tick entry point of the control loop."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        qdd = np.asarray(qdd, dtype=np.float64)
        if q.shape != (2,) or qd.shape != (2,) or qdd.shape != (2,):
            raise ParameterError(f"q, qd, qdd: expected shapes (2,), got {q.shape}, {qd.shape}, "
                                 f"{qdd.shape}")
        return _eval_state(q, qd, qdd, *self._args)

    def predict(self, X) -> np.ndarray:
        """Voltages (n, 2) [V] at the state rows ``X`` (n, 6)."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 6:
            raise ParameterError(f"X: expected an array of shape (n, 6), got shape {X.shape}")
        out = np.empty((X.shape[0], 2))
        _eval_rows(X, *self._args, out)
        return out


# ---------------------------------------------------------------------------------------------
# slow, obvious references
# ---------------------------------------------------------------------------------------------
def rbf_reference(Z, support_vectors, dual_coef, intercept, gamma) -> np.ndarray:
    """RBF-SVR decision function in plain numpy: ``np.dot(rbfs, dual_coef.T) + intercept``.

    Parameters
    ----------
    Z : ndarray, shape (n, F)
        Inputs in the space the SVR was fitted on (standardised features).
    support_vectors : ndarray, shape (S, F)
    dual_coef : ndarray, shape (1, S) or (S,)
        ``SVR.dual_coef_`` [V].
    intercept : float or ndarray, shape (1,)
        ``SVR.intercept_`` [V].
    gamma : float
        Kernel coefficient, ``rbfs[i, k] = exp(-gamma ||Z_i - sv_k||^2)`` (paper eq. 44).

    Returns
    -------
    ndarray, shape (n,)
        ``f(Z)`` [V].
    """
    Z = np.asarray(Z, dtype=float)
    sv = np.asarray(support_vectors, dtype=float)
    d2 = np.sum((Z[:, None, :] - sv[None, :, :]) ** 2, axis=-1)
    rbfs = np.exp(-gamma * d2)
    return (np.dot(rbfs, np.atleast_2d(dual_coef).T) + intercept).ravel()


def reference_predict(model, X) -> np.ndarray:
    """Slow numpy evaluation of a fitted ``SVRFeedforward`` from its stored arrays, (n, 2) [V]."""
    X = np.asarray(X, dtype=float)
    out = []
    for k in range(2):
        d = model.link_arrays(k)
        Z = (build_features(X, d["codes"]) - d["mean"]) / d["scale"]
        out.append(rbf_reference(Z, d["support_vectors"], d["dual_coef"], d["intercept"],
                                 d["gamma"]))
    return np.column_stack(out)
