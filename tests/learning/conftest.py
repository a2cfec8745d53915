"""Shared fixtures of the learning tests: small synthetic datasets and fitted learners."""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.learning.svr import SVRFeedforward, from_dataset
from viscoarm.learning.synthetic import synthetic_dataset


@pytest.fixture(scope="session")
def small_ds():
    """150 ticks of synthetic PD-like data (dead-zone nonlinearity + 0.02 V noise)."""
    return synthetic_dataset(150, seed=3)


@pytest.fixture(scope="session")
def fitted_models(small_ds):
    """Fitted learners: both feature sets x both gamma rules, per-link C, a fixed gamma."""
    X, y = from_dataset(small_ds)
    specs = [dict(features=f, gamma=g, C=c)
             for f in ("paper", "extended") for g in ("paper", "scale") for c in (0.1, 10.0)]
    specs += [dict(features="extended", gamma=(0.3, 2.0), C=(0.05, 7.0), epsilon=(0.0, 0.05)),
              dict(features="paper", gamma="paper", standardize=False, C=1.0)]
    return [SVRFeedforward(**s).fit(X, y) for s in specs]


@pytest.fixture(scope="session")
def random_states(small_ds):
    """Random state rows: near the training data and far outside it, shape (300, 6)."""
    rng = np.random.default_rng(11)
    X = small_ds.X
    near = X[rng.integers(0, len(X), 200)] + rng.normal(0, 0.2, (200, 6)) * X.std(axis=0)
    far = rng.uniform(-5, 5, (100, 6)) * (1 + X.std(axis=0))
    return np.vstack([near, far])
