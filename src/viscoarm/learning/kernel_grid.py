"""One link's SVR over a grid of (C, epsilon) on one kernel matrix (for cross-validation).

The RBF kernel matrix of a training set, ``K_ij = exp(-gamma ||z_i - z_j||^2)``, depends on
the link's standardised features and on gamma, not on C or epsilon. libsvm given that matrix
(``SVR(kernel="precomputed")``) runs the same solver on the same numbers as
``SVR(kernel="rbf")`` up to the rounding of the kernel values, so it reaches the same support
set and the same function (the tests compare the predictions with
:meth:`~viscoarm.learning.svr.SVRFeedforward.predict` at 1e-9 V). A grid of C x epsilon on one
training set then costs one kernel and one solver run per grid point, and the held-out rows'
predictions need one cross-kernel.

Only predictions come out (the studies' cross-validation needs no fitted model);
:class:`~viscoarm.learning.svr.SVRFeedforward` stays the learner of every deployed model.
"""
from __future__ import annotations

import numpy as np
from sklearn.svm import SVR

from .features import build_features, feature_codes
from .svr import SVRFeedforward, check_state_matrix, standardise


def rbf_gram(A: np.ndarray, B: np.ndarray, gamma: float) -> np.ndarray:
    """``exp(-gamma ||a_i - b_j||^2)`` for the rows of ``A`` (n, F) and ``B`` (m, F) -> (n, m).

    Differences are squared directly (no ``|a|^2 + |b|^2 - 2 a.b`` cancellation)."""
    d = A[:, None, :] - B[None, :, :]
    return np.exp(-gamma * np.einsum("ijk,ijk->ij", d, d))


def link_grid_predict(template: SVRFeedforward, X_train, y_train, X_test, link: int,
                      grid) -> np.ndarray:
    """Predictions of ``link``'s SVR on ``X_test`` for every ``(C, epsilon)`` of ``grid``.

    Parameters
    ----------
    template : SVRFeedforward
        Gives the features, kernel-width rule, standardisation and solver settings (``tol``,
        ``max_iter``, ``cache_size``); its ``C`` and ``epsilon`` are not used.
    X_train : array_like, shape (n, 6)
        Training states (``STATE_COLUMNS``) [rad, rad/s, rad/s^2].
    y_train : array_like, shape (n, 2)
        Training voltages [V].
    X_test : array_like, shape (m, 6)
        States to predict at.
    link : {0, 1}
    grid : sequence of (float, float)
        ``(C, epsilon [V])`` pairs, C > 0, epsilon >= 0.

    Returns
    -------
    ndarray, shape (len(grid), m)
        Voltages [V]: row ``i`` is what ``template`` with ``C, epsilon = grid[i]`` fitted on
        the training set predicts for ``link``.
    """
    Z, mean, scale, gamma = template.link_design(X_train, y_train, link)
    all_codes = feature_codes(template.features)
    mech = template._mechanical_coef(all_codes)
    Zt = standardise(build_features(check_state_matrix(X_test, "X_test"), all_codes[link], mech),
                     mean, scale)
    K = rbf_gram(Z, Z, gamma)
    Kt = rbf_gram(Zt, Z, gamma)
    y = np.asarray(y_train, float)[:, link]
    out = np.empty((len(grid), Zt.shape[0]))
    for i, (C, eps) in enumerate(grid):
        svr = SVR(kernel="precomputed", C=float(C), epsilon=float(eps), tol=template.tol,
                  max_iter=template.max_iter, cache_size=template.cache_size)
        out[i] = svr.fit(K, y).predict(Kt)
    return out
