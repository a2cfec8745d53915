"""The share of a plant-input disturbance each operator loop leaves to the feedforward.

Independent truth: the nominal loop run tick by tick. With ``w = u - d`` reaching the nominal
plant, adding ``feedforward_share(d)`` to the command must give exactly the output of the loop
without ``d``; without it the output differs (so the check can fail).
"""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.control.operators import LTIOperator, OperatorCompensator
from viscoarm.control.system import make_controller
from viscoarm.learning.planned import PlannedFeedforward
from viscoarm.params import load_params
from viscoarm.trajectories import default_trajectory

P = load_params("paper")


def _loop(op, r, d):
    """Output y (n, 2) [rad] of ``op`` around the nominal plant, input disturbance ``d``."""
    n_hat = op.ops.N_hat
    plant = LTIOperator(n_hat.b, n_hat.a, "plant")
    op.reset(np.zeros(2))
    y = np.zeros_like(r)
    yk = np.zeros(2)
    for k in range(len(r)):
        y[k] = yk
        u = op.step(r[k], yk)
        yk = plant.step(u - d[k])        # strictly causal: the next tick's output
    return y


@pytest.mark.parametrize("structure", ["coprime", "observer", "both"])
@pytest.mark.parametrize("k", [0.1, 0.3, 0.6])
def test_adding_the_share_cancels_the_disturbance_exactly(structure, k):
    rng = np.random.default_rng(3)
    n = 400
    t = np.arange(n) * P.sample_time
    r0 = 1e-3 * np.column_stack([np.sin(2 * t), np.cos(3 * t) - 1])
    d = np.cumsum(rng.normal(0, 1e-4, (n, 2)), axis=0) + 2e-3 * np.sign(np.sin(5 * t))[:, None]
    op = OperatorCompensator(P, k, structure=structure)
    y0 = _loop(op, r0, np.zeros_like(d))
    y_comp = _loop(op, r0 + op.feedforward_share(d), d)
    y_raw = _loop(op, r0, d)
    np.testing.assert_allclose(y_comp, y0, atol=1e-12 * max(1.0, np.abs(y0).max()), rtol=1e-9)
    assert np.abs(y_raw - y0).max() > 1e3 * np.abs(y_comp - y0).max() + 1e-9


def test_static_share_and_the_words():
    assert OperatorCompensator(P, 0.3).static_feedforward_share() == pytest.approx(0.7)
    assert OperatorCompensator(P, 0.3, structure="observer").static_feedforward_share() is None
    d = np.ones((50, 2))
    hp = OperatorCompensator(P, 0.3, structure="observer").feedforward_share(d)
    assert abs(hp[-1]).max() < 1e-3                 # a constant disturbance: the observer's
    both = OperatorCompensator(P, 0.3, structure="both").feedforward_share(d)
    np.testing.assert_allclose(both, 0.7 * hp)
    for st in ("coprime", "observer", "both"):
        assert OperatorCompensator(P, 0.3, structure=st).feedforward_share_text()


def test_make_controller_places_a_residual_in_its_loop():
    traj = default_trajectory(P)
    n = len(traj.t)
    base = np.zeros((n, 2))
    corr = np.ones((n, 2)) * 0.1
    ff = PlannedFeedforward(base, corr)
    ctl = make_controller(P, traj, feedforward=ff, k=0.4)
    np.testing.assert_allclose(ctl.feedforward.plan(traj), 0.6 * corr)
    ctl = make_controller(P, traj, feedforward=ff, k=None)
    np.testing.assert_allclose(ctl.feedforward.plan(traj), corr)
    plain = PlannedFeedforward(corr)               # a voltage learner: nothing passes the loop
    ctl = make_controller(P, traj, feedforward=plain, k=0.4, structure="both")
    np.testing.assert_allclose(ctl.feedforward.plan(traj), corr)
    swapped = make_controller(P, traj, k=0.4).with_feedforward(ff)
    np.testing.assert_allclose(swapped.feedforward.plan(traj), 0.6 * corr)
