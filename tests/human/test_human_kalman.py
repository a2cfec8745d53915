"""UD filter: Bierman / Thornton against the dense formulas, equality with the conventional
filter on a well-conditioned case, positive definiteness where the conventional form loses it."""
import numpy as np
import pytest

from viscoarm.human import (KalmanFilter, UDKalmanFilter, bierman_update, simulate_perturbation,
                            thornton_update, ud_factorize, ud_to_cov)
from viscoarm.human.estimation import regressors, run_filter
from viscoarm.human.logfile import PerturbationLog


def random_spd(n, rng, cond=10.0):
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ np.diag(np.geomspace(1, cond, n)) @ Q.T


def is_spd(P):
    """Symmetric to 1e-12 relative and all eigenvalues > 0."""
    sym = np.max(np.abs(P - P.T)) <= 1e-12 * np.max(np.abs(P))
    return bool(sym and np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0)


def test_ud_factorize_roundtrip():
    rng = np.random.default_rng(0)
    P = random_spd(6, rng)
    U, d = ud_factorize(P)
    assert np.allclose(np.tril(U, -1), 0) and np.allclose(np.diag(U), 1) and np.all(d > 0)
    np.testing.assert_allclose(ud_to_cov(U, d), P, rtol=1e-13, atol=1e-13)


def test_bierman_equals_dense_update():
    rng = np.random.default_rng(1)
    P, x = random_spd(8, rng), rng.standard_normal(8)
    U, d = ud_factorize(P)
    h, y, r = rng.standard_normal(8), 0.7, 0.3
    x1, U1, d1, s = bierman_update(x, U, d, h, y, r)
    S = h @ P @ h + r
    K = P @ h / S
    np.testing.assert_allclose(s, S, rtol=1e-13)
    np.testing.assert_allclose(x1, x + K * (y - h @ x), rtol=1e-12)
    np.testing.assert_allclose(ud_to_cov(U1, d1), P - np.outer(K, h @ P), rtol=1e-11, atol=1e-13)
    assert np.allclose(np.diag(U1), 1) and np.allclose(np.tril(U1, -1), 0)
    np.testing.assert_array_equal(U, ud_factorize(P)[0])      # inputs untouched


def test_thornton_equals_dense_update():
    rng = np.random.default_rng(2)
    P, x = random_spd(5, rng), rng.standard_normal(5)
    U, d = ud_factorize(P)
    q = rng.uniform(0.1, 1.0, 5)
    _, U1, d1 = thornton_update(x, U, d, q)                   # random walk
    np.testing.assert_allclose(ud_to_cov(U1, d1), P + np.diag(q), rtol=1e-12)
    Phi, G = rng.standard_normal((5, 5)), rng.standard_normal((5, 3))
    x2, U2, d2 = thornton_update(x, U, d, q[:3], Phi=Phi, G=G)
    np.testing.assert_allclose(x2, Phi @ x)
    np.testing.assert_allclose(ud_to_cov(U2, d2), Phi @ P @ Phi.T + G @ np.diag(q[:3]) @ G.T,
                               rtol=1e-11, atol=1e-12)


@pytest.fixture(scope="module")
def log():
    return simulate_perturbation(seed=11)


def test_ud_equals_conventional_well_conditioned(log):
    H, y, _ = regressors(log)
    H, y = H[:1500], y[:1500]
    r = np.array([7e-4, 5e-4])
    fk, hk, sk = run_filter(H, y, r, method="kf", q_rw=1e-6)
    fu, hu, su = run_filter(H, y, r, method="ud", q_rw=1e-6)
    np.testing.assert_allclose(hu, hk, rtol=0, atol=1e-9)
    np.testing.assert_allclose(su, sk, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fu.cov, fk.P, rtol=0, atol=1e-9)
    assert np.max(np.abs(hu - hk)) < 1e-12        # measured: about 1e-14


def near_collinear_case(delta, n_steps=200, n=4, seed=0):
    """Measurements h = b [1, 1 + delta e2, 1 + delta e3, ...] with variance delta^2, float32."""
    rng = np.random.default_rng(seed)
    kf = KalmanFilter(np.zeros(n), np.eye(n), 0.0, dtype=np.float32)
    ud = UDKalmanFilter(np.zeros(n), np.eye(n), 0.0, dtype=np.float32)
    min_eig_kf = np.inf
    for _ in range(n_steps):
        h = rng.standard_normal() * np.concatenate([[1.0], 1 + delta * rng.standard_normal(n - 1)])
        for f in (kf, ud):
            f.predict()
            f.update(h[None, :], [h.sum()], [delta**2])
        P = kf.P.astype(float)
        min_eig_kf = min(min_eig_kf, np.linalg.eigvalsh(0.5 * (P + P.T)).min())
    return kf, ud, min_eig_kf


def test_conventional_loses_definiteness_ud_keeps_it_float32():
    kf, ud, min_eig_kf = near_collinear_case(3e-4)
    assert min_eig_kf < -1.0                     # measured: about -24 (true P is tiny, > 0)
    assert ud.U.dtype == np.float32 and np.all(ud.d > 0)
    assert is_spd(ud_to_cov(ud.U.astype(float), ud.d.astype(float)))


def near_collinear_log(log, seed):
    """The elbow moves with the shoulder to 1e-4 relative: near-collinear regressors."""
    rng = np.random.default_rng(seed)

    def jit(a):
        return a * (1 + 1e-4 * rng.standard_normal(len(a)))
    return PerturbationLog(t=log.t, dq=np.column_stack([log.dq[:, 0], jit(log.dq[:, 0])]),
                           dqd=np.column_stack([log.dqd[:, 0], jit(log.dqd[:, 0])]),
                           dqdd=log.dqdd, dtau=log.dtau, inertia=log.inertia)


@pytest.mark.parametrize("log_seed, jitter_seed, indefinite", [(11, 1, False), (3, 1, True)])
def test_on_perturbation_regressors_near_collinear_float32(log_seed, jitter_seed, indefinite):
    """Conventional float32 filter: P asymmetric (thousands of float32 epsilons), far from the
    float64 result, and for log seed 3 indefinite. UD float32: d > 0, so the P it holds
    (U diag(d) U^T of its stored factors) is symmetric positive definite, and accurate."""
    near = near_collinear_log(simulate_perturbation(seed=log_seed), jitter_seed)
    H, y, _ = regressors(near)
    H, y, r = H[:1500], y[:1500], [4e-4, 4e-4]
    fk, _, _ = run_filter(H, y, r, method="kf", q_rw=0.0, dtype=np.float32, keep_history=False)
    fu, _, _ = run_filter(H, y, r, method="ud", q_rw=0.0, dtype=np.float32, keep_history=False)
    ref, _, _ = run_filter(H, y, r, method="kf", q_rw=0.0, keep_history=False)   # float64
    eps32 = np.finfo(np.float32).eps
    Pk = fk.P.astype(float)
    scale = np.max(np.abs(ref.P))
    assert np.max(np.abs(Pk - Pk.T)) / np.max(np.abs(Pk)) > 100 * eps32   # measured >= 1.6e-4
    min_eig = np.linalg.eigvalsh(0.5 * (Pk + Pk.T)).min()
    if indefinite:
        assert min_eig < 0                                                  # measured -5e-4
    Pu = ud_to_cov(fu.U.astype(float), fu.d.astype(float))
    assert fu.d.dtype == np.float32 and np.all(fu.d > 0) and is_spd(Pu)
    err_kf = np.max(np.abs(Pk - ref.P)) / scale
    err_ud = np.max(np.abs(Pu - ref.P)) / scale
    assert err_ud < 1e-3 and err_kf > 10 * err_ud                          # measured 2e-4 vs 5e-3
