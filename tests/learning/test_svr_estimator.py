"""SVRFeedforward: scikit-learn estimator contract, kernel-width rules, feature sets, errors."""
from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils import estimator_checks as ec

from viscoarm.errors import ParameterError, ViscoarmError
from viscoarm.learning.features import build_features
from viscoarm.learning.svr import SVRFeedforward, from_dataset
from viscoarm.learning.synthetic import synthetic_dataset, synthetic_voltage


@pytest.mark.parametrize("check", [
    ec.check_no_attributes_set_in_init, ec.check_parameters_default_constructible,
    ec.check_get_params_invariance, ec.check_set_params, ec.check_estimator_cloneable,
    ec.check_estimator_repr, ec.check_estimators_unfitted, ec.check_mixin_order,
    ec.check_do_not_raise_errors_in_init_or_set_params, ec.check_valid_tag_types,
])
def test_sklearn_contract_checks(check):
    check("SVRFeedforward", SVRFeedforward())


def test_fit_predict_contract(small_ds):
    X, y = from_dataset(small_ds)
    m = SVRFeedforward(C=1.0)
    with pytest.raises(NotFittedError, match="not fitted"):
        m.predict(X)
    assert m.fit(X, y) is m
    yp = m.predict(X)
    assert yp.shape == (len(X), 2)
    assert len(m.estimators_) == 2 and all(isinstance(e, SVR) for e in m.estimators_)
    assert all(e.kernel == "rbf" for e in m.estimators_)
    assert m.n_features_in_ == 6 and m.n_support_.shape == (2,)
    assert isinstance(m.score(X, y), float)
    c = clone(m)
    assert c.get_params() == m.get_params() and not hasattr(c, "estimators_")
    # deterministic
    np.testing.assert_array_equal(SVRFeedforward(C=1.0).fit(X, y).predict(X), yp)


def test_per_link_hyperparameters(small_ds):
    X, y = from_dataset(small_ds)
    m = SVRFeedforward(C=(0.01, 100.0), epsilon=(0.0, 0.2), gamma=(0.5, 3.0)).fit(X, y)
    assert [e.C for e in m.estimators_] == [0.01, 100.0]
    assert [e.epsilon for e in m.estimators_] == [0.0, 0.2]
    assert [e.gamma for e in m.estimators_] == [0.5, 3.0]
    np.testing.assert_array_equal(m.gamma_, [0.5, 3.0])


@pytest.mark.parametrize("params, match", [
    (dict(C=0.0), "C"), (dict(C=-1.0), "C"), (dict(C=(0.1, -2.0)), "C"), (dict(C=(1, 2, 3)), "C"),
    (dict(C=float("nan")), "C"), (dict(epsilon=-0.1), "epsilon"), (dict(gamma="auto"), "gamma"),
    (dict(gamma=0.0), "gamma"), (dict(gamma=(1.0, -1.0)), "gamma"), (dict(features="all"), "features"),
    (dict(standardize="yes"), "standardize"),
])
def test_bad_hyperparameters_raise_parameter_error(small_ds, params, match):
    X, y = from_dataset(small_ds)
    with pytest.raises(ParameterError, match=match) as exc:
        SVRFeedforward(**params).fit(X, y)
    assert isinstance(exc.value, ViscoarmError) and exc.value.exit_code == 2
    assert "\n" not in str(exc.value)


def test_bad_data_raise_parameter_error(small_ds):
    X, y = from_dataset(small_ds)
    m = SVRFeedforward()
    with pytest.raises(ParameterError, match=r"X: expected an array of shape \(n, 6\)"):
        m.fit(X[:, :4], y)
    with pytest.raises(ParameterError, match=r"y: expected an array of shape"):
        m.fit(X, y[:, 0])
    Xn = X.copy()
    Xn[7, 3] = np.nan
    with pytest.raises(ParameterError, match=r"X\[7, 3\] \(omega2\)"):
        m.fit(Xn, y)
    with pytest.raises(ParameterError, match="non-zero variance"):
        m.fit(X, np.column_stack([y[:, 0], np.ones(len(y))]))
    m.fit(X, y)
    with pytest.raises(ParameterError, match="shape"):
        m.predict(X[0])


def test_paper_gamma_is_eq45(small_ds):
    X, y = from_dataset(small_ds)
    m = SVRFeedforward(gamma="paper").fit(X, y)
    for k in range(2):
        sigma2 = np.sum((y[:, k] - y[:, k].mean()) ** 2) / len(y)       # eq. 45, 1/N
        assert m.gamma_[k] == pytest.approx(1 / (2 * sigma2), rel=1e-12)
        assert m.estimators_[k]._gamma == pytest.approx(m.gamma_[k], rel=1e-15)
        assert m.y_var_[k] == pytest.approx(sigma2, rel=1e-12)


@pytest.mark.parametrize("features", ["paper", "extended"])
def test_scale_gamma_and_link_models_equal_a_plain_sklearn_pipeline(small_ds, features):
    """Each link = StandardScaler + SVR(gamma='scale') on that link's features, built by hand."""
    X, y = from_dataset(small_ds)
    m = SVRFeedforward(features=features, gamma="scale", C=2.0, epsilon=0.02).fit(X, y)
    cols = {"paper": [[0, 2], [1, 3]],
            "extended": [None, None]}[features]
    for k in range(2):
        if features == "paper":
            F = X[:, cols[k]]
        else:
            F = np.column_stack([np.cos(X[:, 1]), np.sin(X[:, 1]), X[:, 2:6]])
        pipe = make_pipeline(StandardScaler(), SVR(C=2.0, epsilon=0.02, gamma="scale")).fit(F, y[:, k])
        assert m.gamma_[k] == pytest.approx(pipe[-1]._gamma, rel=1e-12)
        np.testing.assert_allclose(m.predict(X)[:, k], pipe.predict(F), rtol=0, atol=1e-12)


def test_feature_sets_use_the_documented_inputs(small_ds):
    X, y = from_dataset(small_ds)
    rng = np.random.default_rng(0)
    Xq = X[:40].copy()
    paper = SVRFeedforward(features="paper", C=1.0).fit(X, y)
    ext = SVRFeedforward(features="extended", C=1.0).fit(X, y)
    assert paper.feature_names_ == (["theta1", "omega1"], ["theta2", "omega2"])
    assert ext.feature_names_[0] == ["cos_theta2", "sin_theta2", "omega1", "omega2", "alpha1", "alpha2"]
    # paper: link 1 ignores link 2's state and all accelerations, and vice versa
    Xo = Xq.copy()
    Xo[:, [1, 3, 4, 5]] += rng.normal(size=(40, 4))
    np.testing.assert_array_equal(paper.predict(Xo)[:, 0], paper.predict(Xq)[:, 0])
    Xo = Xq.copy()
    Xo[:, [0, 2, 4, 5]] += rng.normal(size=(40, 4))
    np.testing.assert_array_equal(paper.predict(Xo)[:, 1], paper.predict(Xq)[:, 1])
    # extended: no theta1 dependence (horizontal arm), theta2 only modulo 2 pi, uses accelerations
    Xo = Xq.copy()
    Xo[:, 0] += rng.normal(size=40)
    np.testing.assert_array_equal(ext.predict(Xo), ext.predict(Xq))
    Xo = Xq.copy()
    Xo[:, 1] += 2 * np.pi
    np.testing.assert_allclose(ext.predict(Xo), ext.predict(Xq), atol=1e-9)
    Xo = Xq.copy()
    Xo[:, 4] += 5.0
    assert np.max(np.abs(ext.predict(Xo) - ext.predict(Xq))) > 1e-3


def test_regularisation_and_interpolation_on_synthetic_plant():
    """Large C fits the training data closer than very small C (paper section 5.2: a small C
    is a soft margin). On held-out ticks of the same motion both feature sets beat the mean
    predictor by far; the extended set, which holds the synthetic plant's inputs (qdd enters
    its voltage), interpolates link 1 better than the paper's (theta_i, omega_i)."""
    full = synthetic_dataset(600, seed=21, noise=0.01)
    X, y = from_dataset(full)
    y_true = synthetic_voltage(full.q, full.qd, full.qdd)
    train, held = np.arange(0, 600, 2), np.arange(1, 600, 2)

    def rmse(m, idx, ys):
        return np.sqrt(np.mean((m.predict(X[idx]) - ys[idx]) ** 2, axis=0))

    small = SVRFeedforward(features="extended", C=0.01).fit(X[train], y[train])
    large = SVRFeedforward(features="extended", C=100.0).fit(X[train], y[train])
    assert np.all(rmse(large, train, y) < 0.5 * rmse(small, train, y))
    std = np.std(y_true[held], axis=0)
    paper = rmse(SVRFeedforward(features="paper", C=10.0).fit(X[train], y[train]), held, y_true)
    ext = rmse(SVRFeedforward(features="extended", C=10.0).fit(X[train], y[train]), held, y_true)
    assert np.all(paper < 0.3 * std) and np.all(ext < 0.1 * std)
    assert ext[0] < 0.5 * paper[0]


def test_standardize_false_uses_raw_features(small_ds):
    X, y = from_dataset(small_ds)
    m = SVRFeedforward(standardize=False, features="paper").fit(X, y)
    np.testing.assert_array_equal(m.x_mean_[0], [0.0, 0.0])
    np.testing.assert_array_equal(m.x_scale_[1], [1.0, 1.0])
    np.testing.assert_array_equal(m.link_features(X, 1), build_features(X, (1, 3)))
