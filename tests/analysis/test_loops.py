"""The paper's loops as python-control systems, held to the nonlinear simulation: the
closed-loop step response, the gain margin against the gain at which the simulated loop loses
stability, and the critical k against the operator design's own bisection."""
import math
import warnings

import numpy as np
import pytest

ct = pytest.importorskip("control")

from viscoarm.analysis import (analyze, critical_k, linear_equivalent, lqr_feedback, margins,
                               viscoelastic_loop)
from viscoarm.analysis.summary import bandwidth, flexible_modes, frequency_grid
from viscoarm.control.operators import CoprimeFactorisation
from viscoarm.control.system import default_feedback_gains, make_controller
from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.dynamics.nominal import nominal_model
from viscoarm.dynamics.rigid import forward_kinematics
from viscoarm.loop.engine import simulate
from viscoarm.params import load_params
from viscoarm.trajectories import Trajectory

P = load_params("paper")
Q0 = np.array([np.radians(30.0), np.radians(90.0)])


def _traj(p, q, n, step=None):
    """A set-point reference: rest at q, then (from tick 1) q + step [rad]; qd_ref = 0."""
    qq = np.tile(q, (n, 1))
    if step is not None:
        qq[1:] += step
    z = np.zeros((n, 2))
    return Trajectory(t=np.arange(n) * p.sample_time, q=qq, qd=z, qdd=z.copy(),
                      hand=forward_kinematics(qq, p), name="set-point")


CASES = [("paper", 0, None), ("paper", 1, None), ("paper", 0, 0.3), ("paper", 1, 0.3),
         ("flexible", 2, None), ("flexible", 2, 0.3)]


@pytest.mark.parametrize("preset,n_modes,k", CASES)
def test_closed_loop_step_matches_the_simulated_arm_within_2_percent(preset, n_modes, k):
    """control.step_response of the loop (a small reference step per joint) against the
    simulated closed loop with the dead zone, Coulomb friction and quantisation off."""
    p = load_params(preset)
    loop = viscoelastic_loop(p, Q0, n_modes=n_modes, k=k)
    n, a = 120, 0.005
    for j in range(2):
        step = np.zeros(2)
        step[j] = a
        tr = _traj(p, Q0, n, step)
        run = simulate(linear_equivalent(p), make_controller(p, tr, k=k), tr, n_modes=n_modes,
                       integrator="rk4")
        r = ct.step_response(loop.closed, timepts=np.arange(n) * p.sample_time,
                             input_indices=[j])
        ylin = a * r.outputs[:, 0, :].T                     # (n, 2), step at t = 0
        ylin = np.vstack([np.zeros((1, 2)), ylin[:-1]])     # the simulation steps at tick 1
        ysim = run.q_true - Q0
        peak = np.abs(ysim[:, j]).max()
        dev = np.abs(ysim - ylin).max() / peak
        assert dev < 0.02, (j, dev)


def _joint_margins(loop):
    return [margins(L) for L in loop.loop_at_a_time]


def _late_error(p, R, D, n_modes, g):
    """The largest angle error in the last 0.5 s of a 4 s hold started 2 mrad off, relative
    to the 2 mrad, with R and D scaled by g (the linear-equivalent arm, fused loop). A stable
    loop brings it below 1e-2 (the slowest pole, |z| = 0.96, alone gives 1e-7); an unstable
    one keeps it near 1 or above: the oscillation grows until the DA converter's +-10 V
    saturate it into a limit cycle."""
    tr = _traj(p, Q0, 400)
    ctrl = make_controller(p, tr, k=None, R=g * R, D=g * D)
    run = simulate(linear_equivalent(p), ctrl, tr, n_modes=n_modes, q0=Q0 + 0.002,
                   on_blowup="record")
    e = np.abs(run.q_true - Q0).max(axis=1)
    return e[-50:].max() / 0.002


@pytest.mark.parametrize("preset,n_modes", [("paper", 0), ("flexible", 2)])
def test_gain_margin_predicts_where_the_simulated_loop_loses_stability(preset, n_modes):
    """The gain margin (the smaller over the joints) of the viscoelastic loop predicts the
    factor on R and D at which the simulated closed loop goes unstable within 10 %: stable at
    0.9 x, unstable at 1.1 x (the flexible arm's elbow crosses -180 deg at the Nyquist
    frequency, where only the end point of the frequency grid sees it)."""
    p = load_params(preset)
    R, D = default_feedback_gains(p)
    loop = viscoelastic_loop(p, Q0, n_modes=n_modes)
    gm = min(m["gain_margin"] for m in _joint_margins(loop))
    assert 1.5 < gm < 50
    assert _late_error(p, R, D, n_modes, 0.9 * gm) < 1e-2
    assert _late_error(p, R, D, n_modes, 1.1 * gm) > 0.3


def test_margins_agree_with_control_margin_on_the_rigid_loop():
    """On the rigid arm python-control's margin() of the state-space loop directly gives the
    same margins as margins() (whose FRD route also holds when a mode decays within a tick)."""
    loop = viscoelastic_loop(P, Q0, n_modes=0)
    for L in loop.loop_at_a_time:
        with warnings.catch_warnings():             # its 'poly' method falls back to 'frd'
            warnings.simplefilter("ignore", UserWarning)
            gm, pm, wg, wp = ct.margin(L)
        m = margins(L)
        assert m["gain_margin"] == pytest.approx(gm, rel=1e-4)
        assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-4)
        assert m["phase_crossover_hz"] == pytest.approx(wg / (2 * math.pi), rel=1e-4)


def test_margins_with_a_stiff_mode_equal_the_rigid_ones():
    """The paper preset's mode (3.3 kHz with free joints) decays within a tick: the margins
    with it are the rigid arm's within 0.5 %."""
    rigid = _joint_margins(viscoelastic_loop(P, Q0, n_modes=0))
    flex = _joint_margins(viscoelastic_loop(P, Q0, n_modes=1))
    for a, b in zip(rigid, flex):
        assert b["gain_margin"] == pytest.approx(a["gain_margin"], rel=5e-3)
        assert b["phase_margin_deg"] == pytest.approx(a["phase_margin_deg"], rel=5e-3)


@pytest.mark.parametrize("fc", [10.0, 20.0, None])
def test_critical_k_from_the_gain_margin_agrees_with_the_bezout_bisection(fc):
    nm = nominal_model(P)
    ours = critical_k(P, fc_diff=fc)["k_crit"]
    ref = CoprimeFactorisation.critical_k(nm, P.sample_time, fc)
    assert ours == pytest.approx(ref, rel=0.01)
    assert ours == pytest.approx(ref, rel=1e-4)       # what it is in fact


def test_python_control_verbs_work_on_the_loops():
    loop = viscoelastic_loop(P, Q0, k=0.3)
    r = ct.step_response(loop.closed, timepts=np.arange(200) * P.sample_time)
    assert r.outputs.shape == (2, 4, 200)
    assert r.outputs[0, 0, -1] == pytest.approx(1.0, abs=0.02)     # follows a set-point
    resp = ct.frequency_response(loop.loop_at_a_time[0], frequency_grid(P.sample_time)[::50])
    assert np.all(np.isfinite(resp.magnitude))
    import matplotlib
    matplotlib.use("Agg")
    cp = ct.bode_plot(loop.loop_at_a_time, omega=frequency_grid(P.sample_time)[::20])
    assert cp.figure is not None
    # Nyquist criterion: closed-loop poles outside = encirclements + open-loop poles outside.
    # The integrator's pole sits on the unit circle (|z| = 1 +- 1e-15 as computed); python-
    # control counts it by the same |z| > 1 test, so the sum is 0 either way.
    for L in loop.loop_at_a_time:
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # a contour that does not close fails
            cnt = ct.nyquist_response(L)
        outside = int(np.sum(np.abs(L.poles()) > 1.0))
        assert cnt.count + outside == 0
    assert loop.stable()
    import matplotlib.pyplot as plt
    plt.close("all")


def test_bandwidth_is_where_the_complementary_sensitivity_drops_3_db():
    loop = viscoelastic_loop(P, Q0, n_modes=0)
    for j in range(2):
        T = loop.complementary[j, j]
        f = bandwidth(T)
        dc = abs(complex(np.squeeze(T(1.0))))
        mag = abs(complex(np.squeeze(T(np.exp(2j * math.pi * f * P.sample_time)))))
        level = dc * 10 ** (-3 / 20)            # -3 dB, python-control's convention
        assert mag == pytest.approx(level, rel=1e-9)
        w = np.linspace(1e-3, 2 * math.pi * f, 400)[:-1]
        assert np.all(np.abs(np.squeeze(T(np.exp(1j * w * P.sample_time)))) > level)


def test_flexible_modes_are_the_free_joint_frequencies():
    for preset in ("paper", "flexible"):
        p = load_params(preset)
        modes = flexible_modes(p, Q0)
        w = FlexibleModel(p).highest_frequency(theta2=Q0[1])
        assert len(modes) == p.arm.n_modes
        assert modes[-1]["frequency_hz"] * 2 * math.pi == pytest.approx(w, rel=0.01)


def test_analyze_reports_the_three_critical_ks_and_the_modes():
    res = analyze(load_params("flexible"))
    c = res["critical_k"]
    assert c["python_control"] == pytest.approx(c["bezout"], rel=0.01)
    assert 0 < c["proposed_loop_on_arm"] < 1
    assert res["loops"]["feedback"]["stable"] and res["loops"]["proposed"]["stable"]
    # the simultaneous gain limit is close to the smaller loop-at-a-time gain margin
    fb = res["loops"]["feedback"]
    gm = min(m["gain_margin"] for m in fb["joints"])
    assert fb["gain_limit"] == pytest.approx(gm, rel=0.05)
    m1 = res["flexible_modes"][0]
    assert not m1["decays_within_tick"] and 0 < m1["feedback_damping"] < 1
    paper = analyze(P, k=None)
    assert set(paper["loops"]) == {"feedback"}
    assert paper["flexible_modes"][0]["decays_within_tick"]


def test_lqr_design_is_the_dlqr_state_feedback_and_stays_stable_with_the_filter():
    fb = lqr_feedback(P, Q0)
    d = fb.design
    from viscoarm.analysis.linear import linearize
    from viscoarm.control.feedback import chain_gain
    sd = linearize(P, Q0, n_modes=0, discrete=True)
    G = np.diag(chain_gain(P))
    K = np.hstack([np.linalg.solve(G, fb.R), np.linalg.solve(G, fb.D)])
    assert np.allclose(K, np.hstack([d["K_V_per_rad"], d["K_V_s_per_rad"]]))
    Q = np.diag([1 / 0.01**2] * 2 + [1 / 0.1**2] * 2)
    Kref, _, _ = ct.dlqr(sd.A, sd.B, Q, np.eye(2))
    assert np.allclose(K, Kref, rtol=1e-10)
    # the state feedback is stable; with the 10 Hz velocity filter it did not see, too
    assert np.abs(np.linalg.eigvals(sd.A - sd.B @ K)).max() < 1.0
    loop = viscoelastic_loop(P, Q0, feedback=fb, n_modes=0)
    assert loop.stable()
    assert all(m["gain_margin"] > 2 and m["phase_margin_deg"] > 30 for m in _joint_margins(loop))


def test_lqr_runs_in_the_fused_loop_as_in_the_reference_engine():
    from viscoarm.trajectories import default_trajectory
    p = P.replace(**{"arm.n_modes": 0})
    tr = default_trajectory(p)
    ctrl = make_controller(p, tr, feedforward="mechanical", feedback=lqr_feedback(p, tr.q[0]),
                           k=0.3)
    fast = simulate(p, ctrl, tr, engine="fused")
    ref = simulate(p, ctrl, tr, engine="reference")
    assert np.abs(fast.q_true - ref.q_true).max() < 1e-9
    assert ctrl.label.startswith("lqr")


def test_analysis_loops_are_the_loops_analyze_analyses():
    """What the report's linear-analysis stage draws (built where the figures are drawn, while
    the analysis runs in a helper) is the loops analyze() analysed: the same systems."""
    import numpy as np
    from viscoarm.analysis.lqr import lqr_feedback
    from viscoarm.analysis.summary import analysis_loops, analyze
    from viscoarm.params import load_params
    p = load_params("paper")
    q0 = np.array([0.5, 1.4])
    for fb in (None, lqr_feedback(p, q0)):
        ref = analyze(p, posture=q0, k=0.3, feedback=fb, loops=True)["_loops"]
        got = analysis_loops(p, posture=q0, k=0.3, feedback=fb)
        assert list(got) == list(ref) == ["feedback", "proposed"]
        for name in ref:
            for a, b in zip(got[name].loop_at_a_time + [got[name].complementary],
                            ref[name].loop_at_a_time + [ref[name].complementary]):
                for m in "ABCD":
                    assert np.array_equal(getattr(a, m), getattr(b, m))
            assert got[name].dt == ref[name].dt
    assert list(analysis_loops(p, k=None)) == ["feedback"]
