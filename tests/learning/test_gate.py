"""The out-of-distribution gate, the anchor and the mechanical features, slow and fast paths."""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.control.feedforward import MechanicalFeedforward
from viscoarm.errors import ParameterError
from viscoarm.learning import gate as G
from viscoarm.learning.fast import density_rows, reference_parts
from viscoarm.learning.features import (mechanical_coefficients, mechanical_voltage,
                                        state_matrix)
from viscoarm.learning.svr import SVRFeedforward, from_dataset
from viscoarm.params import load_params
from viscoarm.trajectories import default_trajectory

P = load_params("paper")
MECH = tuple(mechanical_coefficients(P).tolist())


@pytest.fixture(scope="module")
def gated_models(small_ds):
    """Gated learners of every feature set, anchored and not."""
    X, y = from_dataset(small_ds)
    specs = [dict(features="paper", gate="density"),
             dict(features="extended", gate="density", anchor=True),
             dict(features="mechanical", mechanical=MECH, gate="density", anchor=True),
             dict(features="mechanical", mechanical=MECH, gate="density", gate_bandwidth=0.5,
                  gate_quantile=0.2, gate_ratio=5.0, gate_scope="point")]
    return [SVRFeedforward(**s).fit(X, y) for s in specs]


def test_density_is_the_kernel_sum_and_the_compiled_twin_equals_it():
    rng = np.random.default_rng(1)
    C = rng.normal(size=(40, 3))
    Z = rng.normal(size=(25, 3)) * 2
    h = 0.7
    brute = np.array([sum(np.exp(-np.sum((z - c) ** 2) / (2 * h * h)) for c in C) for z in Z])
    np.testing.assert_allclose(G.density(Z, C, h), brute, rtol=1e-12)
    np.testing.assert_allclose(density_rows(Z, C, h), brute, rtol=1e-12)


def test_smoothstep_and_gate_levels():
    s = np.linspace(-1, 2, 301)
    g = G.smoothstep(s)
    assert g[0] == 0 and g[-1] == 1 and np.all(np.diff(g) >= 0)
    assert G.smoothstep(0.5) == pytest.approx(0.5)
    C = np.zeros((10, 2))
    lo, hi = G.gate_levels(C, 0.3, 0.01, 20.0)
    assert hi == pytest.approx(10.0) and lo == pytest.approx(0.5)
    # on the data: 1; at a density between the levels: in (0, 1); far away: exactly 0
    far = np.array([[100.0, 0.0]])
    assert G.gate_values(C[:1], C, 0.3, lo, hi)[0] == 1.0
    assert G.gate_values(far, C, 0.3, lo, hi)[0] == 0.0
    mid = np.array([[0.3 * np.sqrt(2 * np.log(10 / np.sqrt(lo * hi))), 0.0]])   # rho^2 = lo hi
    assert G.gate_values(mid, C, 0.3, lo, hi)[0] == pytest.approx(0.5, abs=1e-9)


def test_gate_falls_monotonically_away_from_the_data(gated_models, small_ds):
    m = gated_models[0]                      # paper features: link j sees (theta_j, omega_j)
    X = small_ds.X
    start = X[np.argmax(X[:, 2] + X[:, 3])]  # the edge of the data, then outwards
    dirs = np.zeros(6)
    dirs[2:4] = 1.0
    path = start + np.linspace(0, 20, 200)[:, None] * dirs * X.std(axis=0)
    g = m.gate_values(path)
    assert np.all((g >= 0) & (g <= 1))
    assert np.all(g[0] > 0.99) and np.all(g[-1] == 0.0)
    assert np.all(np.diff(g, axis=0) <= 1e-12)


def test_gated_prediction_is_zero_far_from_the_data_and_the_svr_near_it(gated_models, small_ds):
    X = small_ds.X
    for m in gated_models:
        out, g = m.predict_parts(X)
        # by the definition of rho_hi, all but the sparsest quantile of the data is trusted
        assert np.all(np.mean(g == 1.0, axis=0) >= 1 - m.gate_quantile - 1.0 / len(X))
        np.testing.assert_array_equal(m.predict(X), out * g)
        far = X[:5] + 50 * X.std(axis=0)
        assert np.all(m.predict(far) == 0.0)


def test_anchor_gives_no_correction_at_rest(gated_models, small_ds):
    rng = np.random.default_rng(4)
    rest = np.zeros((30, 6))
    rest[:, :2] = rng.uniform(-1.5, 1.5, (30, 2))
    for m in gated_models[1:3]:
        assert np.all(m.predict_parts(rest)[0] == 0.0)
        assert np.all(m.fast_predictor().predict_parts(rest)[0] == 0.0)
    plain = SVRFeedforward(features="extended").fit(*from_dataset(small_ds))
    assert np.max(np.abs(plain.predict(rest))) > 1e-3       # without it the SVR replays one


def test_fast_path_gates_equal_to_the_numpy_reference(gated_models, random_states):
    for m in gated_models:
        f = m.fast_predictor()
        out, g = f.predict_parts(random_states)
        ref_out, ref_g = reference_parts(m, random_states)
        np.testing.assert_allclose(out, ref_out, atol=1e-9, rtol=0)
        np.testing.assert_allclose(g, ref_g, atol=1e-12, rtol=0)
        np.testing.assert_allclose(f.predict(random_states), m.predict(random_states),
                                   atol=1e-9, rtol=0)
        assert 0 < np.mean(g == 0) < 1          # the far states are gated off, not all of them
        row = random_states[7]
        np.testing.assert_allclose(f.voltage(row[:2], row[2:4], row[4:]),
                                   m.predict(row[None])[0], atol=1e-9)


def test_repeated_rows_are_evaluated_once_with_the_same_result(gated_models, random_states):
    f = gated_models[1].fast_predictor()
    X = np.repeat(random_states[:20], 10, axis=0)
    out, g = f.predict_parts(X)
    one, g1 = f.predict_parts(random_states[:20])
    np.testing.assert_array_equal(out, np.repeat(one, 10, axis=0))
    np.testing.assert_array_equal(g, np.repeat(g1, 10, axis=0))


def test_mechanical_features_are_the_mechanical_feedforward():
    traj = default_trajectory(P)
    X = state_matrix(traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(mechanical_voltage(X, MECH), MechanicalFeedforward(P).plan(traj),
                               atol=1e-12, rtol=1e-12)


def test_mechanical_features_need_their_coefficients(small_ds):
    X, y = from_dataset(small_ds)
    with pytest.raises(ParameterError, match="mechanical"):
        SVRFeedforward(features="mechanical").fit(X, y)
    with pytest.raises(ParameterError, match="mechanical"):
        SVRFeedforward(features="mechanical", mechanical=(1.0, 2.0)).fit(X, y)


@pytest.mark.parametrize("kw, match", [
    (dict(gate="bogus"), "gate"), (dict(gate="density", gate_quantile=1.0), "gate_quantile"),
    (dict(gate="density", gate_ratio=1.0), "gate_ratio"),
    (dict(gate="density", gate_bandwidth=-1.0), "gate_bandwidth"),
    (dict(gate="density", gate_bandwidth="silverman"), "gate_bandwidth"),
    (dict(gate_scope="tick"), "gate_scope")])
def test_bad_gate_settings_are_refused(small_ds, kw, match):
    with pytest.raises(ParameterError, match=match):
        SVRFeedforward(**kw).fit(*from_dataset(small_ds))


def test_movements_and_per_movement_gate():
    qd = np.zeros((12, 2))
    qd[2:5, 0] = 0.1
    qd[8:11, 1] = -0.2
    qdd = np.zeros((12, 2))
    assert G.movements(qd, qdd) == [(2, 5), (8, 11)]
    gate = np.linspace(1, 0, 24).reshape(12, 2)
    g = G.per_movement(gate, qd, qdd)
    np.testing.assert_array_equal(g[2:5], np.repeat(gate[4:5], 3, axis=0))
    np.testing.assert_array_equal(g[8:11], np.repeat(gate[10:11], 3, axis=0))
    np.testing.assert_array_equal(g[:2], gate[:2])
    np.testing.assert_array_equal(g[5:8], gate[5:8])
