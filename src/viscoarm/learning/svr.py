"""The SVR feedforward learner: one RBF-kernel ``sklearn.svm.SVR`` per link (paper 2.2, 4.2).

The learner maps the state of the arm to the voltage applied to each motor driver, the inverse
of the plant's direction (paper section 4.2): trained on data logged under PD control
(measured angle, velocity -> applied voltage), deployed with the *target* angle and velocity.

Kernel width (``gamma``, with ``K(x, x') = exp(-gamma ||z - z'||^2)`` on the link's features
``z``):

``"paper"``
    Paper eq. 44-45: ``K = exp(-||x - x'||^2 / (2 sigma^2))`` with ``sigma^2`` the variance of that
    link's *output* data, ``sigma^2 = 1/N sum (y_i - mean(y))^2`` [V^2] (population variance,
    1/N as eq. 45 writes). So ``gamma = 1 / (2 sigma^2)``. The paper takes this number as the
    kernel's squared length scale in input space, which mixes units (V^2 against rad^2 and
    (rad/s)^2); we apply it to the *standardised* inputs (each feature shifted by its training
    mean and divided by its training standard deviation) when ``standardize=True``, so the
    rule at least does not depend on the input units. With ``standardize=False`` it is applied
    to the raw features (rad, rad/s, rad/s^2), literally as the paper writes.
``"scale"``
    scikit-learn's rule ``gamma = 1 / (n_features * Z.var())`` on the (standardised) features
    ``Z`` of that link, 1.0 if the variance is 0.
float or (float, float)
    A fixed ``gamma`` [1/(unit of z)^2] for both links or per link.

Standardisation uses :class:`sklearn.preprocessing.StandardScaler` statistics (mean and
population standard deviation, scale 1 for a constant feature); the transform is
``z = (f - mean) / scale``.

Beyond the paper, two options shape what :meth:`SVRFeedforward.predict` returns (both off by
default, so the paper's learner is the plain SVR):

- ``anchor=True``: ``f(x) - f(x_rest)``, ``x_rest`` the same angles with zero velocity and
  acceleration. A horizontal arm at rest needs no voltage; the rest samples of PD data carry the
  voltage the arm happened to stick at inside the dead band, which the SVR would otherwise
  replay at every rest.
- ``gate="density"``: the output times the out-of-distribution gate of
  :mod:`viscoarm.learning.gate` (1 where the training data supports the input, smoothly 0 away
  from it).
"""
from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils._param_validation import InvalidParameterError, Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from ..errors import ParameterError
from . import gate as G
from .features import (N_MECH, STATE_COLUMNS, build_features, feature_codes, feature_names,
                       uses_mechanical)

N_PROBE = 16   # training rows kept in a fitted model to check a reconstructed one (model files)


def check_state_matrix(X, name: str = "X") -> np.ndarray:
    """Validate a state matrix: float array of shape (n, 6), finite, n >= 1.

    Parameters
    ----------
    X : array_like, shape (n, 6)
        Rows ``(theta1, theta2, omega1, omega2, alpha1, alpha2)`` [rad, rad/s, rad/s^2].
    name : str
        Name used in error messages.

    Returns
    -------
    ndarray of float64, shape (n, 6), C-contiguous
    """
    try:
        X = np.ascontiguousarray(X, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name}: expected a numeric array of shape (n, 6), got {type(X).__name__}")
    if X.ndim != 2 or X.shape[1] != len(STATE_COLUMNS) or X.shape[0] < 1:
        raise ParameterError(
            f"{name}: expected an array of shape (n, 6) with columns {', '.join(STATE_COLUMNS)}, "
            f"got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        r, c = np.argwhere(~np.isfinite(X))[0]
        raise ParameterError(
            f"{name}[{r}, {c}] ({STATE_COLUMNS[c]}): expected a finite number, got {X[r, c]!r}")
    return X


def _check_volts(y, n: int) -> np.ndarray:
    try:
        y = np.ascontiguousarray(y, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(
            f"y: expected a numeric array of shape ({n}, 2), got {type(y).__name__}")
    if y.shape != (n, 2):
        raise ParameterError(f"y: expected an array of shape ({n}, 2) [V], got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        r, c = np.argwhere(~np.isfinite(y))[0]
        raise ParameterError(f"y[{r}, {c}]: expected a finite voltage, got {y[r, c]!r}")
    return y


def _per_link(name: str, value, *, strict: bool) -> np.ndarray:
    """A scalar or a pair -> array (link 1, link 2), each > 0 (strict) or >= 0."""
    vals = np.atleast_1d(np.asarray(value, dtype=object))
    if vals.ndim != 1 or vals.shape[0] not in (1, 2):
        raise ParameterError(f"{name}: expected a number or a pair (link 1, link 2), got {value!r}")
    out = []
    for v in vals:
        ok = isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (v > 0 if strict else v >= 0)
        if not ok:
            want = "> 0" if strict else ">= 0"
            raise ParameterError(f"{name}: expected finite numbers {want} (one, or one per link), "
                                 f"got {value!r}")
        out.append(float(v))
    return np.array(out * 2 if len(out) == 1 else out)


def standardise(F: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``(F - mean) / scale``, the StandardScaler transform (features -> standardised)."""
    return (F - mean) / scale


def from_dataset(ds):
    """Learner input and target of a :class:`~viscoarm.learning.dataset.Dataset`.

    Returns
    -------
    X : ndarray, shape (n, 6)
        State matrix in :data:`~viscoarm.learning.features.STATE_COLUMNS` order.
    y : ndarray, shape (n, 2)
        Motor-driver voltages [V].
    """
    return ds.X, ds.y


class SVRFeedforward(RegressorMixin, BaseEstimator):
    """Feedforward voltage learned by support vector regression, one RBF ``SVR`` per link.

    Paper sections 2.2 (epsilon-SVR, eq. 24-43; RBF kernel eq. 44; kernel width eq. 45) and 4.2
    (input: angle and angular velocity; output: the voltage applied to the motor driver).

    Parameters
    ----------
    features : {"paper", "extended", "mechanical"}, default "paper"
        Feature set (see :mod:`viscoarm.learning.features`): ``"paper"`` gives link i its own
        (theta_i, omega_i); ``"extended"`` gives both links (cos theta2, sin theta2, omega1,
        omega2, alpha1, alpha2); ``"mechanical"`` gives link i (v_mech_i, omega_i), the
        mechanical model's voltage and its velocity (needs ``mechanical``).
    C : float or (float, float), default 0.1
        Regularisation constant (paper section 5.2; the paper chose 0.1 for both links), one for
        both links or one per link, > 0.
    epsilon : float or (float, float), default 0.01
        Width of the insensitive tube [V] (paper's epsilon, eq. 25-26), >= 0. The paper gives no
        value; 0.01 V is assumed (REFERENCE.md section 7): about 2 LSB of a 12-bit +-10 V DA.
    gamma : {"paper", "scale"} or float or (float, float), default "paper"
        Kernel-width rule (module docstring): ``"paper"`` is eq. 45, gamma = 1 / (2 var(y_i)).
    standardize : bool, default True
        Standardise each link's features with the training mean and standard deviation before
        the kernel. Assumed default: the kernel distance then weighs angle, velocity and
        acceleration comparably whatever their units.
    tol : float, default 1e-3
        Stopping tolerance of libsvm.
    max_iter : int, default -1
        Iteration limit of libsvm (-1: none).
    cache_size : float, default 200
        libsvm kernel cache [MB].
    mechanical : array_like of 7 floats, optional
        Coefficients of the mechanical model for the ``"mechanical"`` features
        (:func:`~viscoarm.learning.features.mechanical_coefficients`: [kg m^2] x 3,
        [N m s/rad] x 2, [N m/V] x 2).
    anchor : bool, default False
        Subtract the prediction at rest (module docstring). Off for the paper's learner; on for
        the residual learner (:mod:`viscoarm.learning.residual`).
    gate : {"none", "density"}, default "none"
        Out-of-distribution gate (:mod:`viscoarm.learning.gate`). ``"none"`` is the paper's
        learner as published; ``viscoarm train`` and the generalisation study use
        ``"density"``.
    gate_quantile : float, default 0.01
        Density quantile of the training inputs above which the output is fully trusted
        (assumed, :mod:`viscoarm.learning.gate`).
    gate_ratio : float, default 20
        The output is off where the density is this many times lower (assumed).
    gate_bandwidth : "scott" or float, default "scott"
        Kernel bandwidth of the density [standardised feature units]; ``"scott"``:
        ``n^(-1/(F + 4))``.
    gate_scope : {"movement", "point"}, default "movement"
        How the feedforward adapters apply the gate along a reference: the smallest gate of each
        movement, or pointwise (:mod:`viscoarm.learning.gate`). ``predict`` is pointwise.

    Attributes
    ----------
    estimators_ : list of sklearn.svm.SVR
        The fitted SVR of link 1 and of link 2 (inputs: standardised features).
    feature_codes_ : tuple of tuple of int
        Feature codes of each link.
    feature_names_ : tuple of list of str
        Feature names of each link.
    x_mean_, x_scale_ : list of ndarray
        Per link, feature means and scales of the standardisation (0 and 1 when off), in the
        units of the features.
    gamma_ : ndarray, shape (2,)
        Kernel coefficient used by each link [1/(unit of z)^2].
    C_, epsilon_ : ndarray, shape (2,)
        Resolved per-link C and epsilon [V].
    y_var_ : ndarray, shape (2,)
        Population variance of each link's training voltages [V^2] (eq. 45's sigma^2).
    n_support_ : ndarray of int, shape (2,)
        Number of support vectors of each link.
    n_features_in_ : int
        Always 6.
    X_probe_, y_probe_ : ndarray, shapes (m, 6) and (m, 2)
        Up to 16 evenly spaced training rows and the model's predictions there, kept so that a
        model rebuilt from a file can be checked against the original (:mod:`.modelfile`).
    gate_centres_ : list of ndarray, shape (n, F)
        Per link, the standardised training inputs the gate's density sums over (empty
        (0, F) without a gate).
    gate_bandwidth_ : ndarray, shape (2,)
        Bandwidth of each link's density (NaN without a gate).
    gate_levels_ : ndarray, shape (2, 2)
        Per link ``(rho_lo, rho_hi)`` [effective samples] (NaN without a gate).
    """

    _parameter_constraints: dict = {
        "features": [StrOptions({"paper", "extended", "mechanical"})],
        "C": [Interval(Real, 0.0, None, closed="neither"), "array-like"],
        "epsilon": [Interval(Real, 0.0, None, closed="left"), "array-like"],
        "gamma": [StrOptions({"paper", "scale"}), Interval(Real, 0.0, None, closed="neither"),
                  "array-like"],
        "standardize": ["boolean"],
        "tol": [Interval(Real, 0.0, None, closed="neither")],
        "max_iter": [Interval(Integral, -1, None, closed="left")],
        "cache_size": [Interval(Real, 0.0, None, closed="neither")],
        "mechanical": [None, "array-like"],
        "anchor": ["boolean"],
        "gate": [StrOptions(set(G.GATES))],
        "gate_quantile": [Interval(Real, 0.0, 1.0, closed="left")],
        "gate_ratio": [Interval(Real, 1.0, None, closed="neither")],
        "gate_bandwidth": [StrOptions({"scott"}), Interval(Real, 0.0, None, closed="neither")],
        "gate_scope": [StrOptions(set(G.SCOPES))],
    }

    def __init__(self, *, features="paper", C=0.1, epsilon=0.01, gamma="paper",
                 standardize=True, tol=1e-3, max_iter=-1, cache_size=200, mechanical=None,
                 anchor=False, gate="none", gate_quantile=G.GATE_QUANTILE,
                 gate_ratio=G.GATE_RATIO, gate_bandwidth=G.GATE_BANDWIDTH,
                 gate_scope="movement"):
        self.features = features
        self.C = C
        self.epsilon = epsilon
        self.gamma = gamma
        self.standardize = standardize
        self.tol = tol
        self.max_iter = max_iter
        self.cache_size = cache_size
        self.mechanical = mechanical
        self.anchor = anchor
        self.gate = gate
        self.gate_quantile = gate_quantile
        self.gate_ratio = gate_ratio
        self.gate_bandwidth = gate_bandwidth
        self.gate_scope = gate_scope

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = False
        return tags

    # ---- validation ----
    def _validated(self):
        """Check the hyperparameters; return per-link C, epsilon and the feature codes."""
        try:
            self._validate_params()
        except InvalidParameterError as exc:
            raise ParameterError(str(exc).splitlines()[0]) from None
        C = _per_link("C", self.C, strict=True)
        eps = _per_link("epsilon", self.epsilon, strict=False)
        if not isinstance(self.gamma, str):
            _per_link("gamma", self.gamma, strict=True)
        codes = feature_codes(self.features)
        self._mechanical_coef(codes)
        G.check_gate_settings(self.gate, self.gate_quantile, self.gate_ratio,
                              self.gate_bandwidth, self.gate_scope)
        return C, eps, codes

    def _mechanical_coef(self, codes):
        """The ``mechanical`` coefficients as an array (7,), or None if the features need none."""
        if self.mechanical is None:
            if uses_mechanical(codes):
                raise ParameterError(f"mechanical: expected the mechanical-model coefficients "
                                     f"(viscoarm.learning.features.mechanical_coefficients) "
                                     f"for features={self.features!r}, got None")
            return None
        try:
            coef = np.asarray(self.mechanical, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            coef = np.full(0, np.nan)
        if coef.shape != (N_MECH,) or not np.all(np.isfinite(coef)) or not np.all(coef[5:] != 0):
            raise ParameterError(f"mechanical: expected {N_MECH} finite coefficients with "
                                 f"non-zero chain gains, got {self.mechanical!r:.80}")
        return coef

    def _design(self, X, y_link, codes, link: int, mech=None):
        """Standardised features ``Z`` (n, F) of ``link``, their ``mean`` and ``scale``
        [feature units] and the kernel coefficient ``gamma`` (the rule of ``self.gamma``);
        ``mech``: the mechanical-model coefficients (7,) the features need, or None."""
        F = build_features(X, codes, mech)
        if self.standardize:
            sc = StandardScaler().fit(F)
            mean, scale = sc.mean_.copy(), sc.scale_.copy()
        else:
            mean, scale = np.zeros(F.shape[1]), np.ones(F.shape[1])
        Z = standardise(F, mean, scale)
        return Z, mean, scale, self._link_gamma(link, Z, y_link)

    def link_design(self, X, y, link: int):
        """What :meth:`fit` gives ``link``'s SVR, without fitting it.

        Parameters
        ----------
        X : array_like, shape (n, 6)
            States (``STATE_COLUMNS``) [rad, rad/s, rad/s^2].
        y : array_like, shape (n, 2)
            Voltages [V] (the ``"paper"`` kernel width depends on them, eq. 45).
        link : {0, 1}

        Returns
        -------
        Z : ndarray, shape (n, F)
            Standardised features of ``link`` (the SVR's inputs).
        mean, scale : ndarray, shape (F,)
            The standardisation [feature units]; apply it to new rows with
            :func:`standardise` on ``build_features(X_new, codes, mechanical)``.
        gamma : float
            Kernel coefficient [1/(unit of z)^2].
        """
        _, _, codes = self._validated()
        X = check_state_matrix(X, "X")
        y = _check_volts(y, X.shape[0])
        if link not in (0, 1):
            raise ParameterError(f"link: expected 0 or 1, got {link!r}")
        return self._design(X, y[:, link], codes[link], link, self._mechanical_coef(codes))

    def _link_gamma(self, link: int, Z: np.ndarray, y: np.ndarray) -> float:
        if isinstance(self.gamma, str) and self.gamma == "paper":
            var = float(np.var(y))          # eq. 45, 1/N
            if not var > 0:
                raise ParameterError(
                    f"y[:, {link}]: expected voltages with non-zero variance for gamma='paper' "
                    f"(eq. 45), got variance {var!r}")
            return 1.0 / (2.0 * var)
        if isinstance(self.gamma, str) and self.gamma == "scale":
            z_var = float(Z.var())          # scikit-learn's 'scale' rule
            return 1.0 / (Z.shape[1] * z_var) if z_var != 0 else 1.0
        return float(_per_link("gamma", self.gamma, strict=True)[link])

    # ---- estimator API ----
    def fit(self, X, y):
        """Fit one SVR per link.

        Parameters
        ----------
        X : array_like, shape (n, 6)
            Measured states, columns ``theta1, theta2 [rad], omega1, omega2 [rad/s],
            alpha1, alpha2 [rad/s^2]`` (``STATE_COLUMNS``).
        y : array_like, shape (n, 2)
            Voltage applied to each motor driver [V].

        Returns
        -------
        self
        """
        C, eps, codes = self._validated()
        X = check_state_matrix(X, "X")
        if X.shape[0] < 2:
            raise ParameterError(f"X: expected at least 2 training rows, got {X.shape[0]}")
        y = _check_volts(y, X.shape[0])
        mech = self._mechanical_coef(codes)
        estimators, means, scales, gammas, centres = [], [], [], [], []
        for link in range(2):
            Z, mean, scale, g = self._design(X, y[:, link], codes[link], link, mech)
            svr = SVR(kernel="rbf", C=C[link], epsilon=eps[link], gamma=g, tol=self.tol,
                      max_iter=self.max_iter, cache_size=self.cache_size)
            svr.fit(Z, y[:, link])
            estimators.append(svr)
            means.append(mean)
            scales.append(scale)
            gammas.append(g)
            centres.append(np.ascontiguousarray(Z) if self.gate != "none"
                           else np.zeros((0, Z.shape[1])))
        self._fit_gate(centres)
        self.mechanical_coef_ = mech
        self.estimators_ = estimators
        self.feature_codes_ = tuple(tuple(c) for c in codes)
        self.feature_names_ = tuple(feature_names(c) for c in codes)
        self.x_mean_, self.x_scale_ = means, scales
        self.gamma_ = np.array(gammas)
        self.C_, self.epsilon_ = C, eps
        self.y_var_ = np.var(y, axis=0)
        self.n_support_ = np.array([e.support_vectors_.shape[0] for e in estimators])
        self.n_features_in_ = len(STATE_COLUMNS)
        idx = np.linspace(0, X.shape[0] - 1, min(N_PROBE, X.shape[0])).round().astype(int)
        idx = np.unique(idx)
        self.X_probe_ = X[idx].copy()
        self.y_probe_ = self.predict(self.X_probe_)
        return self

    def _fit_gate(self, centres) -> None:
        """The gate's centres, bandwidths and density levels (``gate_*_`` attributes); the
        training densities through the compiled kernel (equal to ``gate.density``, tested)."""
        self.gate_centres_ = centres
        self.gate_bandwidth_ = np.full(2, np.nan)
        self.gate_levels_ = np.full((2, 2), np.nan)
        if self.gate == "none":
            return
        from .fast import density_rows
        for link, Z in enumerate(centres):
            h = (G.scott_bandwidth(*Z.shape) if self.gate_bandwidth == "scott"
                 else float(self.gate_bandwidth))
            self.gate_bandwidth_[link] = h
            hi = float(np.quantile(density_rows(Z, Z, h), self.gate_quantile))
            self.gate_levels_[link] = (hi / self.gate_ratio, hi)

    def link_features(self, X, link: int) -> np.ndarray:
        """Standardised features of ``link`` (0 or 1) for the state rows ``X`` (n, 6)."""
        check_is_fitted(self)
        X = check_state_matrix(X, "X")
        return standardise(build_features(X, self.feature_codes_[link],
                                          getattr(self, "mechanical_coef_", None)),
                           self.x_mean_[link], self.x_scale_[link])

    def _raw(self, X) -> np.ndarray:
        return np.column_stack([self.estimators_[k].predict(self.link_features(X, k))
                                for k in range(2)])

    def predict_parts(self, X) -> tuple[np.ndarray, np.ndarray]:
        """The anchored SVR output and the gate, both (n, 2): ``predict = output * gate``.

        Parameters
        ----------
        X : array_like, shape (n, 6)
            States in ``STATE_COLUMNS`` order [rad, rad/s, rad/s^2].

        Returns
        -------
        output : ndarray, shape (n, 2)
            ``f(x)`` [V], minus ``f(x_rest)`` with ``anchor=True`` (module docstring).
        gate : ndarray, shape (n, 2)
            The gate in [0, 1] (ones with ``gate="none"``).
        """
        check_is_fitted(self)
        X = check_state_matrix(X, "X")
        out = self._raw(X)
        if self.anchor:
            rest = X.copy()
            rest[:, 2:] = 0.0
            out = out - self._raw(rest)
        return out, self.gate_values(X)

    def gate_values(self, X) -> np.ndarray:
        """The out-of-distribution gate of each link at the state rows ``X``, (n, 2) in [0, 1]
        (:func:`viscoarm.learning.gate.gate_values`; ones with ``gate="none"``)."""
        check_is_fitted(self)
        X = check_state_matrix(X, "X")
        g = np.ones((X.shape[0], 2))
        if getattr(self, "gate", "none") == "none":
            return g
        for k in range(2):
            lo, hi = self.gate_levels_[k]
            g[:, k] = G.gate_values(self.link_features(X, k), self.gate_centres_[k],
                                    self.gate_bandwidth_[k], lo, hi)
        return g

    def predict(self, X) -> np.ndarray:
        """Feedforward voltage of each link through scikit-learn's ``SVR.predict``.

        With the paper's settings (``anchor=False``, ``gate="none"``) this is the SVR's output;
        else the anchored output times the gate (:meth:`predict_parts`).

        Parameters
        ----------
        X : array_like, shape (n, 6)
            States in ``STATE_COLUMNS`` order [rad, rad/s, rad/s^2]; at deployment the target
            angle, velocity and acceleration.

        Returns
        -------
        ndarray, shape (n, 2)
            Voltages [V].
        """
        check_is_fitted(self)
        X = check_state_matrix(X, "X")
        if not self.anchor and getattr(self, "gate", "none") == "none":
            return self._raw(X)
        out, g = self.predict_parts(X)
        return out * g

    def link_arrays(self, link: int) -> dict:
        """The arrays that define ``link``'s fitted function (fast path, model files).

        ``f(x) = sum_k dual_coef[k] exp(-gamma ||z - support_vectors[k]||^2) + intercept``,
        ``z = (features(x) - mean) / scale``.

        Returns
        -------
        dict
            ``codes`` (F,) int, ``mean``, ``scale`` (F,) [feature units], ``support_vectors``
            (S, F) [standardised], ``dual_coef`` (S,) [V], ``intercept`` float [V],
            ``gamma`` float; the gate's ``gate_centres`` (m, F) [standardised; m = 0 without a
            gate], ``gate_bandwidth`` float, ``gate_levels`` (2,) (lo, hi); ``anchor`` bool;
            ``mechanical`` (7,) or None.
        """
        check_is_fitted(self)
        e = self.estimators_[link]
        return {"codes": np.array(self.feature_codes_[link], dtype=np.int64),
                "mean": np.asarray(self.x_mean_[link], dtype=float),
                "scale": np.asarray(self.x_scale_[link], dtype=float),
                "support_vectors": np.asarray(e.support_vectors_, dtype=float),
                "dual_coef": np.asarray(e.dual_coef_, dtype=float).ravel(),
                "intercept": float(e.intercept_[0]),
                "gamma": float(self.gamma_[link]),
                "gate_centres": np.asarray(self.gate_centres_[link], dtype=float),
                "gate_bandwidth": float(self.gate_bandwidth_[link]),
                "gate_levels": np.asarray(self.gate_levels_[link], dtype=float),
                "anchor": bool(self.anchor),
                "mechanical": (None if getattr(self, "mechanical_coef_", None) is None
                               else np.asarray(self.mechanical_coef_, dtype=float))}

    def fast_predictor(self):
        """A compiled evaluator of this fitted model (:class:`~.fast.FastSVRPredictor`)."""
        from .fast import FastSVRPredictor

        return FastSVRPredictor.from_model(self)
