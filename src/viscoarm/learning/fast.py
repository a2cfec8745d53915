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
from . import gate as G
from .features import N_CODES, build_features

MAX_FEATURES = 8   # features of one link at most (codes 0..9 of features.py, each at most once)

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
def _feature(x, c, mcoef):
    """Feature code ``c`` (features.py table) of the state row ``x`` (6,)."""
    if c < 6:
        return x[c]
    if c == 6:
        return np.cos(x[1])
    if c == 7:
        return np.sin(x[1])
    # 8, 9: the mechanical model's voltage of link 1, 2 (features.mechanical_voltage)
    c2 = np.cos(x[1])
    s2 = np.sin(x[1])
    A, J2a, h = mcoef[0], mcoef[1], mcoef[2]
    m12 = J2a + h * c2
    if c == 8:
        tau = ((A + 2.0 * h * c2) * x[4] + m12 * x[5] - h * s2 * (2.0 * x[2] * x[3] + x[3] * x[3])
               + mcoef[3] * x[2])
        return tau / mcoef[5]
    tau = m12 * x[4] + J2a * x[5] + h * s2 * x[2] * x[2] + mcoef[4] * x[3]
    return tau / mcoef[6]


@njit(cache=True)
def _link_value(x, link, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef,
                z, d2):
    """One link's SVR output at ``x`` (6,) [V]; ``z`` holds its standardised features after the
    call. NaN if a feature is not finite."""
    nf = nfeat[link]
    finite = True
    for j in range(nf):
        z[j] = (_feature(x, codes[link, j], mcoef) - mean[link, j]) / scale[link, j]
        finite = finite and np.isfinite(z[j])
    if not finite:
        return np.nan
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
    return _dot(coef[s0:s1], d) + intercept[link]


@njit(cache=True)
def _link_gate(z, link, nfeat, gT, gstart, gbw, glog, d2):
    """The density gate of ``link`` at its standardised features ``z`` (gate.py), in [0, 1]."""
    s0, s1 = gstart[link], gstart[link + 1]
    n = s1 - s0
    if n == 0:
        return 1.0
    d = d2[:n]
    d[:] = 0.0
    for j in range(nfeat[link]):
        zj = z[j]
        row = gT[j, s0:s1]
        for k in range(n):
            e = zj - row[k]
            d[k] += e * e
    c = 1.0 / (2.0 * gbw[link] * gbw[link])
    for k in range(n):
        d[k] *= c
    exp_neg_inplace(d)
    rho = 0.0
    for k in range(n):
        rho += d[k]
    if not rho > 0.0:
        return 0.0
    s = (np.log(rho) - glog[link, 0]) / (glog[link, 1] - glog[link, 0])
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def density_rows(Z, C, bandwidth):
    """``rho(z) = sum_i exp(-||z - c_i||^2 / (2 h^2))`` at every row of ``Z`` (n, F) over the
    centres ``C`` (m, F); the compiled twin of :func:`viscoarm.learning.gate.density`."""
    n, m, nf = Z.shape[0], C.shape[0], Z.shape[1]
    CT = np.ascontiguousarray(C.T)
    out = np.empty(n)
    d = np.empty(m)
    c = 1.0 / (2.0 * bandwidth * bandwidth)
    for i in range(n):
        d[:] = 0.0
        for j in range(nf):
            zj = Z[i, j]
            row = CT[j]
            for k in range(m):
                e = zj - row[k]
                d[k] += e * e
        for k in range(m):
            d[k] *= c
        exp_neg_inplace(d)
        s = 0.0
        for k in range(m):
            s += d[k]
        out[i] = s
    return out


@njit(cache=True)
def _eval_row(x, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef, anchor,
              rest0, gT, gstart, gbw, glog, out, gate):
    """Both links at one state row ``x`` (6,): the anchored SVR output into ``out`` (2,) [V]
    and the gate into ``gate`` (2,). A link whose features are not finite gives NaN.
    ``rest0[link]`` is the link's output at rest when it does not depend on the angles (NaN:
    evaluate it at the row's angles)."""
    z = np.empty(MAX_FEATURES)
    zr = np.empty(MAX_FEATURES)
    n_d = max(start[1] - start[0], start[2] - start[1], gstart[1] - gstart[0],
              gstart[2] - gstart[1], 1)
    d2 = np.empty(n_d)
    rest = x.copy()
    rest[2:] = 0.0
    for link in range(2):
        v = _link_value(x, link, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept,
                        mcoef, z, d2)
        if not np.isfinite(v):
            out[link] = np.nan
            gate[link] = np.nan
            continue
        if anchor:
            if np.isfinite(rest0[link]):
                v -= rest0[link]
            else:
                v -= _link_value(rest, link, codes, nfeat, mean, scale, svT, coef, start,
                                 gamma, intercept, mcoef, zr, d2)
        out[link] = v
        gate[link] = _link_gate(z, link, nfeat, gT, gstart, gbw, glog, d2)


@njit(cache=True)
def _eval_rows(X, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef, anchor,
               rest0, gT, gstart, gbw, glog, out, gate):
    """Both links at every row of ``X`` (n, 6) into ``out`` and ``gate`` (n, 2)."""
    for i in range(X.shape[0]):
        _eval_row(X[i], codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef,
                  anchor, rest0, gT, gstart, gbw, glog, out[i], gate[i])


@njit(cache=True)
def _eval_state(q, qd, qdd, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef,
                anchor, rest0, gT, gstart, gbw, glog):
    """Gated output of both links at the state (q, qd, qdd), each (2,); returns (2,) [V]."""
    x = np.empty(6)
    x[0] = q[0]
    x[1] = q[1]
    x[2] = qd[0]
    x[3] = qd[1]
    x[4] = qdd[0]
    x[5] = qdd[1]
    out = np.empty(2)
    gate = np.empty(2)
    _eval_row(x, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef, anchor,
              rest0, gT, gstart, gbw, glog, out, gate)
    return out * gate


class FastSVRPredictor:
    """Compiled evaluator of a fitted two-link SVR feedforward (no scikit-learn per call).

    Build it with :meth:`SVRFeedforward.fast_predictor` or :meth:`from_links`. It evaluates what
    :meth:`SVRFeedforward.predict_parts` does: the anchored SVR output and the gate.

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
    mcoef : ndarray, shape (7,)
        Mechanical-model coefficients of features 8, 9 (zeros and unit gains if unused).
    anchor : bool
        Subtract the output at rest.
    gT : ndarray, shape (8, G1 + G2)
        The gate's centres of link 1 then link 2, one per column (G = 0: no gate).
    gstart : ndarray of int64, shape (3,)
        Link ``l``'s centres are columns ``gstart[l]:gstart[l + 1]``.
    gbw : ndarray, shape (2,)
        Gate bandwidths (1 where no gate).
    glog : ndarray, shape (2, 2)
        ``ln rho_lo, ln rho_hi`` per link (0, 1 where no gate).
    """

    def __init__(self, codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef=None,
                 anchor=False, gT=None, gstart=None, gbw=None, glog=None):
        if mcoef is None:
            mcoef = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
        if gT is None:
            gT, gstart = np.zeros((MAX_FEATURES, 0)), np.zeros(3, dtype=np.int64)
            gbw, glog = np.ones(2), np.array([[0.0, 1.0], [0.0, 1.0]])
        arrays = dict(codes=(codes, np.int64), nfeat=(nfeat, np.int64), mean=(mean, np.float64),
                      scale=(scale, np.float64), svT=(svT, np.float64), coef=(coef, np.float64),
                      start=(start, np.int64), gamma=(gamma, np.float64),
                      intercept=(intercept, np.float64), mcoef=(mcoef, np.float64),
                      gT=(gT, np.float64), gstart=(gstart, np.int64), gbw=(gbw, np.float64),
                      glog=(glog, np.float64))
        for name, (a, dtype) in arrays.items():
            a = np.ascontiguousarray(a, dtype=dtype).copy()
            a.setflags(write=False)
            setattr(self, name, a)
        self.anchor = bool(anchor)
        # a link whose features at rest do not depend on the angles (velocities,
        # accelerations, the model's voltage: codes 2-5, 8, 9) has one output at rest
        rest0 = np.full(2, np.nan)
        if self.anchor:
            z, d2 = np.empty(MAX_FEATURES), np.empty(max(int(self.start[-1]), 1))
            for link in range(2):
                c = self.codes[link, :self.nfeat[link]]
                if np.all(np.isin(c, (2, 3, 4, 5, 8, 9))):
                    rest0[link] = _link_value(np.zeros(6), link, self.codes, self.nfeat,
                                              self.mean, self.scale, self.svT, self.coef,
                                              self.start, self.gamma, self.intercept,
                                              self.mcoef, z, d2)
        rest0.setflags(write=False)
        self.rest0 = rest0
        self._args = (self.codes, self.nfeat, self.mean, self.scale, self.svT, self.coef,
                      self.start, self.gamma, self.intercept, self.mcoef, self.anchor,
                      self.rest0, self.gT, self.gstart, self.gbw, self.glog)

    @classmethod
    def from_links(cls, links) -> "FastSVRPredictor":
        """Pack two links' arrays (dicts as returned by ``SVRFeedforward.link_arrays``; the
        gate, anchor and mechanical entries are optional)."""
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
        n_g = [np.asarray(d.get("gate_centres", np.zeros((0, 1)))).shape[0] for d in links]
        gT = np.zeros((MAX_FEATURES, sum(n_g)))
        gstart = np.array([0, n_g[0], n_g[0] + n_g[1]], dtype=np.int64)
        gbw, glog = np.ones(2), np.array([[0.0, 1.0], [0.0, 1.0]])
        mcoef, anchor = None, False
        for k, d in enumerate(links):
            c = np.asarray(d["codes"], dtype=np.int64)
            nf = c.shape[0]
            S = np.asarray(d["support_vectors"], dtype=float)
            if not (1 <= nf <= MAX_FEATURES and np.all((c >= 0) & (c < N_CODES))
                    and S.ndim == 2 and S.shape[1] == nf
                    and np.asarray(d["dual_coef"]).shape == (S.shape[0],)):
                raise ParameterError(
                    f"link {k + 1} arrays: expected codes (F,) in 0..{N_CODES - 1}, "
                    f"support_vectors (S, F) and dual_coef (S,), got codes {c.tolist()}, "
                    f"support_vectors {S.shape}, dual_coef {np.asarray(d['dual_coef']).shape}")
            nfeat[k] = nf
            codes[k, :nf] = c
            mean[k, :nf] = d["mean"]
            scale[k, :nf] = d["scale"]
            svT[:nf, start[k]:start[k + 1]] = S.T
            coef[start[k]:start[k + 1]] = d["dual_coef"]
            if n_g[k]:
                Cg = np.asarray(d["gate_centres"], dtype=float)
                lo, hi = (float(v) for v in d["gate_levels"])
                if Cg.shape[1] != nf or not (0 < lo < hi) or not d["gate_bandwidth"] > 0:
                    raise ParameterError(f"link {k + 1} gate: expected centres (G, {nf}), "
                                         f"levels 0 < lo < hi and a positive bandwidth, got "
                                         f"{Cg.shape}, {(lo, hi)}, {d['gate_bandwidth']!r}")
                gT[:nf, gstart[k]:gstart[k + 1]] = Cg.T
                gbw[k] = float(d["gate_bandwidth"])
                glog[k] = (np.log(lo), np.log(hi))
            if np.any(c >= 8):
                if d.get("mechanical") is None:
                    raise ParameterError(f"link {k + 1} arrays: expected the mechanical "
                                         "coefficients for features 8, 9, got none")
                mcoef = np.asarray(d["mechanical"], dtype=float)
            anchor = anchor or bool(d.get("anchor", False))
        gamma = np.array([float(d["gamma"]) for d in links])
        intercept = np.array([float(d["intercept"]) for d in links])
        return cls(codes, nfeat, mean, scale, svT, coef, start, gamma, intercept, mcoef, anchor,
                   gT, gstart, gbw, glog)

    @classmethod
    def from_model(cls, model) -> "FastSVRPredictor":
        """Pack a fitted :class:`~viscoarm.learning.svr.SVRFeedforward`."""
        return cls.from_links([model.link_arrays(k) for k in range(2)])

    @property
    def n_support(self) -> np.ndarray:
        """Number of support vectors per link, shape (2,)."""
        return np.diff(self.start)

    @property
    def gated(self) -> bool:
        """True if a link has a gate."""
        return bool(self.gstart[-1] > 0)

    def __call__(self, x) -> np.ndarray:
        """Gated voltages (2,) [V] at one state row ``x`` (6,) in ``STATE_COLUMNS`` order."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (6,):
            raise ParameterError(f"x: expected a state row of shape (6,), got shape {x.shape}")
        out = np.empty(2)
        gate = np.empty(2)
        _eval_row(x, *self._args, out, gate)
        return out * gate

    def voltage(self, q, qd, qdd) -> np.ndarray:
        """Gated voltages (2,) [V] at angle ``q`` [rad], velocity ``qd`` [rad/s], accel ``qdd``
        [rad/s^2], each shape (2,). The per-tick entry point of the control loop."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        qdd = np.asarray(qdd, dtype=np.float64)
        if q.shape != (2,) or qd.shape != (2,) or qdd.shape != (2,):
            raise ParameterError(f"q, qd, qdd: expected shapes (2,), got {q.shape}, {qd.shape}, "
                                 f"{qdd.shape}")
        return _eval_state(q, qd, qdd, *self._args)

    def predict_parts(self, X) -> tuple[np.ndarray, np.ndarray]:
        """The anchored output [V] and the gate [-] at the state rows ``X`` (n, 6), each (n, 2)
        (:meth:`SVRFeedforward.predict_parts`)."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 6:
            raise ParameterError(f"X: expected an array of shape (n, 6), got shape {X.shape}")
        # a reference at rest repeats its row: evaluate each distinct row once
        U, inv = np.unique(X, axis=0, return_inverse=True)
        if U.shape[0] > 0.8 * X.shape[0]:
            U, inv = X, None
        out = np.empty((U.shape[0], 2))
        gate = np.empty((U.shape[0], 2))
        _eval_rows(np.ascontiguousarray(U), *self._args, out, gate)
        if inv is None:
            return out, gate
        inv = np.asarray(inv).reshape(-1)
        return out[inv], gate[inv]

    def predict(self, X) -> np.ndarray:
        """Gated voltages (n, 2) [V] at the state rows ``X`` (n, 6)."""
        out, gate = self.predict_parts(X)
        return out * gate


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


def reference_parts(model, X) -> tuple[np.ndarray, np.ndarray]:
    """Slow numpy evaluation of a fitted ``SVRFeedforward`` from its stored arrays: the
    anchored output [V] and the gate, each (n, 2) (the reference of
    :meth:`FastSVRPredictor.predict_parts`)."""
    X = np.asarray(X, dtype=float)
    rest = X.copy()
    rest[:, 2:] = 0.0
    out, gate = [], []
    for k in range(2):
        d = model.link_arrays(k)

        def f(rows):
            Z = (build_features(rows, d["codes"], d["mechanical"]) - d["mean"]) / d["scale"]
            return Z, rbf_reference(Z, d["support_vectors"], d["dual_coef"], d["intercept"],
                                    d["gamma"])
        Z, v = f(X)
        if d["anchor"]:
            v = v - f(rest)[1]
        out.append(v)
        if d["gate_centres"].shape[0]:
            lo, hi = d["gate_levels"]
            gate.append(G.gate_values(Z, d["gate_centres"], d["gate_bandwidth"], lo, hi))
        else:
            gate.append(np.ones(X.shape[0]))
    return np.column_stack(out), np.column_stack(gate)


def reference_predict(model, X) -> np.ndarray:
    """Slow numpy evaluation of a fitted ``SVRFeedforward`` from its stored arrays, (n, 2) [V]
    (anchored output times the gate)."""
    out, gate = reference_parts(model, X)
    return out * gate
