"""RunSpec.execute: the fused fast path equals the reference path (runner + SimulatedArm)."""
import numpy as np
import pytest

from viscoarm.studies.spec import RunSpec, execute, scale_inertia
from viscoarm.trajectories import default_trajectory
from viscoarm.dynamics import mass_matrix
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def setup():
    p = load_params("paper")
    return p, default_trajectory(p)


@pytest.mark.parametrize("ff,k,mismatch", [("none", None, 1.0), ("mechanical", 0.3, 1.3)])
def test_fast_equals_reference(setup, ff, k, mismatch):
    p, traj = setup
    spec = RunSpec(params=p, traj=traj, feedforward=ff, k=k, seed=7, n_modes=0,
                   plant_params=scale_inertia(p, mismatch))
    fast, ref = execute(spec, fast=True), execute(spec, fast=False)
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(fast.volts, ref.volts, atol=1e-9)
    np.testing.assert_allclose(fast.rmse(), ref.rmse(), atol=1e-12)


def test_scale_inertia_scales_mass_matrix_exactly(setup):
    p, _ = setup
    q = np.array([[0.3, 1.2], [-0.5, 0.1]])
    np.testing.assert_allclose(mass_matrix(q, scale_inertia(p, 1.3)), 1.3 * mass_matrix(q, p),
                               rtol=1e-12)


#: Explicit gains unlike the default ones (about [[0.49, 0.093], [0.093, 0.117]] N m/rad and
#: [[0.076, 0.014], [0.014, 0.017]] N m s/rad): stiffer, with a different coupling.
R_USER = np.array([[0.9, -0.05], [-0.05, 0.25]])
D_USER = np.array([[0.12, 0.0], [0.0, 0.03]])


@pytest.mark.parametrize("feedback,k", [("viscoelastic", 0.3), ("pd", None)])
def test_fast_equals_reference_with_explicit_gains(setup, feedback, k):
    p, traj = setup
    spec = RunSpec(params=p, traj=traj, feedforward="mechanical", feedback=feedback, k=k,
                   seed=3, n_modes=0, R=R_USER, D=D_USER)
    fast, ref = execute(spec, fast=True), execute(spec, fast=False)
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(fast.volts, ref.volts, atol=1e-9)
    default = execute(spec.replace(R=None, D=None))
    # the gains reach the loop: a clearly different run (not a numerical wobble)
    assert np.max(np.abs(fast.volts - default.volts)) > 1e-3


def test_explicit_default_gains_equal_none(setup):
    from viscoarm.human import default_gains
    p, traj = setup
    R, D = default_gains(p)
    spec = RunSpec(params=p, traj=traj, feedforward="none", k=0.3, seed=5, n_modes=0)
    a, b = execute(spec), execute(spec.replace(R=R, D=D))
    np.testing.assert_array_equal(a.volts, b.volts)


def test_integrator_choice_reaches_both_paths(setup):
    """ROS2 from the spec or from the plant's equipment.integrator: the fused loop equals the
    reference path (runner + SimulatedArm with ROS2), and is close to RK4 in RMSE."""
    p, traj = setup
    short = default_trajectory(p, t_hold_before=0.1, t_move=0.4, t_hold_after=0.2)
    spec = RunSpec(params=p, traj=short, feedforward="mechanical", seed=2, n_modes=1,
                   integrator="ros2")
    run = execute(spec)
    assert run.meta["engine"] == "fastloop (ros2)"
    ref = execute(spec, fast=False)
    np.testing.assert_allclose(run.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(run.q_true, ref.q_true, atol=1e-9)
    np.testing.assert_allclose(run.volts, ref.volts, atol=1e-9)
    by_params = spec.replace(integrator=None,
                             params=p.replace(**{"equipment.integrator": "ros2"}))
    np.testing.assert_array_equal(execute(by_params).q_true, run.q_true)
    rk4 = execute(spec.replace(integrator="rk4"))
    assert rk4.meta["engine"] == "fastloop (rk4)"
    # the record names what ran, also when the spec overrides the plant's setting
    over = execute(by_params.replace(integrator="rk4"), fast=False)
    assert over.meta["integrator"] == "rk4" and run.meta["integrator"] == "ros2"
    np.testing.assert_allclose(over.q_true, rk4.q_true, atol=1e-9)
    np.testing.assert_allclose(run.rmse(), rk4.rmse(), rtol=0.1)
