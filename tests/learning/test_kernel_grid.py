"""One kernel matrix reused across a (C, epsilon) grid gives the RBF SVR's predictions."""
import numpy as np
import pytest

from viscoarm.learning.kernel_grid import link_grid_predict, rbf_gram
from viscoarm.learning.svr import SVRFeedforward, from_dataset
from viscoarm.learning.synthetic import synthetic_dataset


def test_rbf_gram_is_the_kernel_formula():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(7, 3)), rng.normal(size=(5, 3))
    want = np.array([[np.exp(-0.7 * np.sum((a - b) ** 2)) for b in B] for a in A])
    np.testing.assert_allclose(rbf_gram(A, B, 0.7), want, rtol=1e-14, atol=0)


@pytest.mark.parametrize("features, gamma", [("paper", "paper"), ("paper", "scale"),
                                             ("extended", "paper"), ("extended", 0.4)])
def test_grid_predictions_equal_svr_predict(features, gamma):
    """Every grid point against SVRFeedforward fitted at that point (sklearn SVR.predict),
    on held-out rows, over C from 0.01 to 100 (the large C runs libsvm's longest)."""
    ds = synthetic_dataset(300, seed=5)
    X, y = from_dataset(ds)
    train, test = np.arange(300) % 5 != 2, np.arange(300) % 5 == 2
    grid = [(0.01, 0.01), (0.1, 0.0), (1.0, 0.05), (100.0, 0.005)]
    template = SVRFeedforward(features=features, gamma=gamma)
    for link in (0, 1):
        got = link_grid_predict(template, X[train], y[train], X[test], link, grid)
        assert got.shape == (len(grid), test.sum())
        for row, (C, eps) in zip(got, grid):
            m = SVRFeedforward(features=features, gamma=gamma, C=C, epsilon=eps)
            want = m.fit(X[train], y[train]).predict(X[test])[:, link]
            np.testing.assert_allclose(row, want, rtol=0, atol=1e-9)
            assert np.ptp(want) > 0.1           # a real function, not a constant


def test_link_design_is_what_fit_uses():
    ds = synthetic_dataset(120, seed=1)
    X, y = from_dataset(ds)
    m = SVRFeedforward(features="extended", gamma="scale", C=1.0).fit(X, y)
    for link in (0, 1):
        Z, mean, scale, g = m.link_design(X, y, link)
        np.testing.assert_array_equal(Z, m.link_features(X, link))
        np.testing.assert_array_equal(mean, m.x_mean_[link])
        np.testing.assert_array_equal(scale, m.x_scale_[link])
        assert g == m.gamma_[link]
