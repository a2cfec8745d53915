"""Fitting the SVR feedforward on a dataset (paper section 4.2), as the studies and the CLI do."""
from __future__ import annotations

from .feedforward import SVRFeedforwardController
from .svr import SVRFeedforward, from_dataset

#: SVR epsilon [V]. Assumed (REFERENCE.md section 7): the paper tunes only C.
DEFAULT_EPSILON = 0.01


def train_feedforward(ds, *, C=0.1, features: str = "paper", epsilon=DEFAULT_EPSILON,
                      gamma="paper", residual_params=None):
    """Fit :class:`SVRFeedforward` on dataset ``ds`` and wrap it as a feedforward member.

    With ``residual_params`` (a Params) the SVR learns the residual over the mechanical model
    (:mod:`viscoarm.learning.residual`, beyond the paper) instead of the whole voltage.
    """
    if residual_params is not None:
        from .residual import fit_residual
        return fit_residual(ds, residual_params, features=features, C=C, epsilon=epsilon,
                            gamma=gamma)
    X, y = from_dataset(ds)
    model = SVRFeedforward(features=features, C=C, epsilon=epsilon, gamma=gamma).fit(X, y)
    return SVRFeedforwardController(model)
