"""Fitting the SVR feedforward on a dataset (paper section 4.2), as the studies and the CLI do."""
from __future__ import annotations

from .feedforward import SVRFeedforwardController
from .svr import SVRFeedforward, from_dataset

#: SVR epsilon [V]. Assumed (REFERENCE.md section 7): the paper tunes only C.
DEFAULT_EPSILON = 0.01
#: The out-of-distribution gate of ``viscoarm train`` and the generalisation study
#: (:mod:`viscoarm.learning.gate`; its levels are assumed there). The paper's own learner of
#: Tables 3 and 4 has none (``gate="none"``), as published.
DEFAULT_GATE = "density"


def train_feedforward(ds, *, C=0.1, features: str = "paper", epsilon=DEFAULT_EPSILON,
                      gamma="paper", residual_params=None, gate: str = "none", **hyper):
    """Fit :class:`SVRFeedforward` on dataset ``ds`` and wrap it as a feedforward member.

    With ``residual_params`` (a Params) the SVR learns the residual over the mechanical model
    (:mod:`viscoarm.learning.residual`, beyond the paper, anchored at rest) instead of the whole
    voltage. ``gate`` and ``hyper`` are further :class:`SVRFeedforward` hyperparameters.
    """
    if residual_params is not None:
        from .residual import fit_residual
        return fit_residual(ds, residual_params, features=features, C=C, epsilon=epsilon,
                            gamma=gamma, gate=gate, **hyper)
    X, y = from_dataset(ds)
    model = SVRFeedforward(features=features, C=C, epsilon=epsilon, gamma=gamma, gate=gate,
                           **hyper).fit(X, y)
    return SVRFeedforwardController(model)
