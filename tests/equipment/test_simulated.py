"""The simulated equipment: energy balance, integrator order, backends, determinism, protocol."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.equipment import Equipment, angle_to_counts
from viscoarm.equipment import chain, kernels
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import ParameterError
from viscoarm.params import load_params

P = load_params("paper").replace(**{"equipment.integrator": "rk4"})   # the RK4 arm
F = load_params("flexible").replace(**{"equipment.integrator": "rk4"})
DT = 0.01


def _profile(t):
    """A smooth two-joint command [V] with velocity reversals."""
    return (3.0 * np.sin(2 * np.pi * 1.3 * t) + 0.5, 4.0 * np.cos(2 * np.pi * 0.9 * t))


def _simpson(h, n):
    w = np.ones(n + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w * h / 3.0


def energy_balance(params, n_modes, duration, substeps, q0=(0.5, 1.2), profile=_profile):
    """Drive the arm through the protocol and account for every joule.

    Each sample of ``DT`` is walked in ``substeps`` (even) internal steps by ``wait_until``; the
    powers are integrated with Simpson's rule over each sample (the motor torque is constant
    within a sample). Returns (dE, W_in, W_friction, W_modal, residual) [J].
    """
    arm = SimulatedArm(params, n_modes=n_modes)
    arm.reset(q0=q0)
    dof = arm.dof
    a, eq = params.arm, params.equipment
    B, Fc, vc = np.array([a.B1, a.B2]), np.array(eq.coulomb), eq.coulomb_velocity
    D = arm.model.damping()
    E0 = arm.energy()
    h = DT / substeps
    w = _simpson(h, substeps)
    W = np.zeros(3)
    for k in range(int(round(duration / DT))):
        arm.write(profile(k * DT))
        tau = arm.read().info["tau"]
        p = np.zeros((substeps + 1, 3))
        for i in range(substeps + 1):
            if i:
                arm.wait_until(k * DT + i * h)
            zd = arm.state[dof:]
            qd = zd[:2]
            p[i] = (tau @ qd, B @ qd**2 + Fc @ (np.tanh(qd / vc) * qd), zd @ D @ zd)
        W += w @ p
    dE = arm.energy() - E0
    return dE, W[0], W[1], W[2], dE - (W[0] - W[1] - W[2])


def _substeps(arm_h, factor=1):
    """Even number of steps per sample so that each step is at most the arm's own step."""
    n = int(np.ceil(DT / arm_h))
    return factor * (n + n % 2)


def test_energy_balance_rigid_with_friction():
    dE, w_in, w_f, w_d, res = energy_balance(P, 0, 0.6, 10)
    assert w_f > 0.05 * w_in and w_d == 0.0            # friction matters in this run
    assert abs(res) < 1e-7 * (abs(w_in) + w_f)


def test_energy_balance_flexible_with_friction_and_modal_damping():
    """Flexible preset, 2 modes, viscous + Coulomb + modal damping, at the arm's own step; the
    residual shrinks at the integrator's order when the step is halved."""
    h = SimulatedArm(F, n_modes=2).h_target
    n = _substeps(h)
    dE, w_in, w_f, w_d, res = energy_balance(F, 2, 0.3, n)
    assert w_d > 0
    scale = abs(w_in) + w_f + w_d
    assert abs(res) < 1e-6 * scale
    dE2, w_in2, w_f2, w_d2, res2 = energy_balance(F, 2, 0.3, 2 * n)
    assert abs(res2) < abs(res) / 8                      # 4th order: about 16x
    # the modal dissipation is really accounted for: without it the balance breaks
    assert abs(dE2 - (w_in2 - w_f2)) > 100 * abs(res2)


def test_energy_balance_paper_stiff_mode():
    """Paper preset (EI = 359 N m^2, 1 mode at up to 3.4 kHz with free joints), short span."""
    h = SimulatedArm(P, n_modes=1).h_target
    dE, w_in, w_f, w_d, res = energy_balance(P, 1, 0.04, _substeps(h))
    assert abs(res) < 1e-6 * (abs(w_in) + w_f + w_d)


def test_energy_balance_without_friction():
    p = F.replace(**{"arm.B1": 0.0, "arm.B2": 0.0, "equipment.coulomb": (0.0, 0.0)})
    h = SimulatedArm(p, n_modes=2).h_target
    dE, w_in, w_f, w_d, res = energy_balance(p, 2, 0.3, _substeps(h))
    assert w_f == 0.0 and w_d > 0
    assert abs(res) < 1e-6 * (abs(w_in) + w_d)


def _coast_drift(params, n_modes, ticks=30):
    """Drive the frictionless, undamped arm for 0.1 s, then coast with 0 V for ``ticks``
    samples; returns (largest relative change of kinetic + elastic energy while coasting,
    largest elastic share of the energy)."""
    arm = SimulatedArm(params, n_modes=n_modes)
    arm.reset(q0=(0.3, 1.0))
    for k in range(10):
        arm.write(_profile(k * DT))
        arm.wait_until((k + 1) * DT)
    arm.write([0.0, 0.0])
    E0 = arm.energy()
    assert E0 > 1e-4
    drift, elastic = 0.0, 0.0
    for k in range(10, 10 + ticks):
        arm.wait_until((k + 1) * DT)
        drift = max(drift, abs(arm.energy() - E0) / E0)
        elastic = max(elastic, arm.model.elastic_energy(arm.state[:arm.dof]) / E0)
    return drift, elastic


def test_energy_conserved_without_friction_damping_and_input():
    """With 0 V in, no friction and no modal damping, kinetic plus elastic energy is constant to
    the integrator's accuracy. Rigid: round-off. Flexible: RK4 damps a mode by about
    (omega h)^6 / 72 of its energy per step, so the drift falls like h^5 (32x per halving)."""
    free = {"arm.B1": 0.0, "arm.B2": 0.0, "arm.C1": 0.0, "equipment.coulomb": (0.0, 0.0)}
    drift, _ = _coast_drift(P.replace(**free), 0)
    assert drift < 1e-12
    d_default, elastic = _coast_drift(F.replace(**free), 2)
    assert elastic > 1e-3                                  # the modes really are moving
    assert d_default < 1e-3
    d_half, _ = _coast_drift(F.replace(**free, **{"equipment.mode_step_factor": 0.25}), 2)
    assert d_half < d_default / 16


def _reference_solution(model, fric, x0, tau, T):
    B, Fc, vc = fric[:2], fric[2:4], fric[4]
    dof = model.dof

    def rhs(_, x):
        zd = x[dof:]
        t = tau - B * zd[:2] - Fc * np.tanh(zd[:2] / vc)
        return np.concatenate([zd, model.forward(x[:dof], zd, t)])
    sol = solve_ivp(rhs, (0.0, T), x0, method="DOP853", rtol=1e-13, atol=1e-15)
    assert sol.success
    return sol.y[:, -1], sol.y


@pytest.mark.parametrize("params,n_modes,T", [(F, 2, 0.02), (P, 1, 0.002)],
                         ids=["flexible-2", "paper-1"])
def test_rk4_converges_at_fourth_order(params, n_modes, T):
    """kernels.rk4_advance against a tight DOP853 solution of FlexibleModel (viscous friction;
    Coulomb off, its tanh at 1e-3 rad/s is too sharp for an order test when a joint reverses)."""
    model = FlexibleModel(params, n_modes=n_modes)
    fric = np.array([params.arm.B1, params.arm.B2, 0.0, 0.0, params.equipment.coulomb_velocity])
    x0 = np.r_[0.3, 1.1, [2e-3, -3e-4][:n_modes], 2.0, -3.0, [0.05, -0.02][:n_modes]]
    tau = np.array([0.05, 0.004])
    ref, _ = _reference_solution(model, fric, x0, tau, T)
    w = model.highest_frequency()
    steps = [int(np.ceil(w * T / wh)) for wh in (0.25, 0.125, 0.0625, 0.03125)]
    errs = []
    for n in steps:
        x = kernels.rk4_advance(x0, tau, fric, model.pack(), T / n, n)
        errs.append(np.abs(x - ref).max() / np.abs(ref).max())
    order = np.log(np.array(errs[:-1]) / errs[1:]) / np.log(np.array(steps[1:]) / steps[:-1])
    assert np.all((order > 3.7) & (order < 4.6)), order
    assert errs[-1] < 1e-7


def _run(arm, ticks, q0=(0.5, 1.2)):
    first = arm.reset(q0=q0, seed=7)
    counts, states = [first.counts], []
    for k in range(ticks):
        arm.write(_profile(k * DT))
        arm.wait_until((k + 1) * DT)
        counts.append(arm.read().counts)
        states.append(arm.state)
    return np.array(counts), np.array(states)


@pytest.mark.parametrize("params,n_modes,ticks", [(P, 0, 100), (F, 2, 15), (P, 1, 2)],
                         ids=["rigid", "flexible-2", "paper-1"])
def test_compiled_equals_reference_backend(params, n_modes, ticks):
    c1, s1 = _run(SimulatedArm(params, n_modes=n_modes), ticks)
    c2, s2 = _run(SimulatedArm(params, n_modes=n_modes, backend="reference"), ticks)
    scale = np.abs(s2).max(axis=0)
    assert np.abs(s1 - s2).max(axis=0).max() / scale.max() < 1e-9
    assert np.all(np.abs(s1 - s2) <= 1e-9 * scale)        # per state component (rad, m, ...)
    np.testing.assert_array_equal(c1, c2)


@pytest.mark.parametrize("params,n_modes,ticks", [(P, 0, 50), (F, 2, 30), (P, 1, 50)],
                         ids=["rigid", "flexible-2", "paper-1"])
def test_ros2_compiled_equals_numpy_reference(params, n_modes, ticks):
    """equipment.integrator = "ros2": the numba kernel against the plain numpy ROS2
    (np.linalg.solve), and the step is max_step whatever the mode frequency."""
    p = params.replace(**{"equipment.integrator": "ros2"})
    arm = SimulatedArm(p, n_modes=n_modes)
    assert arm.integrator == "ros2" and arm.h_target == p.equipment.max_step
    c1, s1 = _run(arm, ticks)
    c2, s2 = _run(SimulatedArm(p, n_modes=n_modes, backend="reference"), ticks)
    rel = np.abs(s1 - s2) / np.abs(s2).max(axis=0)
    dof = arm.dof
    joints = np.r_[0:2, dof:dof + 2]
    # both take J by forward differences (d = 1e-7 (1 + |x|)) of their own derivative code, so
    # J differs at ~eps / 1e-7 = 1e-9 relative: the joints agree to 1e-9 (measured <= 2e-11),
    # the small mode coordinates, which that J steers, to 1e-7 (measured 1.4e-9 flexible-2,
    # 3.2e-9 paper-1; up to 2.2e-8 in neighbouring cases such as flexible with one mode)
    assert rel[:, joints].max() < 1e-9, rel.max(axis=0)
    assert rel.max() < 1e-7, rel.max(axis=0)
    np.testing.assert_array_equal(c1, c2)
    # the override wins over the parameters, and is checked
    assert SimulatedArm(p, n_modes=n_modes, integrator="rk4").h_target == \
        SimulatedArm(params, n_modes=n_modes).h_target
    with pytest.raises(ParameterError, match="integrator"):
        SimulatedArm(params, integrator="euler")


def test_ros2_follows_rk4_on_the_stiff_arm():
    """The paper arm with one mode, 0.3 s of a large open-loop command with reversals: ROS2
    against the resolved RK4 (430 substeps per tick). Measured: 1.6e-5 rad at 1 ms, 3.8e-6 at
    0.5 ms (second order, 4x); below that the step starts to resolve the 3.3 kHz mode and the
    error stops falling steadily (4.7e-6 at 0.25 ms, 1.0e-5 at 0.125 ms)."""
    _, s = _run(SimulatedArm(P, n_modes=1), 30)
    ref = s[:, :2]
    err = {}
    for h in (1e-3, 5e-4):
        arm = SimulatedArm(P.replace(**{"equipment.max_step": h}), n_modes=1, integrator="ros2")
        _, s = _run(arm, 30)
        err[h] = np.abs(s[:, :2] - ref).max()
    assert 0 < err[1e-3] < 3e-5, err
    assert err[5e-4] < err[1e-3] / 2.5, err


def test_same_seed_same_run_bit_for_bit_and_other_seed_other_noise():
    p = P.replace(**{"equipment.encoder_noise": (1.0, 1.0)})
    c1, s1 = _run(SimulatedArm(p, n_modes=0), 50)
    c2, s2 = _run(SimulatedArm(p, n_modes=0, seed=123), 50)     # reset(seed=7) wins
    assert np.array_equal(c1, c2) and np.array_equal(s1, s2)
    arm = SimulatedArm(p, n_modes=0)
    arm.reset(q0=(0.5, 1.2), seed=8)
    c3 = [arm.read().counts for _ in range(50)]
    arm.reset(q0=(0.5, 1.2), seed=7)
    c4 = [arm.read().counts for _ in range(50)]
    assert not np.array_equal(c3, c4)
    # noise only: both seeds see the same true angle; counts spread about it by ~1 count
    true = np.asarray((0.5, 1.2)) * np.array(p.equipment.encoder_counts) / (2 * np.pi)
    dev = np.array(c3 + c4) - true
    assert np.abs(dev).max() < 6 and 0.6 < dev.std() < 1.5


def test_protocol_and_reset():
    arm = SimulatedArm(P, n_modes=0)
    assert isinstance(arm, Equipment)
    assert arm.counts_per_rev == (16384, 4096)
    q0 = np.array([0.5236, 1.5708])
    r = arm.reset(q0=q0, seed=0)
    assert r.t == 0.0
    sigma = np.array(P.equipment.encoder_noise)                 # counts
    assert np.all(np.abs(r.counts - angle_to_counts(q0, arm.counts_per_rev)) <= 1 + 5 * sigma)
    arm_quiet = SimulatedArm(P.replace(**{"equipment.encoder_noise": (0.0, 0.0)}), n_modes=0)
    np.testing.assert_array_equal(arm_quiet.reset(q0=q0).counts,
                                  angle_to_counts(q0, arm.counts_per_rev))
    arm.write([2.0, 2.0])
    arm.wait_until(0.05)
    r = arm.read()
    assert r.t == 0.05 and set(r.info) >= {"q_true", "qd_true", "tau", "v_da", "modes"}
    arm.wait_until(0.04)                                      # the past: nothing happens
    assert arm.t == 0.05
    with pytest.raises(Exception, match="q0: expected 2 finite angles"):
        arm.reset(q0=[0.0, np.nan])
    with pytest.raises(Exception, match="backend: expected"):
        SimulatedArm(P, backend="fast")


def test_internal_step_resolves_the_stiffest_mode():
    for params, n in ((P, 1), (P, 2), (F, 2), (P, 0)):
        arm = SimulatedArm(params, n_modes=n)
        eq = params.equipment
        assert arm.h_target <= eq.max_step
        w = arm.model.highest_frequency()
        assert w * arm.h_target <= eq.mode_step_factor * (1 + 1e-12)
    # and the step actually taken within a sample is never longer
    arm = SimulatedArm(P, n_modes=1)
    nsub = int(np.ceil(DT / arm.h_target - 1e-9))
    assert DT / nsub <= arm.h_target


def test_friction_of_reference_backend_is_the_chain():
    """The reference derivative uses chain.friction: at one state its joint accelerations equal
    FlexibleModel.forward with tau - friction."""
    arm = SimulatedArm(F, n_modes=2, backend="reference")
    arm.write([3.0, -2.0])
    x = np.array([0.2, 0.8, 1e-3, 1e-4, 0.3, -0.4, 0.1, 0.0])
    d = arm._deriv_reference(x)
    tau = arm.tau_m - chain.friction(x[4:6], F)
    np.testing.assert_allclose(d[4:], arm.model.forward(x[:4], x[4:], tau), rtol=1e-15)
