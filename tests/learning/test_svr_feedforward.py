"""SVRFeedforwardController: the feedforward call shape, fed with the target trajectory."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from viscoarm.errors import ParameterError
from viscoarm.learning.features import state_matrix
from viscoarm.learning.feedforward import SVRFeedforwardController
from viscoarm.learning.svr import SVRFeedforward


def _reach(n=300, dt=0.01):
    """A minimum-jerk joint-space reach as a Trajectory-like object (t, q, qd, qdd)."""
    t = np.arange(n) * dt
    T, t0 = 1.5, 0.5
    s = np.clip((t - t0) / T, 0, 1)
    inside = (t >= t0) & (t <= t0 + T)
    dq = np.array([0.3, -0.4])
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = np.where(inside, (30 * s**2 - 60 * s**3 + 30 * s**4) / T, 0.0)
    acc = np.where(inside, (60 * s - 180 * s**2 + 120 * s**3) / T**2, 0.0)
    q = np.array([0.52, 1.57]) + pos[:, None] * dq
    return SimpleNamespace(t=t, q=q, qd=vel[:, None] * dq, qdd=acc[:, None] * dq, name="reach")


@pytest.mark.parametrize("index", [0, 4, 9])
def test_plan_and_voltage_use_the_target_state(fitted_models, index):
    model = fitted_models[index]
    ff = SVRFeedforwardController(model)
    assert ff.name == "svr"
    traj = _reach()
    plan = ff.plan(traj)
    assert plan.shape == (len(traj.t), 2)
    X = state_matrix(traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(plan, model.predict(X), rtol=0, atol=1e-9)
    for k in range(0, len(traj.t), 37):
        v = ff.voltage(traj.q[k], traj.qd[k], traj.qdd[k])
        assert v.shape == (2,)
        np.testing.assert_allclose(v, plan[k], rtol=0, atol=1e-9)
    # the paper's features ignore the acceleration reference, the extended ones do not
    v0 = ff.voltage(traj.q[100], traj.qd[100], np.zeros(2))
    v1 = ff.voltage(traj.q[100], traj.qd[100], np.array([30.0, -30.0]))
    assert np.array_equal(v0, v1) == (model.features == "paper")


def test_rejects_unfitted_or_foreign_models():
    with pytest.raises(ParameterError, match="unfitted"):
        SVRFeedforwardController(SVRFeedforward())
    with pytest.raises(ParameterError, match="SVRFeedforward"):
        SVRFeedforwardController(object())


def test_plan_rejects_bad_reference(fitted_models):
    ff = SVRFeedforwardController(fitted_models[0])
    traj = _reach(20)
    with pytest.raises(ParameterError, match="qd"):
        ff.plan(SimpleNamespace(q=traj.q, qd=traj.qd[:, :1], qdd=traj.qdd))
    q = traj.q.copy()
    q[3, 0] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        ff.plan(SimpleNamespace(q=q, qd=traj.qd, qdd=traj.qdd))


def test_plugs_into_the_closed_loop_and_beats_no_feedforward():
    """Integration with the control system: PD data on the default reach -> SVR (paper
    features, C = 0.1 as the paper chose) -> closed loop; both links track better than with no
    feedforward (the paper's Table 4 claim, on the training trajectory)."""
    from viscoarm.control.system import make_controller
    from viscoarm.equipment.simulated import SimulatedArm
    from viscoarm.loop.reference import run_closed_loop
    from viscoarm.loop.metrics import rmse
    from viscoarm.studies.training import collect_training_data
    from viscoarm.trajectories import default_trajectory
    from viscoarm.learning.svr import from_dataset
    from viscoarm.params import load_params

    p = load_params("paper")
    traj = default_trajectory(p)
    model = SVRFeedforward(features="paper", C=0.1).fit(*from_dataset(collect_training_data(p, traj, seed=0)))
    ff = SVRFeedforwardController(model)

    def run(feedforward):
        ctrl = make_controller(p, traj, feedforward=feedforward, k=None)
        r = run_closed_loop(SimulatedArm(p, seed=100), ctrl, traj, params=p, seed=100)
        return r, rmse(traj.q, r.q)

    run_svr, e_svr = run(ff)
    _, e_none = run("none")
    assert np.all(e_svr < e_none)
    np.testing.assert_allclose(run_svr.parts["feedforward"], ff.plan(traj), atol=1e-12)
    assert run_svr.meta["controller"]["feedforward"]["name"] == "svr"


def test_plan_is_kept_per_reference_and_returned_as_a_copy():
    """The plan of a reference is computed once per content of its states; every call gets its
    own array, equal to the predictor's evaluation; another reference gets its own plan."""
    from types import SimpleNamespace

    from viscoarm.learning.feedforward import SVRFeedforwardController
    from viscoarm.learning.svr import SVRFeedforward, from_dataset
    from viscoarm.learning.synthetic import synthetic_dataset
    X, y = from_dataset(synthetic_dataset(120, seed=3))
    ff = SVRFeedforwardController(SVRFeedforward(C=0.1).fit(X, y))
    rng = np.random.default_rng(0)
    traj = SimpleNamespace(q=rng.normal(size=(50, 2)), qd=rng.normal(size=(50, 2)),
                           qdd=rng.normal(size=(50, 2)))
    calls = []
    real = ff.fast.predict_parts
    ff.fast.predict_parts = lambda Xs: calls.append(1) or real(Xs)
    a = ff.plan(traj)
    a[:] = 0.0                                   # the caller's copy, not the kept plan
    b = ff.plan(traj)
    assert len(calls) == 1
    out, gate = real(np.column_stack([traj.q, traj.qd, traj.qdd]))
    np.testing.assert_array_equal(b, out * gate)
    other = SimpleNamespace(q=traj.q + 0.1, qd=traj.qd, qdd=traj.qdd)
    assert not np.array_equal(ff.plan(other), b) and len(calls) == 2
