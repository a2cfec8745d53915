"""Numerical robust-stability condition ||[A(N + dN) - A N] M^-1||_Lip < 1."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from viscoarm.control.lipschitz import linear_hinf, lipschitz_estimate, simulate_rigid_zoh
from viscoarm.dynamics import forward_dynamics
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


def test_rigid_simulation_against_solve_ivp(params):
    rng = np.random.default_rng(0)
    tau = rng.normal(0, [3e-3, 5e-4], (60, 2))
    q0 = np.array([0.5, 1.5])
    y = simulate_rigid_zoh(params, tau, q0, mismatch=1.3, n_sub=8)
    B = np.array([params.arm.B1, params.arm.B2])
    x = np.r_[q0, 0, 0]
    for k in range(60):
        np.testing.assert_allclose(y[k], x[:2], rtol=0, atol=1e-9)
        def rhs(t, s):
            return np.r_[s[2:], forward_dynamics(s[:2], s[2:], (tau[k] - B * s[2:]) / 1.3, params)]

        sol = solve_ivp(rhs, (0, 0.01), x, rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]


@pytest.mark.parametrize("k", [0.3, 0.5])
def test_estimate_is_a_tight_lower_bound_in_the_lti_case(params, k):
    """Decoupled plant m_hat * 1.3: the operator is LTI and its Lipschitz norm is the
    H-infinity norm; the sampled estimate must not exceed it and should come close."""
    r = lipschitz_estimate(params, k, mismatch=1.3, plant="nominal")
    h = linear_hinf(params, k, mismatch=1.3)
    assert r["linear_hinf"] == h
    assert r["estimate"] <= h * (1 + 1e-6)
    assert r["estimate"] >= 0.95 * h


def test_no_mismatch_no_perturbation(params):
    r = lipschitz_estimate(params, 0.5, mismatch=1.0, plant="nominal", n_freq=4, n_random=2)
    assert r["estimate"] < 1e-9 and r["robust"]


def test_rigid_plant_sweep(params):
    """The coupled arm at 30 % inertia mismatch: zero at k = 0, growing with k, robust for
    small k, not near k_crit (measured: 0.13 at k = 0.1, 1.26 at k = 0.5)."""
    ks = [0.0, 0.1, 0.3, 0.5]
    est = [lipschitz_estimate(params, k, mismatch=1.3, n_freq=8, n_random=2, horizon=1.0)
           for k in ks]
    vals = [e["estimate"] for e in est]
    assert vals[0] == 0.0
    assert all(a < b for a, b in zip(vals, vals[1:]))
    assert est[1]["robust"] and not est[3]["robust"]
    # the coupling (elbow torque reacting on the shoulder) dominates: the coupled plant's
    # norm is well above the decoupled one's
    assert vals[2] > 2 * est[2]["linear_hinf"]


def test_compiled_rigid_simulation_equals_the_numpy_reference(params):
    """The compiled kernel of the Lipschitz estimate against the numpy reference: a batch of
    signals large enough to leave the linear range (mismatch 0.7 and 1.3 per signal)."""
    from viscoarm.control.zoh_kernel import simulate_rigid_zoh_compiled

    rng = np.random.default_rng(3)
    tau = rng.normal(0, [2e-2, 4e-3], (2, 3, 80, 2))
    q0 = np.array([0.4, 1.2])
    for m in (0.7, 1.3):
        ref = simulate_rigid_zoh(params, tau, q0, mismatch=m, n_sub=4)
        fast = simulate_rigid_zoh_compiled(params, tau, q0, mismatch=m, n_sub=4)
        assert fast.shape == ref.shape
        assert np.abs(ref - q0).max() > 0.05          # far from the start: coupling matters
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-14)
    per_signal = simulate_rigid_zoh_compiled(params, tau[0], q0, mismatch=[0.7, 1.0, 1.3])
    for i, m in enumerate((0.7, 1.0, 1.3)):
        np.testing.assert_allclose(per_signal[i], simulate_rigid_zoh(params, tau[0, i], q0,
                                                                     mismatch=m),
                                   rtol=1e-12, atol=1e-14)


def test_estimate_with_the_compiled_plant_equals_the_reference(params):
    ref = lipschitz_estimate(params, 0.4, mismatch=1.3, n_freq=4, n_random=2, horizon=1.0,
                             compiled=False)
    fast = lipschitz_estimate(params, 0.4, mismatch=1.3, n_freq=4, n_random=2, horizon=1.0)
    assert fast["worst"] == ref["worst"]
    assert fast["estimate"] == pytest.approx(ref["estimate"], rel=1e-12)
    assert fast["k_crit"] == ref["k_crit"]
