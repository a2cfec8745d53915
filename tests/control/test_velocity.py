"""Velocity estimator: backward difference through an RC filter."""
import math

import numpy as np
import pytest

from viscoarm.control.velocity import VelocityEstimator, rc_coefficient
from viscoarm.errors import ParameterError


def test_coefficient():
    tau = 1 / (2 * math.pi * 10.0)
    assert rc_coefficient(10.0, 0.01) == pytest.approx(0.01 / (tau + 0.01))
    assert rc_coefficient(10.0, 0.01) == pytest.approx(0.38586, abs=1e-5)
    assert rc_coefficient(math.inf, 0.01) == 1.0
    with pytest.raises(ParameterError, match="fc"):
        rc_coefficient(0.0, 0.01)


def test_ramp_response_closed_form():
    """Ramp q = q0 + w t from rest: y_k = w (1 - (1 - a)^k) (RC step response of the difference)."""
    est = VelocityEstimator(0.01, 10.0)
    q0, w = np.array([0.5, 1.0]), np.array([0.3, -2.0])
    est.reset(q0)
    a = est.a
    for k in range(1, 60):
        y = est.update(q0 + w * k * 0.01)
        np.testing.assert_allclose(y, w * (1 - (1 - a) ** k), rtol=1e-12)


def test_unfiltered_is_backward_difference():
    est = VelocityEstimator(0.01, math.inf)
    est.reset([0.0, 0.0])
    np.testing.assert_allclose(est.update([0.01, -0.02]), [1.0, -2.0])


def test_apply_equals_update_and_noise_gain():
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(0, 1e-3, (100_000, 2)), 0)   # random walk: white differences
    est = VelocityEstimator(0.01, 10.0)
    est.reset(q[0])
    steps = np.array([est.update(x) for x in q[:200]])
    full = est.apply(q)
    np.testing.assert_allclose(full[:200], steps, rtol=1e-12, atol=1e-15)
    # white input of variance s^2 -> RC output variance a / (2 - a) s^2
    a = est.a
    s2 = (1e-3 / 0.01) ** 2
    assert full[1000:].var(0) == pytest.approx(np.full(2, a / (2 - a) * s2), rel=0.03)
