"""Recovering R and D from the simulated perturbation experiment (least squares, UD filter)."""
import dataclasses

import numpy as np
import pytest

from viscoarm.errors import InputFileError, ParameterError
from viscoarm.human import (PerturbationDesign, estimate, estimate_kalman, estimate_ls,
                            load_viscoelasticity, simulate_perturbation)

SEEDS = (0, 1, 2, 3, 4)


@pytest.fixture(scope="module")
def truth():
    ve = load_viscoelasticity("shadmehr1994")
    return np.concatenate([ve.R.ravel(), ve.D.ravel()])


@pytest.fixture(scope="module")
def results():
    out = {}
    for s in SEEDS:
        log = simulate_perturbation(seed=s)
        out[s] = (estimate_ls(log), estimate_kalman(log, method="ud"))
    return out


@pytest.mark.parametrize("which", [0, 1], ids=["ls", "ud"])
def test_every_entry_within_5_percent(results, truth, which):
    for s in SEEDS:
        e = results[s][which]
        rel = np.abs(e.x - truth) / truth
        assert np.all(rel < 0.05), (s, e.method, dict(zip(e.names, rel)))


@pytest.mark.parametrize("which", [0, 1], ids=["ls", "ud"])
def test_uncertainty_covers_the_error(results, truth, which):
    z = np.array([(results[s][which].x - truth) / results[s][which].std for s in SEEDS])
    assert np.all(np.abs(z) < 4.0), z
    assert np.mean(np.abs(z) < 2.0) >= 0.8, z            # ~95 % expected if calibrated
    assert np.sqrt(np.mean(z**2)) > 0.5, z                # and not grossly inflated


def test_filter_history_and_methods_agree(results):
    ls, ud = results[0]
    assert ud.history.shape == (ud.n_samples, 8)
    np.testing.assert_array_equal(ud.history[-1], ud.x)
    np.testing.assert_allclose(ud.std_history[-1], ud.std, rtol=1e-9)
    # the filter's spread shrinks as data arrive
    assert np.all(ud.std_history[-1] < 0.05 * ud.std_history[10])
    np.testing.assert_allclose(ud.x, ls.x, rtol=0.01)
    ve = ud.viscoelasticity("est")
    assert np.all(ve.R == ve.R.T)


def test_estimate_inertia_and_intercept(truth):
    log = simulate_perturbation(seed=7)
    log = dataclasses.replace(log, dtau=log.dtau + np.array([0.3, -0.1]))   # sensor offset
    e = estimate(log, "ls", estimate_inertia=True, intercept=True)
    assert e.names[8:] == ("M11", "M12", "M22", "c1", "c2")
    assert np.all(np.abs(e.x[:8] - truth) / truth < 0.05)
    np.testing.assert_allclose(e.M, log.inertia, rtol=0.02)
    np.testing.assert_allclose(e.x[-2:], [0.3, -0.1], atol=4 * e.std[-2:].max())


def test_missing_inertia_and_unexcited_parameters():
    log = simulate_perturbation(seed=0, design=PerturbationDesign(duration=1.0))
    with pytest.raises(InputFileError, match="inertia"):
        estimate_ls(dataclasses.replace(log, inertia=None))
    flat = dataclasses.replace(log, dq=np.column_stack([log.dq[:, 0], np.zeros(len(log.t))]))
    with pytest.raises(InputFileError, match="rank"):
        estimate_ls(flat)
    with pytest.raises(ParameterError, match="method"):
        estimate(log, "svd")


def test_sandwich_covariance_matches_white_formula_on_white_residuals(truth):
    """Exactly linear data with white noise: the Newey-West covariance agrees with
    s^2 (A^T A)^-1; on the nonlinear simulation it is wider (correlated residuals)."""
    rng = np.random.default_rng(0)
    n = 4000
    base = simulate_perturbation(seed=0)
    M = base.inertia
    R, D = truth[:4].reshape(2, 2), truth[4:].reshape(2, 2)
    dtau = base.dqdd @ M.T + base.dqd @ D.T + base.dq @ R.T + 0.02 * rng.standard_normal((n, 2))
    white = dataclasses.replace(base, dtau=dtau)
    e = estimate_ls(white)
    assert 0.8 < e.info["variance_ratio"] < 1.25
    e0 = estimate_ls(white, hac_window=0.0)
    # per entry the sandwich is itself noisy (smooth regressors: few independent blocks)
    assert np.all((e.std / e0.std > 0.6) & (e.std / e0.std < 1.5)), e.std / e0.std
    assert estimate_ls(base).info["variance_ratio"] > 1.3        # measured about 2.3
