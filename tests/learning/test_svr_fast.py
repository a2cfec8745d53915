"""Fast path: numba evaluator == numpy reference == scikit-learn SVR.predict (1e-9 V)."""
from __future__ import annotations

import numpy as np
import pytest
from sklearn.svm import SVR

from viscoarm.errors import ParameterError
from viscoarm.learning.fast import (FastSVRPredictor, exp_neg_inplace, rbf_reference,
                                    reference_predict)

TOL = 1e-9   # V


def test_fast_equals_sklearn_predict(fitted_models, random_states):
    assert len(fitted_models) >= 10
    for m in fitted_models:
        f = m.fast_predictor()
        ref = m.predict(random_states)
        np.testing.assert_allclose(f.predict(random_states), ref, rtol=0, atol=TOL)
        for x, r in zip(random_states[::15], ref[::15]):
            np.testing.assert_allclose(f(x), r, rtol=0, atol=TOL)
            np.testing.assert_allclose(f.voltage(x[0:2], x[2:4], x[4:6]), r, rtol=0, atol=TOL)
        np.testing.assert_array_equal(f.n_support, m.n_support_)


def test_reference_equals_sklearn_predict(fitted_models, random_states):
    for m in fitted_models:
        np.testing.assert_allclose(reference_predict(m, random_states), m.predict(random_states),
                                   rtol=0, atol=TOL)


def test_rbf_reference_equals_plain_svr():
    """The transparent formula of scikit-learn's own test, on a plain SVR."""
    rng = np.random.default_rng(4)
    X = rng.normal(size=(80, 3))
    y = np.sin(X[:, 0]) + X[:, 1] * X[:, 2]
    for gamma in (0.1, 1.0, 5.0):
        svr = SVR(C=3.0, epsilon=0.05, gamma=gamma).fit(X, y)
        Z = rng.normal(size=(50, 3))
        np.testing.assert_allclose(
            rbf_reference(Z, svr.support_vectors_, svr.dual_coef_, svr.intercept_, gamma),
            svr.predict(Z), rtol=0, atol=1e-12)


def test_exp_kernel_matches_numpy():
    x = np.concatenate([[0.0, 1e-300, 1e-12, 0.5 * np.log(2), np.log(2), 1.0],
                        np.linspace(0, 745, 200001), np.random.default_rng(0).uniform(0, 40, 10000)])
    e = x.copy()
    exp_neg_inplace(e)
    ref = np.exp(-x)
    inside = x <= 700.0
    np.testing.assert_allclose(e[inside], ref[inside], rtol=4.5e-16, atol=0)
    assert e[0] == 1.0
    # beyond the clamp the value is exp(-700) (~1e-304): negligible against any dual coefficient
    np.testing.assert_allclose(e[~inside], np.exp(-700.0), rtol=1e-15, atol=0)
    assert (~inside).sum() > 1000


def test_nan_state_gives_nan_not_a_number_that_looks_valid(fitted_models):
    paper = next(m for m in fitted_models if m.features == "paper" and m.standardize)
    f = paper.fast_predictor()
    x = paper.X_probe_[0].copy()
    x[1] = np.nan                               # theta2: only link 2 uses it (paper features)
    v = f(x)
    assert np.isfinite(v[0]) and np.isnan(v[1])
    x[0] = np.inf
    assert np.all(np.isnan(f(x)))


def test_predictor_packing_and_shape_errors(fitted_models):
    m = fitted_models[0]
    f = m.fast_predictor()
    assert isinstance(f, FastSVRPredictor)
    assert not f.svT.flags.writeable and f.svT.shape == (8, int(m.n_support_.sum()))
    with pytest.raises(ParameterError, match=r"shape \(6,\)"):
        f(np.zeros(4))
    with pytest.raises(ParameterError, match=r"\(n, 6\)"):
        f.predict(np.zeros((3, 5)))
    with pytest.raises(ParameterError, match="q, qd, qdd"):
        f.voltage(np.zeros(2), np.zeros(3), np.zeros(2))
    bad = m.link_arrays(0) | {"codes": np.array([0, 9])}
    with pytest.raises(ParameterError, match="link 1 arrays"):
        FastSVRPredictor.from_links([bad, m.link_arrays(1)])
