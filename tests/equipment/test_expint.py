"""EXP4 (equipment.expint) against independent truth: scipy's matrix exponential, the model's
mass matrix, a tight DOP853 solution (fourth order), the Euler-Bernoulli free-joint frequency,
energy balance, the refined RK4 replay of the benchmark's reach; its numpy twin and its scalar
one-mode kernel against the generic kernel."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.equipment import chain
from viscoarm.equipment import expint as X
from viscoarm.equipment.expint_reference import _Frame
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.params import load_params

sys.path.insert(0, str(Path(__file__).parent))
from test_simulated import _coast_drift, _run, energy_balance  # noqa: E402

P = load_params("paper")
F = load_params("flexible")
FREE = {"arm.B1": 0.0, "arm.B2": 0.0, "arm.C1": 0.0, "equipment.coulomb": (0.0, 0.0)}


def _state(rng, dof, scale=1e-3):
    x = np.concatenate([rng.uniform(-2, 2, dof), rng.uniform(-1, 1, dof)])
    x[2:dof] *= scale
    x[dof + 2:] *= 10 * scale
    return x


# ----------------------------------------------------------------------------------- building blocks
@pytest.mark.parametrize("params,n_modes", [(P, 1), (F, 2), (P, 3)])
def test_mass_matrix_kernel_is_the_model_mass_matrix(params, n_modes):
    model = FlexibleModel(params, n_modes=n_modes)
    rng = np.random.default_rng(0)
    B = np.zeros((model.dof, model.dof))
    for _ in range(10):
        z = _state(rng, model.dof)[:model.dof]
        X.mass_matrix_into(z, model.pack(), B)
        np.testing.assert_allclose(B, model.mass_matrix(z), rtol=1e-14, atol=1e-18)


def test_pade_exponential_matches_scipy():
    rng = np.random.default_rng(1)
    for m, scale in ((2, 0.1), (4, 3.0), (6, 40.0), (9, 200.0)):
        A = rng.normal(size=(m, m)) * scale
        out = np.empty((m, m))
        X.expm_pade(A, out)
        ref = expm(A)
        assert np.abs(out - ref).max() <= 1e-11 * np.abs(ref).max(), (m, scale)


@pytest.mark.parametrize("m21,m22", [(-4.4e8, -8.2e3), (-4.4e8, -6e4), (-1e6, -2e3),
                                     (-1e6, -2e3 * (1 + 1e-9)), (-5e2, -3e4), (-1.0, 0.0)],
                         ids=["under", "over", "critical", "near-critical", "heavily-over",
                              "undamped"])
def test_oscillator_exponential_in_every_damping_regime(m21, m22):
    M = np.array([[0.0, 1.0], [m21, m22]])
    for t in (1e-6, 1e-4, 3e-3):
        ref = expm(t * M)
        got = np.array(X.oscillator_exp(m21, m22, t)).reshape(2, 2)
        # entries differ in scale by the frequency: compare on the balanced matrix
        w = np.sqrt(abs(m21))
        S = np.diag([1.0, 1.0 / w])
        bal = S @ ref @ np.linalg.inv(S)
        assert np.abs(S @ got @ np.linalg.inv(S) - bal).max() <= 1e-12 * np.abs(bal).max() + 1e-15


def _frame(params, n_modes, x, tau):
    model = FlexibleModel(params, n_modes=n_modes)

    def acc(s):
        zd = s[model.dof:]
        return model.forward(s[:model.dof], zd, tau - chain.friction(zd[:2], params))
    return model, _Frame(acc, model, x, acc(x))


@pytest.mark.parametrize("params,n_modes", [(P, 1), (F, 1), (F, 2)])
def test_linear_flow_with_polynomial_forcing_is_exact(params, n_modes):
    """The kernels' flows of the linear part against scipy's expm of the augmented system (the
    numpy twin); the one-mode scalar flow in both of its branches (Taylor and particular)."""
    rng = np.random.default_rng(2)
    x = _state(rng, 2 + n_modes)
    tau = np.array([0.03, -0.004])
    model, fr = _frame(params, n_modes, x, tau)
    dof, n = model.dof, model.n_modes
    xi0 = fr.to_r(x)
    W = rng.normal(size=(4, dof)) * np.r_[1.0, 1.0, 1e3 * np.ones(n)]
    w = np.sqrt(np.abs(fr.A[2:, :n]).max())
    for t in (0.05 / w, 3.0 / w, 40.0 / w):
        ref = fr.flow(xi0, t, list(W))
        scale = np.abs(ref) + np.abs(xi0) + 1e-300
        out = np.empty(2 * dof)
        X._flow(xi0, t, W, 4, fr.A, n, dof, w, out)
        assert np.all(np.abs(out - ref) <= 1e-10 * scale), (t, np.abs(out - ref) / scale)
        if n == 1:
            A = fr.A
            m21, m22 = A[2, 0], A[2, 1]
            sig = -0.5 * m22
            disc = sig * sig + m21
            mus = np.sqrt(-m21) if disc < 0 else abs(m21) / (abs(sig) + np.sqrt(disc))
            nu = max(np.sqrt(abs(m21)), abs(m22))
            got = X._flow1(*xi0, t, m21, m22, min(0.2 / mus, 20.0 / nu), A[0, 0], A[0, 1],
                           A[1, 0], A[1, 1], *X.oscillator_exp(m21, m22, t), *W.ravel())
            assert np.all(np.abs(np.array(got) - ref) <= 1e-10 * scale), (t, mus * t)


# ----------------------------------------------------------------------------------- convergence
@pytest.mark.parametrize("params,n_modes", [(P, 1), (F, 1), (F, 2), (P, 2)],
                         ids=["paper-1", "flexible-1", "flexible-2", "paper-2"])
def test_fourth_order_with_fixed_steps(params, n_modes):
    """tol = inf and h0 = hmax = h: fixed steps. Against DOP853 (rtol 1e-13) on 64 / omega of
    the free-joint mode (viscous friction; the smooth Coulomb term is too sharp for an order
    test), at omega h = 1, 0.5, 0.25: the error falls 16x per halving."""
    model = FlexibleModel(params, n_modes=n_modes)
    w = model.highest_frequency()
    fric = np.array([params.arm.B1, params.arm.B2, 0.0, 0.0, params.equipment.coulomb_velocity])
    d0 = np.array([2e-3, -3e-4])[:n_modes] * (1e-3 if params is P else 1.0)
    x0 = np.r_[0.3, 1.1, d0, 2.0, -3.0, 10 * d0]
    tau = np.array([0.05, 0.004])
    dof, T = model.dof, 64.0 / w

    def rhs(_, x):
        zd = x[dof:]
        return np.concatenate([zd, model.forward(x[:dof], zd, tau - fric[:2] * zd[:2])])
    ref = solve_ivp(rhs, (0.0, T), x0, method="DOP853", rtol=1e-13, atol=1e-16).y[:, -1]
    errs = []
    for N in (64, 128, 256):
        y = x0.copy()
        kernel = X.exp4_flex1_inplace if dof == 3 else X.exp4_inplace
        assert kernel(y, tau, fric, model.pack(), T, np.inf, T / N, T / N, np.zeros(2))
        errs.append(np.abs(y - ref).max() / np.abs(ref).max())
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((order > 3.7) & (order < 4.6)), (errs, order)


def test_tolerance_controls_the_error_and_the_work():
    """The paper arm, one mode, 0.3 s of a large open-loop command with velocity reversals
    (Coulomb friction on): a smaller exp_tolerance gives a smaller error against RK4 at a
    quarter of its reference substep, and takes more steps."""
    ref = SimulatedArm(P.replace(**{"equipment.mode_step_factor": 0.125,
                                    "equipment.integrator": "rk4"}), n_modes=1)
    _, s_ref = _run(ref, 30)
    err, work = {}, {}
    for tol in (1e-6, 1e-8, 1e-10):
        p = P.replace(**{"equipment.integrator": "exp4", "equipment.exp_tolerance": tol})
        arm = SimulatedArm(p, n_modes=1)
        first = arm.reset(q0=(0.5, 1.2), seed=7)
        x, steps = arm.state, 0
        qs = []
        for k in range(30):
            arm.write((3.0 * np.sin(2 * np.pi * 1.3 * k * 0.01) + 0.5,
                       4.0 * np.cos(2 * np.pi * 0.9 * k * 0.01)))
            span = (k + 1) * 0.01 - arm.t                     # as wait_until computes it
            y, ok, attempts, _ = X.exp4_advance(x, arm.tau_m, arm._fric, arm._consts, span, tol,
                                                p.equipment.exp_max_step, arm.h_target)
            arm.wait_until((k + 1) * 0.01)
            np.testing.assert_array_equal(arm.state, y)        # the arm takes that kernel
            x, steps = y, steps + attempts
            qs.append(y[:2])
        assert first.t == 0.0
        err[tol] = np.abs(np.array(qs) - s_ref[:, :2]).max()
        work[tol] = steps
    assert err[1e-10] < err[1e-8] < err[1e-6], err
    assert err[1e-8] < 1e-8 and err[1e-10] < 1e-9, err
    assert work[1e-6] < work[1e-8] < work[1e-10], work


# ----------------------------------------------------------------------------------- physics
@pytest.mark.parametrize("theta2", [0.4, 1.6])
def test_free_oscillation_at_the_free_joint_frequency(theta2):
    """No friction, no damping, no input, a 1 um tip deflection: the arm rings at the free-joint
    modal frequency (generalised eigenvalue of (K, B) at that elbow angle, FlexibleModel; 3.3 kHz
    with one mode at EI2 = 359), sampled 16 times a period over 60 periods."""
    p = P.replace(**FREE)
    model = FlexibleModel(p, n_modes=1)
    f_expected = model.highest_frequency(theta2) / (2 * np.pi)
    x = np.array([0.3, theta2, 1e-6, 0.0, 0.0, 0.0])
    fric = np.array([0.0, 0.0, 0.0, 0.0, p.equipment.coulomb_velocity])
    dt = 1.0 / (16 * f_expected)
    samples = [x[2]]
    for _ in range(16 * 60):
        x, ok, _, _ = X.exp4_advance(x, np.zeros(2), fric, model.pack(), dt, 1e-10, 5e-3,
                                     1.0 / model.highest_frequency())
        assert ok
        samples.append(x[2])
    d = np.array(samples)
    t = np.arange(d.size) * dt
    up = np.where((d[:-1] < 0) & (d[1:] >= 0))[0]
    tc = t[up] - d[up] * dt / (d[up + 1] - d[up])          # interpolated upward crossings
    f = (len(tc) - 1) / (tc[-1] - tc[0])
    assert abs(f / f_expected - 1) < 1e-4, (f, f_expected)


def test_energy_conserved_without_friction_damping_and_input():
    """Coasting without friction, damping or input: kinetic plus elastic energy constant to the
    integrator's accuracy, and closer with a smaller exp_tolerance."""
    drift = {}
    for tol in (1e-8, 1e-10):
        for params, n in ((P, 1), (F, 2)):
            q = params.replace(**FREE, **{"equipment.integrator": "exp4",
                                          "equipment.exp_tolerance": tol})
            drift[tol, params.name], elastic = _coast_drift(q, n)
            assert elastic > 1e-6                            # the modes really are moving
    for name in ("paper", "flexible"):
        assert drift[1e-8, name] < 1e-5 and drift[1e-10, name] < drift[1e-8, name] / 10, drift


@pytest.mark.parametrize("params,n_modes,substeps,bound", [(P, 1, 10, 1e-8), (F, 2, 80, 1e-6)],
                         ids=["paper-1", "flexible-2"])
def test_energy_balance_with_friction_and_modal_damping(params, n_modes, substeps, bound):
    """Input work = energy change + friction + modal dissipation (Simpson on the sampled powers;
    the flexible bound is that quadrature's, the modes ring at 100-300 Hz)."""
    q = params.replace(**{"equipment.integrator": "exp4"})
    dE, w_in, w_f, w_d, res = energy_balance(q, n_modes, 0.2, substeps)
    assert w_f > 0.01 * abs(w_in) and w_d > 0
    assert abs(res) < bound * (abs(w_in) + w_f + w_d)


def test_matches_the_tight_reference_on_the_default_reach():
    """The benchmark's check on the 6 s default reach (viscoelastic feedback, mechanical
    feedforward, operator k = 0.5, fused loop): EXP4's true angles against the run's own held
    torques replayed by RK4 at a quarter of the reference substep, within the aims 1e-7 / 1e-6
    rad (links 1 / 2)."""
    from viscoarm.bench.reference import refined_replay
    from viscoarm.control.system import make_controller
    from viscoarm.loop.fused import fast_run
    from viscoarm.trajectories import default_trajectory
    traj = default_trajectory(P)
    cs = make_controller(P, traj, feedforward="mechanical", k=0.5)
    run = fast_run(P, cs, traj, seed=0, n_modes=1, integrator="exp4", describe=False)
    ref = refined_replay(P, traj.q[0], run.tau, 0.01, n_modes=1, refine=4)
    err = np.abs(run.q_true - ref).max(axis=0)
    assert err[0] <= 1e-7 and err[1] <= 1e-6, err


# ----------------------------------------------------------------------------------- twins
def test_scalar_one_mode_kernel_equals_the_generic_kernel():
    """The same method in two codes (scalar closed-form / Taylor flows, and the augmented matrix
    exponential): with fixed steps equal to rounding; adaptive, a step accepted by one and
    rejected by the other moves the result by about the tolerance, not more."""
    rng = np.random.default_rng(4)
    model = FlexibleModel(P, n_modes=1)
    fric = SimulatedArm(P, n_modes=1)._fric
    scale = np.array([1, 1, 1e-6, 1, 1, 1e-2])        # rad, m, rad/s, m/s
    worst = {"fixed": 0.0, "adaptive": 0.0}
    for _ in range(12):
        x = _state(rng, 3, scale=1e-6)
        tau = rng.normal(0.0, 0.02, 2)
        for kind, tol, h in (("fixed", np.inf, 2.5e-4), ("adaptive", 3e-9, 5e-5)):
            a, b = x.copy(), x.copy()
            sa, sb = np.zeros(2), np.zeros(2)
            hmax = h if kind == "fixed" else 5e-3
            assert X.exp4_inplace(a, tau, fric, model.pack(), 0.01, tol, hmax, h, sa)
            assert X.exp4_flex1_inplace(b, tau, fric, model.pack(), 0.01, tol, hmax, h, sb)
            worst[kind] = max(worst[kind], np.max(np.abs(a - b) / scale))
            assert sa[0] == sb[0] or kind == "adaptive"
    assert worst["fixed"] < 1e-11 and worst["adaptive"] < 1e-7, worst


@pytest.mark.parametrize("params,n_modes,ticks", [(P, 1, 20), (F, 2, 10), (P, 0, 20)],
                         ids=["paper-1", "flexible-2", "rigid"])
def test_compiled_equals_numpy_reference(params, n_modes, ticks):
    """SimulatedArm with equipment.integrator = "exp4": the numba kernels against the numpy
    twin (FlexibleModel, scipy.linalg.expm). Their finite-difference columns differ at ~1e-9
    relative and an accept/reject decision can differ: the joints agree to 1e-9 of their range
    (measured <= 1.2e-11), the modal coordinates, controlled only through the joints, to 1e-5
    (measured 2.6e-6 for the paper arm's tip velocity, 1e-8 for the flexible arm)."""
    p = params.replace(**{"equipment.integrator": "exp4"})
    c1, s1 = _run(SimulatedArm(p, n_modes=n_modes), ticks)
    c2, s2 = _run(SimulatedArm(p, n_modes=n_modes, backend="reference"), ticks)
    rel = np.abs(s1 - s2) / np.abs(s2).max(axis=0)
    dof = 2 + n_modes
    joints = np.r_[0:2, dof:dof + 2]
    assert rel[:, joints].max() < 1e-9, rel.max(axis=0)
    assert rel.max() < 1e-5, rel.max(axis=0)
    np.testing.assert_array_equal(c1, c2)


def test_rigid_arm_exp4_is_rk4_bit_for_bit():
    p = P.replace(**{"arm.n_modes": 0})
    c1, s1 = _run(SimulatedArm(p.replace(**{"equipment.integrator": "exp4"})), 50)
    c2, s2 = _run(SimulatedArm(p.replace(**{"equipment.integrator": "rk4"})), 50)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(c1, c2)


def test_a_step_the_controller_cannot_make_stops_the_run():
    """An impossible tolerance: the controller shrinks the step below 1e-12 of the span and
    gives up; the simulated arm's state becomes NaN, which the engine reports as a blow-up."""
    from viscoarm.control.system import make_controller
    from viscoarm.loop.engine import SimulationBlowUp, simulate
    from viscoarm.trajectories import default_trajectory
    p = P.replace(**{"equipment.integrator": "exp4", "equipment.exp_tolerance": 1e-300})
    traj = default_trajectory(p, t_hold_before=0.05, t_move=0.5, t_hold_after=0.05)
    for engine in ("fused", "reference"):
        with pytest.raises(SimulationBlowUp, match="blew up"):
            simulate(p, make_controller(p, traj), traj, engine=engine)


# ----------------------------------------------------------------------------------- friction band
#: a state of the paper arm (one mode) 7.02 ms into tick 257 of the full-controller reach, seed 0
#: (the tight RK4 replay of its torques): link 2 at -4.06e-3 rad/s and accelerating through zero
REVERSAL_STATE = np.array([7.3784162112995710e-01, 9.1180193683066357e-01,
                           -1.6692660614692472e-07, -1.8366036459905609e-02,
                           -4.0643081717725120e-03, 8.1511289113321542e-07])
REVERSAL_TAU = np.array([-0.001120703125, 0.00518776171875])


def test_a_step_over_the_friction_band_is_not_accepted():
    """From a state just before a link-2 velocity reversal, a first step of the whole 0.9 ms
    span: the defect's two samples both fall beside the Coulomb tanh transition (accepted at
    0.35 tol with a 1.2e-4 rad/s error before the friction-band guard). Every kernel now splits
    it and ends within 1e-7 rad/s of the tight RK4 solution (measured: 7.5e-9)."""
    from viscoarm.loop._kernel import _rk4_flex1_inplace
    from viscoarm.equipment.expint_reference import exp4_reference
    arm = SimulatedArm(P, n_modes=1)
    model = FlexibleModel(P, n_modes=1)
    span, tol = 9e-4, 3e-8
    ref = REVERSAL_STATE.copy()
    _rk4_flex1_inplace(ref, REVERSAL_TAU.copy(), arm._fric, arm._consts, span / 4000, 4000)
    fine = REVERSAL_STATE.copy()
    _rk4_flex1_inplace(fine, REVERSAL_TAU.copy(), arm._fric, arm._consts, span / 8000, 8000)
    assert np.max(np.abs(ref - fine)[3:5]) < 1e-12              # the reference is tight
    assert ref[4] > 4e-3                                         # link 2 crossed the band
    y1, ok1, att1, _ = X.exp4_advance(REVERSAL_STATE, REVERSAL_TAU, arm._fric, arm._consts,
                                      span, tol, 5e-3, span)
    y2 = REVERSAL_STATE.copy()
    assert X.exp4_inplace(y2, REVERSAL_TAU, arm._fric, arm._consts, span, tol, 5e-3, span,
                          np.zeros(2))
    y3, ok3, att3, _ = exp4_reference(model, P, REVERSAL_STATE, REVERSAL_TAU, span, tol, 5e-3,
                                      span)
    assert ok1 and ok3 and att1 > 1 and att3 > 1
    for y in (y1, y2, y3):
        assert np.max(np.abs(y - ref)[3:5]) < 1e-7, y - ref


def test_band_guard_factors():
    """band_factor: 1 away from the band, for a small change inside it, or without Coulomb
    friction; the fraction of the step that keeps the change at FRICTION_STEP v_c otherwise.
    band_cap: the next step planned so that it would pass."""
    vc = 1e-3
    assert X.band_factor(0.05, 0.06, 2e-3, vc) == 1.0                 # far from the band
    assert X.band_factor(-2e-3, -1.5e-3, 2e-3, vc) == 1.0             # small change inside
    assert X.band_factor(-4e-3, 6e-3, 0.0, vc) == 1.0                 # no Coulomb friction
    assert X.band_factor(-4e-3, 6e-3, 2e-3, vc) == pytest.approx(0.1)  # jumps over it
    assert X.band_factor(-0.1, 0.1, 2e-3, vc) == pytest.approx(5e-3)
    # at 1 (rad/s)/s from -10 v_c: a 5 ms step would end at -5 v_c (outside), 8 ms inside
    assert X.band_cap(-10e-3, -11e-3, 1e-3, 5e-3, 2e-3, vc) == 5e-3
    assert X.band_cap(-10e-3, -11e-3, 1e-3, 8e-3, 2e-3, vc) == pytest.approx(1e-3)
    assert X.band_cap(-10e-3, -11e-3, 1e-3, 8e-3, 0.0, vc) == 8e-3
