"""The fused compiled closed loop equals the plain reference path (runner + ControlSystem +
SimulatedArm) to 1e-9, run for run; its batch entry equals its single runs; the ROS2 option is
second order and close to the RK4 reference; the EXP4 option equals the reference engine too."""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.control.feedback import PDFeedback
from viscoarm.control.system import ControlSystem, make_controller
from viscoarm.control.velocity import VelocityEstimator
from viscoarm.equipment import chain
from viscoarm.equipment.kernels import rk4_advance
from viscoarm.equipment.ros2 import ros2_advance
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import ParameterError
from viscoarm.loop import _kernel as K
from viscoarm.loop.reference import run_closed_loop
from viscoarm.loop.fused import fast_run, fast_run_many, pack_plant
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params

TOL = 1e-9


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def traj(params):
    return default_trajectory(params)


@pytest.fixture(scope="module")
def short(params):
    return default_trajectory(params, t_hold_before=0.2, t_move=0.5, t_hold_after=0.3)


def _assert_same_run(ref, fast):
    for name in ("t", "ref", "ref_qd", "q", "q_true", "qd_est", "volts", "tau", "hand",
                 "hand_ref"):
        a, b = getattr(ref, name), getattr(fast, name)
        assert a.shape == b.shape, name
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        assert np.nanmax(np.abs(a - b)) <= TOL, name
    assert set(ref.parts) == set(fast.parts)
    for k in ref.parts:
        assert np.max(np.abs(ref.parts[k] - fast.parts[k])) <= TOL, k
    np.testing.assert_array_equal(ref.status, fast.status)
    np.testing.assert_allclose(ref.rmse(), fast.rmse(), rtol=0, atol=TOL)


def _both(params, traj, seed=3, n_modes=0, **kw):
    ref = run_closed_loop(SimulatedArm(params, n_modes=n_modes), make_controller(params, traj, **kw),
                          traj, seed=seed)
    fast = fast_run(params, make_controller(params, traj, **kw), traj, seed=seed, n_modes=n_modes)
    return ref, fast


@pytest.mark.parametrize("kw", [
    dict(feedback="pd"),
    dict(),
    dict(feedforward="mechanical"),
    dict(k=0.5),
    dict(k=0.5, structure="observer"),
    dict(k=0.3, structure="both", feedforward="mechanical"),
], ids=["pd", "viscoelastic", "mechanical", "coprime", "observer", "both"])
def test_rigid_equals_reference(params, traj, kw):
    ref, fast = _both(params, traj, **kw)
    _assert_same_run(ref, fast)
    assert ref.meta["label"] == fast.meta["label"]
    assert ref.meta["controller"] == fast.meta["controller"]


def test_saturation_and_limits_equal_reference(params, short):
    """Stiff gains drive the DA range and the current limit: status flags and clipping match."""
    kw = dict(R=np.diag([40.0, 6.0]), D=np.diag([0.8, 0.1]), k=0.5, volt_limit=12.0)
    p = params.replace(**{"equipment.encoder_noise": (0.4, 0.4)})
    ref, fast = _both(p, short, seed=11, **kw)
    assert np.any(ref.status & 1) and np.any(ref.status & 2)      # both limits were hit
    _assert_same_run(ref, fast)


@pytest.mark.parametrize("integrator", ["exp4", "rk4"])
def test_flexible_equals_reference(params, short, integrator):
    """The flexible arm with the default integrator (exp4) and with the reference RK4."""
    p = params.replace(**{"equipment.integrator": integrator})
    ref, fast = _both(p, short, seed=5, n_modes=1, k=0.5, feedforward="mechanical")
    _assert_same_run(ref, fast)
    assert fast.meta["engine"] == f"fastloop ({integrator})"


def test_svr_feedforward_equals_reference(params, short):
    from viscoarm.learning.feedforward import SVRFeedforwardController
    from viscoarm.learning.svr import SVRFeedforward, from_dataset
    from viscoarm.learning.synthetic import synthetic_dataset

    X, y = from_dataset(synthetic_dataset(200, seed=1))
    ff = SVRFeedforwardController(SVRFeedforward(C=0.1).fit(X, y))
    ref = run_closed_loop(SimulatedArm(params, n_modes=0),
                          make_controller(params, short, feedforward=ff, k=0.4), short, seed=2)
    fast = fast_run(params, make_controller(params, short, feedforward=ff, k=0.4), short, seed=2,
                    n_modes=0)
    _assert_same_run(ref, fast)
    assert np.max(np.abs(fast.parts["feedforward"])) > 0.1


def test_plant_differs_from_controller_model(params, short):
    """The controller keeps its own (nominal) params; the plant is another parameter set."""
    plant = params.replace(**{"arm.m_e": 0.16, "equipment.servo_gain": (0.09, 0.11),
                              "equipment.deadzone_right": (0.25, 0.15)})
    ref = run_closed_loop(SimulatedArm(plant, n_modes=0), make_controller(params, short, k=0.5),
                          short, seed=4)
    fast = fast_run(plant, make_controller(params, short, k=0.5), short, seed=4, n_modes=0)
    _assert_same_run(ref, fast)


def test_rigid_scalar_rk4_is_bitwise_the_array_kernel(params):
    arm = SimulatedArm(params, n_modes=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)])
        tau = rng.uniform(-0.05, 0.05, 2)
        y = x.copy()
        K._rk4_rigid_inplace(y, tau, arm._fric, arm._consts, 1e-3, 10)
        np.testing.assert_array_equal(y, rk4_advance(x, tau, arm._fric, arm._consts, 1e-3, 10))


def test_flexible_scalar_rk4_and_derivative_are_bitwise_the_array_kernel(params):
    from viscoarm.equipment.kernels import _deriv_into
    rng = np.random.default_rng(1)
    for n_modes in (0, 1):
        arm = SimulatedArm(params, n_modes=n_modes)
        m = 2 * arm.dof
        for _ in range(20):
            x = rng.uniform(-2, 2, m)
            x[2:arm.dof] *= 1e-6                   # tip deflections [m]
            x[arm.dof + 2:] *= 1e-3
            tau = rng.uniform(-0.05, 0.05, 2)
            work = (np.zeros((arm.dof, arm.dof)), np.zeros(arm.dof), np.zeros((arm.dof, arm.dof)),
                    np.zeros(arm.dof))
            b = np.empty(m)
            _deriv_into(x, tau, arm._fric, arm._consts, arm.dof, b, *work)
            if n_modes == 0:
                y = x.copy()
                K._rk4_rigid_inplace(y, tau, arm._fric, arm._consts, 1e-3, 10)
                np.testing.assert_array_equal(
                    y, rk4_advance(x, tau, arm._fric, arm._consts, 1e-3, 10))
            if n_modes == 1:
                np.testing.assert_array_equal(
                    K._flex1_accel_f(x[1], x[2], x[3], x[4], x[5], tau[0], tau[1], arm._fric,
                                     arm._consts), b[3:])
                y = x.copy()
                assert K._rk4_flex1_inplace(y, tau, arm._fric, arm._consts, 2e-5, 50)
                np.testing.assert_array_equal(
                    y, rk4_advance(x, tau, arm._fric, arm._consts, 2e-5, 50))


def test_predrawn_noise_is_the_simulated_arm_stream(params):
    pl = pack_plant(params, n_modes=0)
    arm = SimulatedArm(params, n_modes=0)
    arm.reset(q0=(0.0, 0.0), seed=9)   # reset reads once
    rng = np.random.default_rng(9)
    expected = rng.standard_normal((6, 2)) * np.asarray(params.equipment.encoder_noise)
    np.testing.assert_array_equal(pl.noise(9, 5), expected)


def test_write_kernel_matches_chain(params):
    eqp = pack_plant(params, n_modes=0).eqp
    tau = np.zeros(2)
    for v in ([0.1, -0.1], [0.25, -0.3], [3.0, -4.0], [12.0, -50.0], [np.nan, np.inf],
              [0.2, -0.2], [-9.99, 9.99]):
        st = K._write(v[0], v[1], eqp, tau)
        _, t_ref, lim = chain.motor_torque(np.array(v), params.equipment)
        np.testing.assert_array_equal(tau, t_ref)
        v = np.array(v)
        exp = (1 if np.any(lim) else 0) | (2 if np.any(~np.isfinite(v) | (np.abs(v) > 10)) else 0)
        assert st == exp


def test_many_equals_single_runs(params, short):
    cs = make_controller(params, short, feedforward="mechanical", k=0.5)
    plants = [params, params.replace(**{"arm.m_e": 0.15}),
              params.replace(**{"equipment.coulomb": (4e-3, 1e-4)})]
    seeds = [1, 2, 3]
    many = fast_run_many(plants, cs, short, seeds, n_modes=0)
    for i, (p, s) in enumerate(zip(plants, seeds)):
        run = fast_run(p, cs, short, seed=s, n_modes=0, describe=False)
        np.testing.assert_allclose(many.rmse[i], run.rmse(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(many.max_error[i], np.max(np.abs(run.error), axis=0), atol=0)
        assert many.saturated[i] == np.mean(run.status != 0)
    np.testing.assert_array_equal(many.outcome, 0)


def test_many_flags_failures(params, short):
    cs = make_controller(params, short)
    unstable = params.replace(**{"equipment.mode_step_factor": 10.0,   # RK4 at omega h ~ 20
                                 "equipment.integrator": "rk4"})
    m = fast_run_many([params, unstable], cs, short, [0, 1], n_modes=1)
    assert m.outcome.tolist() == [0, 1] and np.isnan(m.rmse[1]).all()
    run = fast_run(unstable, cs, short, n_modes=1)
    assert run.faults and run.faults[0]["kind"] == "state blow-up"
    assert fast_run_many([params], cs, short, [0], divergence=1e-3).outcome.tolist() == [2]
    narrow = params.replace(**{"arm.q_max": (0.6, 2.6)})       # the reach ends at 0.73 rad
    m = fast_run_many([params], make_controller(narrow, short), short, [0])
    assert m.outcome.tolist() == [3]


def test_ros2_is_second_order(params):
    """Rigid arm without Coulomb (smooth): halving h divides the ROS2 error by about 4."""
    p = params.replace(**{"equipment.coulomb": (0.0, 0.0)})
    pl = pack_plant(p, n_modes=0)
    x = np.array([0.5, 1.5, 0.3, -0.8])
    tau = np.array([0.02, -0.002])
    exact = rk4_advance(x, tau, pl.fric, pl.consts, 0.1 / 2000, 2000)
    errs = [np.max(np.abs(ros2_advance(x, tau, pl.fric, pl.fric_j, pl.consts, 0.1 / n, n)
                          - exact)) for n in (20, 40, 80)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


@pytest.mark.parametrize("coulomb_in_jacobian", [False, True])
def test_scalar_ros2_kernel_equals_the_array_kernel(params, coulomb_in_jacobian):
    """The one-mode ROS2 kernel (3x3 reduced solve, scalar code) against the generic one
    (6x6 LU of W with every column of J by finite differences): the same method, so the same
    state up to rounding, over states from rest to fast motion and mode deflection."""
    pl = pack_plant(params, n_modes=1)
    fj = pl.fric if coulomb_in_jacobian else pl.fric_j
    rng = np.random.default_rng(3)
    worst = {}
    for _ in range(20):
        x = np.array([0.5, 1.5, 2e-4, 0.3, -0.8, 0.05]) * rng.uniform(-1.5, 1.5, 6)
        tau = rng.normal(0.0, 0.02, 2)
        for h, n in ((1e-3, 10), (2.5e-4, 4), (1e-2, 1)):
            a = ros2_advance(x, tau, pl.fric, fj, pl.consts, h, n)
            b = K.ros2_flex1_advance(x, tau, pl.fric, fj, pl.consts, h, n)
            worst[h] = max(worst.get(h, 0.0), np.max(np.abs(a - b) / (1.0 + np.abs(a))))
    # the generic kernel's finite-difference kinematic rows (1 +- ~1e-9) are the difference; it
    # grows with h: ~2e-12 at the loop's 1 ms step, ~2e-9 for one 10 ms step
    assert worst[1e-3] < 1e-10 and worst[2.5e-4] < 1e-10, worst
    assert worst[1e-2] < 1e-8, worst


def test_ros2_close_to_rk4_on_the_flexible_arm(params, short):
    cs = make_controller(params, short, feedforward="mechanical")
    ref = fast_run(params, cs, short, seed=1, n_modes=1, describe=False, integrator="rk4")
    err = {}
    for h in (2e-3, 5e-4):
        f = fast_run(params, cs, short, seed=1, n_modes=1, integrator="ros2", implicit_step=h,
                     describe=False)
        err[h] = np.max(np.abs(f.q_true - ref.q_true))
    assert err[5e-4] < err[2e-3]
    assert err[5e-4] < 5e-6                        # 1 % of an encoder count (3.8e-4 rad)
    np.testing.assert_allclose(f.rmse(), ref.rmse(), rtol=2e-3)


def test_unsupported_controllers_and_options(params, short):
    class OwnFeedback:
        def torque(self, e, ed):
            return e

    cs = ControlSystem(params, short, feedback=OwnFeedback(), feedforward=make_controller(
        params, short).feedforward)
    with pytest.raises(ParameterError, match="feedback"):
        fast_run(params, cs, short)
    with pytest.raises(ParameterError, match="controller"):
        fast_run(params, object(), short)
    ok = ControlSystem(params, short, feedback=PDFeedback([1, 1], [0.1, 0.1]),
                       feedforward=cs.feedforward, velocity=VelocityEstimator(0.01))
    with pytest.raises(ParameterError, match="integrator"):
        fast_run(params, ok, short, integrator="euler")
    with pytest.raises(ParameterError, match="implicit_step"):
        fast_run(params, ok, short, integrator="ros2", implicit_step=-1.0)
    with pytest.raises(ParameterError, match="seeds"):
        fast_run_many([params], ok, short, [1, 2])
    with pytest.raises(ParameterError, match="modes"):
        fast_run_many([params, params.replace(**{"arm.n_modes": 0})], ok, short, [1, 2])


@pytest.mark.parametrize("preset,n_modes", [("paper", 1), ("flexible", 2)])
def test_exp4_equals_the_reference_engine(preset, n_modes, short):
    """EXP4 through viscoarm.simulate: the fused loop against the runner driving SimulatedArm
    (which takes the same compiled kernel, scalar for one mode, generic for more)."""
    import viscoarm as va
    p = load_params(preset)
    kw = dict(k=0.5, feedforward="mechanical")
    runs = [va.simulate(p, make_controller(p, short, **kw), short, seed=5, n_modes=n_modes,
                        integrator="exp4", engine=engine) for engine in ("reference", "fused")]
    _assert_same_run(*runs)
    assert runs[1].meta["engine"] == "fastloop (exp4)" and runs[1].meta["integrator"] == "exp4"


def test_exp4_many_equals_single_runs_and_rigid_exp4_is_rk4(params, short):
    cs = make_controller(params, short, feedforward="mechanical", k=0.5)
    plants = [params, params.replace(**{"arm.m_e": 0.15}),
              params.replace(**{"equipment.coulomb": (4e-3, 1e-4)})]
    many = fast_run_many(plants, cs, short, [1, 2, 3], n_modes=1, integrator="exp4")
    for i, (p, s) in enumerate(zip(plants, [1, 2, 3])):
        run = fast_run(p, cs, short, seed=s, n_modes=1, integrator="exp4", describe=False)
        np.testing.assert_allclose(many.rmse[i], run.rmse(), rtol=0, atol=1e-12)
    rigid = [fast_run(params, cs, short, seed=1, n_modes=0, integrator=i, describe=False)
             for i in ("exp4", "rk4")]
    np.testing.assert_array_equal(rigid[0].q_true, rigid[1].q_true)
