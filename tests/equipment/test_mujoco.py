"""MuJoCo backend: the MJCF model from Params is the rigid arm of viscoarm.dynamics.rigid.

Independent checks: mj_fullM against rigid.mass_matrix; the same voltage history drives
MuJoCo and SimulatedArm(n_modes=0) to the same motion; both against a tight solve_ivp reference of
rigid.forward_dynamics; a PD closed loop gives nearly the same RMSE on both.
"""
from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

pytest.importorskip("mujoco")

from viscoarm.dynamics import forward_dynamics, mass_matrix  # noqa: E402
from viscoarm.equipment import Equipment, angle_to_counts  # noqa: E402
from viscoarm.equipment import chain  # noqa: E402
from viscoarm.equipment.mujoco_backend import MujocoArm, build_model, full_mass_matrix, mjcf_xml  # noqa: E402
from viscoarm.equipment.simulated import SimulatedArm  # noqa: E402
from viscoarm.errors import ParameterError  # noqa: E402
from viscoarm.params import load_params  # noqa: E402

DT = 0.01
Q0 = (0.5236, 1.5708)


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


def _volt_history(n, seed=3):
    rng = np.random.default_rng(seed)
    # piecewise-constant random voltages, a few volts: crosses the dead zone and reverses
    return rng.uniform(-4.0, 4.0, size=(n, 2))


def _drive(dev, volts):
    dev.reset(q0=Q0, seed=0)
    states = []
    for k, v in enumerate(volts):
        dev.write(v)
        dev.wait_until((k + 1) * DT)
        states.append(dev.state.copy())
    return np.array(states)


def _reference(params, volts, q0=Q0):
    """solve_ivp DOP853 (rtol 1e-10) of M qdd + c = tau_m - B qd - Fc tanh(qd/vc), held tau_m."""
    x = np.array([q0[0], q0[1], 0.0, 0.0])
    out = []
    for k, v in enumerate(volts):
        _, tau_m, _ = chain.motor_torque(v, params.equipment)

        def f(_t, y, tau_m=tau_m):
            tau = tau_m - chain.friction(y[2:], params)
            return np.concatenate([y[2:], forward_dynamics(y[:2], y[2:], tau, params)])
        sol = solve_ivp(f, (k * DT, (k + 1) * DT), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize("tip_mass", [0.0, 0.01])
def test_mass_matrix_matches_rigid_model(params, tip_mass):
    p = params.replace(**{"arm.tip_mass": tip_mass})
    model, data = build_model(p)
    import mujoco
    for q in [(0.0, 0.0), (0.3, 1.2), (-1.0, -2.5), (2.0, np.pi)]:
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        M = full_mass_matrix(model, data)
        M_ref = mass_matrix(np.array(q), p)
        assert np.max(np.abs(M - M_ref)) < 1e-9
        assert np.max(np.abs(M - M_ref) / np.abs(M_ref).max()) < 1e-9


def test_implements_protocol_and_homes_counts(params):
    arm = MujocoArm(params.replace(**{"equipment.encoder_noise": (0.0, 0.0)}))
    assert isinstance(arm, Equipment)
    r = arm.reset(q0=Q0, seed=1)
    assert r.t == 0.0
    np.testing.assert_array_equal(r.counts, angle_to_counts(Q0, arm.counts_per_rev))
    np.testing.assert_allclose(r.info["q_true"], Q0)


def test_same_noise_stream_as_simulated_arm(params):
    """Same seed, same state -> same noisy counts (noise drawn in the same order)."""
    m, s = MujocoArm(params, seed=7), SimulatedArm(params, seed=7, n_modes=0)
    rm, rs = m.reset(q0=Q0), s.reset(q0=Q0)
    np.testing.assert_array_equal(rm.counts, rs.counts)
    for _ in range(5):
        np.testing.assert_array_equal(m.read().counts, s.read().counts)


def test_same_torques_same_motion_without_coulomb(params):
    """Viscous friction only: MuJoCo RK4 and SimulatedArm RK4 integrate the same ODE with the same
    steps, so they agree to round-off; both are within integration error of solve_ivp."""
    p = params.replace(**{"equipment.coulomb": (0.0, 0.0)})
    volts = _volt_history(200)
    xm = _drive(MujocoArm(p, timestep=1e-3), volts)
    xs = _drive(SimulatedArm(p, n_modes=0), volts)
    xr = _reference(p, volts)
    assert np.max(np.abs(xm - xs)) < 1e-9
    assert np.max(np.abs(xm[:, :2] - xr[:, :2])) < 1e-7
    assert np.max(np.abs(xs[:, :2] - xr[:, :2])) < 1e-7


def test_coulomb_passive_callback_is_the_same_ode(params):
    """With the Coulomb term inside mjcb_passive (every RK4 stage) MuJoCo matches SimulatedArm."""
    volts = _volt_history(100, seed=5)
    xm = _drive(MujocoArm(params, coulomb="passive"), volts)
    xs = _drive(SimulatedArm(params, n_modes=0), volts)
    assert np.max(np.abs(xm - xs)) < 1e-9
    import mujoco
    assert mujoco.get_mjcb_passive() is None       # the global callback is removed again


def test_coulomb_applied_within_integration_error(params):
    """Coulomb held over each MuJoCo step (qfrc_applied): first-order error in that term only;
    the motion stays close to the tight reference, and it converges as the step shrinks."""
    volts = _volt_history(100, seed=5)
    xr = _reference(params, volts)
    err = []
    for h in (1e-3, 2.5e-4):
        xm = _drive(MujocoArm(params, timestep=h), volts)
        err.append(np.max(np.abs(xm[:, :2] - xr[:, :2])))
    # SimulatedArm's own RK4 at 1 ms is not exact either: the smooth Coulomb term is stiff near
    # qd = 0 (v_c = 1e-3 rad/s); MuJoCo's error is of the same order
    err_sim = np.max(np.abs(_drive(SimulatedArm(params, n_modes=0), volts)[:, :2] - xr[:, :2]))
    assert err[0] < 3.0 * err_sim
    assert err[1] < 0.5 * err[0]


@pytest.mark.parametrize("kw, coulomb, rtol", [
    (dict(feedback="pd"), "applied", 0.05),
    (dict(feedforward="mechanical", k=0.5), "passive", 1e-9),
], ids=["pd", "viscoelastic+mechanical+operator"])
def test_closed_loop_same_rmse(params, kw, coulomb, rtol):
    """Any controller runs unchanged on MuJoCo. PD with the Coulomb term held per step: nearly
    the same RMSE. The operator loop amplifies any integration difference into encoder-count
    flips (10 % RMSE changes), so it is checked with the Coulomb term at every RK4 stage (the
    same ODE): the same run."""
    from viscoarm.control.system import make_controller
    from viscoarm.loop.reference import run_closed_loop
    from viscoarm.trajectories import default_trajectory

    traj = default_trajectory(params)
    rm = run_closed_loop(MujocoArm(params, coulomb=coulomb), make_controller(params, traj, **kw),
                         traj, seed=2)
    rs = run_closed_loop(SimulatedArm(params, n_modes=0), make_controller(params, traj, **kw),
                         traj, seed=2)
    e_m, e_s = rm.rmse(), rs.rmse()
    assert np.all(np.isfinite(e_m)) and np.all(e_m > 0)
    np.testing.assert_allclose(e_m, e_s, rtol=rtol)
    assert rm.meta["device"] == "MujocoArm"


def test_bad_options(params):
    with pytest.raises(ParameterError, match="integrator"):
        mjcf_xml(params, integrator="RK45")
    with pytest.raises(ParameterError, match="timestep"):
        MujocoArm(params, timestep=-1.0)
    with pytest.raises(ParameterError, match="coulomb"):
        MujocoArm(params, coulomb="lugre")
    with pytest.raises(ParameterError, match="q0"):
        MujocoArm(params).reset(q0=(0.0, np.nan))


def test_missing_mujoco_gives_clear_error(params, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ParameterError, match=r"viscoarm\[mujoco\]"):
        MujocoArm(params)
