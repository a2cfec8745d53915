"""Operator-based robust right coprime factorisation (section 4.3, eq. 53-59)."""
import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from viscoarm.control.operators import (CoprimeFactorisation, LTIOperator, OperatorCompensator,
                                        diff_filter, nominal_plant_operator)
from viscoarm.dynamics import nominal_model
from viscoarm.dynamics.nominal import zoh_phi
from viscoarm.errors import ParameterError
from viscoarm.params import load_params

DT = 0.01


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def nm(params):
    return nominal_model(params)


def smooth_signal(rng, n, fmax, amp, dt=DT):
    """Random band-limited signal: white noise through a 4th-order low-pass at fmax [Hz]."""
    from scipy.signal import butter
    b, a = butter(4, fmax, fs=1 / dt)
    x = lfilter(b, a, rng.standard_normal((n + 200, 2)), axis=0)[200:]
    return x / np.abs(x).max(0) * amp


def white(rng, n, amp):
    return rng.standard_normal((n, 2)) * amp


# ---------------------------------------------------------------- LTI machinery
def test_step_equals_apply_and_algebra():
    rng = np.random.default_rng(0)
    P = LTIOperator([[1.0, 0.5, 0.2], [1.0, -0.3, 0.0]], [[1.0, -0.5, 0.06], [1.0, 0.2, 0.0]])
    Q = diff_filter(DT, 7.0, 3)
    x = white(rng, 300, 1.0)
    y = P.apply(x)
    P.reset()
    np.testing.assert_allclose(np.array([P.step(v) for v in x]), y, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose((P @ Q).apply(x), P.apply(Q.apply(x)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose((P + Q).apply(x), P.apply(x) + Q.apply(x), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P.inverse().apply(P.apply(x)), x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Q.dc_gain(), [1.0, 1.0], rtol=1e-12)


def test_zoh_phi_series_and_closed_form_agree():
    h = 0.01
    for a in (0.0, 1e-7, 9.9e-3, 1.01e-2, 0.18, 3.9, 100.0):
        p1, p2 = zoh_phi(a, h)
        ts = np.linspace(0, h, 20001)
        ref1 = np.trapezoid(np.exp(-a * ts), ts)
        ref2 = np.trapezoid((1 - np.exp(-a * ts)) / a if a else ts, ts)
        assert p1 == pytest.approx(ref1, rel=1e-8)
        assert p2 == pytest.approx(ref2, rel=1e-7)


def test_nominal_plant_is_exact_zoh(nm):
    """N_hat against scipy's zero-order-hold discretisation of m y'' + B y' = u."""
    N = nominal_plant_operator(nm, DT)
    rng = np.random.default_rng(1)
    u = white(rng, 400, 1e-3)
    y = N.apply(u)
    for j in range(2):
        A = np.array([[0, 1], [0, -nm.B[j] / nm.m_hat[j]]])
        Bc = np.array([[0], [1 / nm.m_hat[j]]])
        Ad, Bd, _, _, _ = cont2discrete((A, Bc, np.array([[1, 0]]), np.array([[0]])), DT,
                                        method="zoh")
        x = np.zeros(2)
        ref = []
        for uk in u[:, j]:
            ref.append(x[0])
            x = Ad @ x + Bd[:, 0] * uk
        np.testing.assert_allclose(y[:, j], ref, rtol=1e-9, atol=1e-14)


# ---------------------------------------------------------------- S P_hat = I
@pytest.mark.parametrize("fc", [None, 10.0])
def test_S_P_hat_is_F_Delta_exactly(nm, fc):
    """S P_hat = F Delta on any input (white noise): the exact discrete identity."""
    cf = CoprimeFactorisation(nm, DT, 0.5, fc)
    u = white(np.random.default_rng(2), 600, 1e-2)
    lhs = cf.S.apply(cf.N_hat.apply(u))
    np.testing.assert_allclose(lhs, cf.SP.apply(u), rtol=1e-7, atol=1e-9 * np.abs(u).max())
    np.testing.assert_allclose(cf.Delta.dc_gain(), 1.0, rtol=1e-12)
    assert cf.SP.strictly_causal


def test_S_P_hat_is_identity_on_slow_signals(nm):
    """On band-limited inputs S P_hat = I up to the 1.5-sample delay of Delta (no filter):
    the error is first order in dt."""
    errs = []
    for dt in (0.01, 0.001):
        cf = CoprimeFactorisation(nm, dt, 0.5, None)
        n = int(round(4.0 / dt))
        t = np.arange(n) * dt
        u = np.stack([np.sin(2 * np.pi * 0.7 * t) + 0.5 * np.sin(2 * np.pi * 1.9 * t + 1),
                      np.cos(2 * np.pi * 1.3 * t) - 1.0], -1) * [5e-3, 1e-3]
        e = cf.S.apply(cf.N_hat.apply(u)) - u
        errs.append(np.abs(e[n // 4:]).max(0) / np.abs(u).max(0))
    assert np.all(errs[0] < 0.12)                     # 1.5 dt delay of a 1.9 Hz component
    np.testing.assert_allclose(errs[0] / errs[1], 10.0, rtol=0.1)


def test_S_is_backward_second_difference_without_friction(params):
    nm0 = nominal_model(params.replace(**{"arm.B1": 0.0, "arm.B2": 0.0}))
    cf = CoprimeFactorisation(nm0, DT, 0.5, None)
    y = white(np.random.default_rng(3), 50, 1e-3)
    ypad = np.vstack([np.zeros((2, 2)), y])
    ref = nm0.m_hat * (ypad[2:] - 2 * ypad[1:-1] + ypad[:-2]) / DT**2
    np.testing.assert_allclose(cf.S.apply(y), ref, rtol=1e-9)


def test_S_on_analytic_signal(nm):
    """S(y)_k against m y'' + B y' of an analytic y, both at t_k-1 (Taylor expansion of the
    three-point formula): error O((w dt)^2 + (B dt / m)^2), here about 2e-3."""
    cf = CoprimeFactorisation(nm, DT, 0.5, None)
    w = 2 * np.pi * 0.8
    t = np.arange(400) * DT
    y = np.stack([1 - np.cos(w * t), 0.3 * (1 - np.cos(w * t))], -1)   # at rest at t = 0
    s = cf.S.apply(y)
    ydd = w**2 * np.cos(w * (t - DT))[:, None] * [1, 0.3]
    yd = w * np.sin(w * (t - DT))[:, None] * [1, 0.3]
    ref = nm.m_hat * ydd + nm.B * yd
    rel = np.abs(s - ref)[2:].max(0) / np.abs(ref).max(0)
    x = nm.B / nm.m_hat * DT
    assert np.all(rel < (w * DT) ** 2 + x**2)


# ---------------------------------------------------------------- Bezout
@pytest.mark.parametrize("k, fc", [(0.3, None), (0.5, 10.0), (0.6, 5.0)])
def test_bezout_identity_on_random_signals(nm, k, fc):
    """A N_hat + B D_hat = M = (1-k) I + k F Delta, exactly, on white noise; = I at DC."""
    cf = CoprimeFactorisation(nm, DT, k, fc)
    om = white(np.random.default_rng(4), 600, 1e-2)
    np.testing.assert_allclose(cf.bezout(om), cf.M.apply(om), rtol=1e-7,
                               atol=1e-9 * np.abs(om).max())
    np.testing.assert_allclose(cf.M.dc_gain(), 1.0, rtol=1e-12)


def test_bezout_is_identity_on_slow_signals(nm):
    """On band-limited signals A N_hat + B D_hat = I within the sampling delay; -> I as dt -> 0."""
    rel = []
    rng = np.random.default_rng(5)
    freqs = rng.uniform(0.1, 1.0, (6, 1, 2))
    phases = rng.uniform(0, 2 * np.pi, (6, 1, 2))
    for dt in (0.01, 0.001):
        cf = CoprimeFactorisation(nm, dt, 0.5, None)
        t = np.arange(int(round(4.0 / dt)))[:, None] * dt
        ramp = np.clip(t / 0.5, 0, 1) ** 3 * (10 - 15 * np.clip(t / 0.5, 0, 1)
                                               + 6 * np.clip(t / 0.5, 0, 1) ** 2)
        # the same smooth signal for both dt, starting from rest (no jump at t = 0)
        om = ramp * np.sin(2 * np.pi * freqs * t + phases).sum(0) * [5e-3, 1e-3]
        e = cf.bezout(om) - om
        rel.append(np.sqrt((e**2).mean(0) / (om**2).mean(0)))
    # first order: |M - I| = k |F Delta - 1| ~ k w 1.5 dt at the 1 Hz band edge (+50 % skirt)
    assert np.all(rel[0] < 1.5 * 0.5 * 2 * np.pi * 1.0 * 1.5 * 0.01)
    np.testing.assert_allclose(rel[0] / rel[1], 10.0, rtol=0.15)


def test_critical_k(params, nm):
    """Without filter and friction M = (1-k) + k (z^-1 + z^-2)/2: unimodular iff k < 2/3."""
    nm0 = nominal_model(params.replace(**{"arm.B1": 0.0, "arm.B2": 0.0}))
    assert CoprimeFactorisation.critical_k(nm0, DT, None) == pytest.approx(2 / 3, abs=1e-5)
    kc = CoprimeFactorisation.critical_k(nm, DT, 10.0)
    assert 0.6 < kc < 0.75
    assert CoprimeFactorisation(nm, DT, kc - 0.01, 10.0).unimodular()
    bad = CoprimeFactorisation(nm, DT, kc + 0.02, 10.0)
    assert not bad.unimodular()
    # beyond k_crit the loop on the nominal plant diverges: M^-1 grows without bound
    r = white(np.random.default_rng(6), 2000, 1e-3)
    assert np.abs(bad.M.inverse().apply(r)).max() > 1e3 * np.abs(r).max()
    good = CoprimeFactorisation(nm, DT, kc - 0.05, 10.0)
    assert np.abs(good.M.inverse().apply(r)).max() < 20 * np.abs(r).max()


def test_bad_design_parameters(params, nm):
    with pytest.raises(ParameterError, match="k: expected"):
        CoprimeFactorisation(nm, DT, 1.0)
    with pytest.raises(ParameterError, match="fc_diff"):
        CoprimeFactorisation(nm, DT, 0.5, 60.0)
    with pytest.raises(ParameterError, match="structure"):
        OperatorCompensator(params, 0.5, structure="dob")


# ---------------------------------------------------------------- the loop on signals
def _loop(params, op, plant: LTIOperator, r, q0=(0.5, 1.5), d=None):
    """Operator loop around an LTI plant: u_k = op(r_k, y_k), y_k+1 from u_k (+ d)."""
    q0 = np.asarray(q0)
    op.reset(q0)
    plant.reset()
    n = len(r)
    y = np.zeros((n, 2))
    u = np.zeros((n, 2))
    for k in range(n):
        y[k] = q0 + plant.peek()               # strictly causal: y_k from u_0 .. u_k-1
        u[k] = op.step(r[k], y[k])
        plant.step(u[k] + (0 if d is None else d[k]))
    return y - q0, u


def test_observer_is_transparent_on_nominal_plant(params, nm):
    """Eq. 54 with R = I: on the nominal plant S(y) = S P_hat(u), so u = u* = r exactly."""
    r = smooth_signal(np.random.default_rng(7), 500, 3.0, [5e-3, 1e-3])
    for fc in (None, 10.0):
        op = OperatorCompensator(params, 0.5, structure="observer", fc_diff=fc)
        y, u = _loop(params, op, nominal_plant_operator(nm, DT), r)
        np.testing.assert_allclose(u, r, rtol=1e-9, atol=1e-9 * np.abs(r).max())
        np.testing.assert_allclose(y, nominal_plant_operator(nm, DT).apply(r), rtol=1e-8,
                                   atol=1e-12)


def test_coprime_loop_output_is_N_hat_M_inverse(params, nm):
    """Figure 9b on the nominal plant: y = N_hat(M^-1(r)) exactly, and ~ N_hat(r)."""
    r = smooth_signal(np.random.default_rng(8), 500, 1.0, [5e-3, 1e-3])
    for structure in ("coprime", "both"):
        op = OperatorCompensator(params, 0.5, structure=structure)
        y, u = _loop(params, op, nominal_plant_operator(nm, DT), r)
        cf = op.ops
        np.testing.assert_allclose(u, cf.M.inverse().apply(r), rtol=1e-8,
                                   atol=1e-9 * np.abs(r).max())
        np.testing.assert_allclose(y, cf.N_hat.apply(cf.M.inverse().apply(r)), rtol=1e-7,
                                   atol=1e-12)
        y0 = cf.N_hat.apply(r)
        assert np.abs(y - y0).max(0) / np.abs(y0).max(0) == pytest.approx([0, 0], abs=0.05)


@pytest.mark.parametrize("friction, bound", [(False, 0.1), (True, (0.1, 0.25))])
def test_coprime_reduces_inertia_mismatch_by_one_minus_k(params, friction, bound):
    """Plant 1.3x heavier than the model: through the loop it behaves as inertia
    (1-k) m + k m_hat (slow signals), not as m. Exact in the continuous-time limit without
    friction; with the paper's B the elbow (B dt / m = 0.04) deviates more (measured 0.19)."""
    p = params if friction else params.replace(**{"arm.B1": 0.0, "arm.B2": 0.0})
    nm = nominal_model(p)
    k = 0.5
    r = smooth_signal(np.random.default_rng(9), 400, 0.8, [5e-3, 1e-3])
    heavy = nominal_plant_operator(nm.scaled(1.3), DT)
    y, _ = _loop(p, OperatorCompensator(p, k, fc_diff=None), heavy, r)
    y_eff = nominal_plant_operator(nm.scaled((1 - k) * 1.3 + k), DT).apply(r)
    y_raw = heavy.apply(r)
    err_eff = np.abs(y - y_eff).max(0)
    err_raw = np.abs(y - y_raw).max(0)
    assert np.all(err_eff < np.asarray(bound) * err_raw)


def test_observer_rejects_constant_disturbance(params, nm):
    """A constant input disturbance d (plant m y'' + B y' = u + d): the coprime loop leaves
    (1-k) d of it, the observer cancels it (u -> -d). Measured as the torque the nominal model
    needs to produce the output, P_hat^-1(y) (S without filter), at the end: d, (1-k) d, 0."""
    n = 300
    r = np.zeros((n, 2))
    d = np.tile([2e-3, 2e-4], (n, 1))
    N = nominal_plant_operator(nm, DT)
    y_open = N.apply(d)
    y_cop, _ = _loop(params, OperatorCompensator(params, 0.5, fc_diff=None), N, r, d=d)
    y_obs, u_obs = _loop(params, OperatorCompensator(params, 0.5, structure="observer"), N, r,
                         d=d)
    S = CoprimeFactorisation(nm, DT, 0.5, None).S
    np.testing.assert_allclose(S.apply(y_open)[-1], d[-1], rtol=1e-9)
    np.testing.assert_allclose(S.apply(y_cop)[-1], 0.5 * d[-1], rtol=1e-6)
    assert np.all(np.abs(S.apply(y_obs)[-1]) < 1e-6 * d[-1])
    np.testing.assert_allclose(u_obs[-1], -d[-1], rtol=1e-6)


def test_u_limit_and_internal_model(params, nm):
    op = OperatorCompensator(params, 0.5, structure="observer", u_limit=[1e-3, 1e-4])
    r = np.tile([5e-3, 5e-4], (50, 1))
    y, u = _loop(params, op, nominal_plant_operator(nm, DT), r)
    np.testing.assert_allclose(u, np.tile([1e-3, 1e-4], (50, 1)))
    assert np.abs(op.last["d_hat"]).max() < 1e-12       # model saw the clipped input
