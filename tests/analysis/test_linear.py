"""The linear model against the nonlinear arm: a finite-difference Jacobian of the assumed-mode
dynamics, and the small-signal step response of the simulated arm with the dead zone, Coulomb
friction and quantisation switched off."""
import numpy as np
import pytest

ct = pytest.importorskip("control")

from viscoarm.analysis import linear_equivalent, linearize, small_signal_gain
from viscoarm.analysis.linear import linear_matrices
from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import ParameterError
from viscoarm.params import load_params

P = load_params("paper")
Q0 = np.array([np.radians(30.0), np.radians(90.0)])


def _deriv(model, params, x, v):
    """dx/dt of the arm with viscous friction only and the chain's small-signal gain."""
    dof = model.dof
    z, zd = x[:dof], x[dof:]
    tau = small_signal_gain(params) * v - np.array([params.arm.B1, params.arm.B2]) * zd[:2]
    return np.concatenate([zd, model.forward(z, zd, tau)])


@pytest.mark.parametrize("preset,n_modes", [("paper", 0), ("paper", 1), ("flexible", 2)])
def test_matrices_are_the_jacobian_of_the_nonlinear_dynamics(preset, n_modes):
    p = load_params(preset)
    A, B, C, D = linear_matrices(p, Q0, n_modes=n_modes)
    model = FlexibleModel(p, n_modes)
    x0 = np.zeros(2 * model.dof)
    x0[:2] = Q0
    Afd = np.zeros_like(A)
    for j in range(A.shape[0]):              # central differences, relative step
        h = 1e-6 * max(1.0, abs(x0[j])) if j < 2 else 1e-9
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        Afd[:, j] = (_deriv(model, p, xp, np.zeros(2)) - _deriv(model, p, xm, np.zeros(2))) / (2 * h)
    Bfd = np.stack([(_deriv(model, p, x0, np.eye(2)[i]) - _deriv(model, p, x0, -np.eye(2)[i])) / 2
                    for i in range(2)], 1)
    assert np.allclose(A, Afd, rtol=1e-5, atol=1e-6 * np.abs(A).max())
    assert np.allclose(B, Bfd, rtol=1e-9, atol=1e-12 * np.abs(B).max())
    assert C.shape == (2, A.shape[0]) and np.all(D == 0)


def test_state_space_objects_names_and_sampling():
    sys = linearize(P, Q0)                      # the preset's one mode
    assert (sys.ninputs, sys.noutputs, sys.nstates) == (2, 2, 6)
    assert sys.input_labels == ["v1", "v2"] and sys.output_labels == ["theta1", "theta2"]
    assert sys.state_labels[:3] == ["theta1", "theta2", "delta1"]
    assert sys.isctime()
    sd = linearize(P, Q0, discrete=True)
    assert sd.dt == P.sample_time
    # the rigid arm has a double integrator per joint: two poles at s = 0 (z = 1)
    rigid = linearize(P, Q0, n_modes=0)
    assert np.sum(np.abs(np.linalg.eigvals(rigid.A)) < 1e-12) == 2


def test_posture_is_validated():
    for bad in ((1.0,), (1.0, np.nan), "x", (1, 2, 3)):
        with pytest.raises(ParameterError, match="posture"):
            linearize(P, bad)


@pytest.mark.parametrize("preset,n_modes", [("paper", 0), ("paper", 1), ("flexible", 2)])
def test_open_loop_step_matches_the_simulated_arm_within_2_percent(preset, n_modes):
    """A small held voltage step from rest: the sampled linear model against SimulatedArm with
    the parts the model leaves out switched off (max deviation over the response / its peak)."""
    p = load_params(preset)
    sd = linearize(p, Q0, n_modes=n_modes, discrete=True)
    arm = SimulatedArm(linear_equivalent(p), n_modes=n_modes)
    arm.reset(q0=Q0)
    v = np.array([0.01, -0.004])               # V: about 3 and 2 mrad over 0.4 s
    n = 40
    y = []
    for k in range(n):
        arm.write(v)
        arm.wait_until((k + 1) * p.sample_time)
        y.append(arm.read().info["q_true"] - Q0)
    y = np.array(y)
    r = ct.forced_response(sd, np.arange(n + 1) * p.sample_time, np.tile(v[:, None], (1, n + 1)))
    ylin = r.outputs[:, 1:].T
    for j in range(2):
        dev = np.abs(y[:, j] - ylin[:, j]).max() / np.abs(y[:, j]).max()
        assert dev < 0.02, (j, dev)
        assert dev < 2e-3, (j, dev)              # what it is in fact: the nonlinearity is small


def test_linear_equivalent_switches_off_only_what_the_model_leaves_out():
    pe = linear_equivalent(P)
    eq = pe.equipment
    assert eq.deadzone_right == (0.0, 0.0) and eq.deadzone_left == (0.0, 0.0)
    assert eq.coulomb == (0.0, 0.0) and eq.encoder_noise == (0.0, 0.0)
    assert 2.0 * eq.da_range / 2**eq.da_bits < 1e-10
    assert pe.arm == P.arm and eq.Kt == P.equipment.Kt and eq.servo_gain == P.equipment.servo_gain
