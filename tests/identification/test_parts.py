"""The identification's parts against independent truth: the rigid and flexible models, the
mapping back to a preset, the encoder-noise estimator, the excitation's limits, the free run,
and the refusal of logs that cannot identify anything."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.dynamics.modes import modal_data
from viscoarm.dynamics.rigid import inverse_dynamics, mass_matrix
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import InputFileError, ParameterError
from viscoarm.identification.excitation import (MARGIN, SPEED_FRACTION, VOLTAGE_FRACTION,
                                                design_excitation)
from viscoarm.identification.flexible import (_lti_response, flexible_torque, modal_response,
                                              with_stiffness)
from viscoarm.identification.identify import identify_records
from viscoarm.identification.mapping import params_from_model
from viscoarm.identification.noise import estimate_encoder_noise, quantised_gaussian_mle
from viscoarm.identification.regressor import (VoltageModel, base_inertias, chain_gains,
                                               regressors)
from viscoarm.identification.signals import Record
from viscoarm.identification.validation import free_run, validate

from identification_arms import KINDS, P, hidden_arm

RNG = np.random.default_rng(5)


def _states(n=50):
    q = RNG.uniform(-2.5, 2.5, (n, 2))
    return q, RNG.normal(0, 2, (n, 2)), RNG.normal(0, 20, (n, 2))


@pytest.mark.parametrize("kind", KINDS)
def test_the_regressor_times_the_truth_is_the_rigid_inverse_dynamics(kind):
    """g dz = M qdd + c + B qd + Fc sgn(qd): the voltage-level rows of any arm equal its
    inverse dynamics (viscoarm.dynamics.rigid) plus friction, divided by the chain gain."""
    H = hidden_arm(kind)
    q, qd, qdd = _states()
    Y1, Y2 = regressors(q, qd, qdd, np.sign(qd))
    m = VoltageModel.from_params(H)
    g = chain_gains(H)
    tau = (inverse_dynamics(q, qd, qdd, H) + np.array([H.arm.B1, H.arm.B2]) * qd
           + np.asarray(H.equipment.coulomb) * np.sign(qd))
    np.testing.assert_allclose(Y1 @ m.theta1 * g[0], tau[:, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Y2 @ m.theta2 * g[1], tau[:, 1], rtol=1e-12, atol=1e-15)
    Mv = m.voltage_mass_matrix(q[:, 1])
    np.testing.assert_allclose(Mv, mass_matrix(q, H) / g[None, :, None], rtol=1e-12)


def test_three_base_inertias_and_the_gain_ratio_are_all_that_the_voltages_fix():
    """Scaling every inertia and both gains by one factor changes no voltage-level quantity;
    changing one gain does."""
    H = hidden_arm("heavy")
    s = 1.37
    scaled = H.replace(**{"arm.rho1": s * H.arm.rho1, "arm.rho2": s * H.arm.rho2,
                          "arm.m_e": s * H.arm.m_e, "arm.I_s": s * H.arm.I_s,
                          "arm.I_e": s * H.arm.I_e, "arm.J_m": s * H.arm.J_m,
                          "arm.J_L": s * H.arm.J_L, "arm.tip_mass": s * H.arm.tip_mass,
                          "arm.B1": s * H.arm.B1, "arm.B2": s * H.arm.B2,
                          "equipment.coulomb": tuple(s * np.asarray(H.equipment.coulomb)),
                          "equipment.servo_gain": tuple(s * np.asarray(H.equipment.servo_gain))})
    a, b = VoltageModel.from_params(H), VoltageModel.from_params(scaled)
    np.testing.assert_allclose(a.p, b.p, rtol=1e-12)
    assert base_inertias(scaled) == pytest.approx(s * base_inertias(H))
    other = H.replace(**{"equipment.servo_gain": (0.12, 0.1)})
    assert not np.allclose(VoltageModel.from_params(other).p, a.p)


@pytest.mark.parametrize("kind", KINDS)
def test_the_mapping_back_to_a_preset_keeps_every_voltage_level_quantity(kind):
    """params_from_model(paper, truth) is a preset with joint 1's chain gain of the paper and
    exactly the hidden arm's voltage-level model (the scale is the only thing it changes)."""
    H = hidden_arm(kind)
    m = VoltageModel.from_params(H)
    p = params_from_model(P, m, encoder_noise=(0.3, 0.4))
    back = VoltageModel.from_params(p)
    np.testing.assert_allclose(back.p, m.p, rtol=1e-9)
    np.testing.assert_allclose(back.breaks, m.breaks, rtol=1e-12)
    assert chain_gains(p)[0] == pytest.approx(chain_gains(P)[0])
    # the saturation voltage of the amplifiers is the paper's
    sat = np.asarray(p.equipment.current_limit) / np.asarray(p.equipment.servo_gain)
    np.testing.assert_allclose(sat, np.asarray(P.equipment.current_limit)
                               / np.asarray(P.equipment.servo_gain), rtol=1e-12)
    assert p.equipment.encoder_noise == (0.3, 0.4)


def test_flexible_torque_is_the_assumed_mode_models_inverse_dynamics():
    """The vectorised joint torques of identification.flexible against the reference
    FlexibleModel.inverse (dynamics.flexible) at random states, one and two modes."""
    for n_modes in (1, 2):
        H = hidden_arm("soft").replace(**{"arm.n_modes": n_modes})
        fm = FlexibleModel(H)
        z = np.column_stack([RNG.uniform(-2, 2, (20, 2)), RNG.normal(0, 0.01, (20, n_modes))])
        zd, zdd = RNG.normal(0, 1, z.shape), RNG.normal(0, 10, z.shape)
        ref = np.array([fm.inverse(z[i], zd[i], zdd[i])[:2] for i in range(20)])
        got = flexible_torque(H.arm, z[:, :2], zd[:, :2], zdd[:, :2], z[:, 2:], zd[:, 2:],
                              zdd[:, 2:])
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-14)
        zero = np.zeros((20, n_modes))
        np.testing.assert_allclose(
            flexible_torque(H.arm, z[:, :2], zd[:, :2], zdd[:, :2], zero, zero, zero),
            inverse_dynamics(z[:, :2], zd[:, :2], zdd[:, :2], H), rtol=1e-12)


def test_the_discrete_response_equals_the_plain_recursion():
    A = np.array([[0.0, 1.0], [-400.0, -0.8]])
    B = np.array([[0.0], [1.0]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2:] = A * 0.01, B * 0.01
    E = expm(aug)
    u = RNG.normal(size=(500, 1))
    x, xk = np.zeros((500, 2)), np.zeros(2)
    for k in range(500):
        x[k] = xk
        xk = E[:2, :2] @ xk + E[:2, 2:] @ u[k]
    np.testing.assert_allclose(_lti_response(E[:2, :2], E[:2, 2:], u), x, atol=1e-12)


def test_modal_response_follows_the_simulated_link():
    """Driven by the joint motion of a simulated soft arm, the linearised modal equations give
    its tip deflection to within 2 %."""
    H = hidden_arm("soft")
    arm = SimulatedArm(H, seed=0)
    arm.reset(q0=(0.4, 1.3))
    dt, n = 0.001, 1500
    q, qd, d = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n)
    v = np.zeros(2)
    for k in range(n):
        if k % 60 == 0:
            v = RNG.uniform(-3, 3, 2)
        q[k], qd[k], d[k] = arm.x[:2], arm.x[3:5], arm.x[2]
        arm.write(v)
        arm.wait_until((k + 1) * dt)
    qdd = np.gradient(qd, dt, axis=0)
    delta, _, _ = modal_response(H.arm, q, qd, qdd, dt)
    assert np.sqrt(np.mean((delta[:, 0] - d) ** 2)) <= 0.02 * np.sqrt(np.mean(d**2))


def test_with_stiffness_is_modal_data_at_that_stiffness():
    H = hidden_arm("soft")
    unit = modal_data(dataclasses.replace(H.arm, EI2=1.0, C1=0.0))
    ref = modal_data(H.arm)
    got = with_stiffness(unit, H.arm.EI2, H.arm.C1)
    np.testing.assert_allclose(got.K, ref.K, rtol=1e-12)
    np.testing.assert_allclose(got.D, ref.D, rtol=1e-12)
    np.testing.assert_allclose(got.M, ref.M, rtol=1e-12)


@pytest.mark.parametrize("sigma", [0.25, 0.5, 1.2])
def test_the_quantised_gaussian_estimate_recovers_the_noise(sigma):
    rng = np.random.default_rng(int(sigma * 100))
    windows = [np.rint(x + rng.normal(0, sigma, 300)) for x in rng.uniform(-3, 3, 4)]
    est, se = quantised_gaussian_mle(windows)
    assert abs(est - sigma) <= 4 * se and se < 0.2 * sigma


def _rest_record(counts, volts=0.0):
    n = counts.shape[0]
    cpr = P.equipment.encoder_counts
    return Record(t=np.arange(n) * 0.01, q=2 * np.pi * counts / np.asarray(cpr, float),
                  volts=np.full((n, 2), volts), status=np.zeros(n, int), counts_per_rev=cpr,
                  counts=counts.astype(np.int64))


def test_noise_below_resolution_is_said_so_and_motion_only_gives_an_upper_bound():
    rec = _rest_record(np.tile([[100, 40]], (200, 1)))
    est = estimate_encoder_noise([rec])
    assert est.method == "rest" and np.all(est.std == 0) and len(est.notes) == 2
    assert all("below the encoder's resolution" in n for n in est.notes)
    moving = _rest_record(np.rint(np.column_stack([np.linspace(0, 3000, 400),
                                                   np.linspace(0, -900, 400)])
                                  + RNG.normal(0, 0.5, (400, 2))), volts=1.0)
    est = estimate_encoder_noise([moving])
    assert est.method == "motion" and "upper bound" in est.notes[0]
    assert np.all(est.std > 0.3) and np.all(est.std < 0.8)


@pytest.mark.parametrize("validation", [False, True])
def test_the_excitation_stays_within_the_limits_and_starts_and_ends_at_rest(validation):
    budget = np.array([8.0, 4.0])
    ex = design_excitation(P, seed=3, validation=validation, volt_budget=budget)
    a = P.arm
    assert np.all(ex.q >= np.asarray(a.q_min) + MARGIN - 1e-9)
    assert np.all(ex.q <= np.asarray(a.q_max) - MARGIN + 1e-9)
    assert np.all(np.abs(ex.qd) <= SPEED_FRACTION * np.asarray(a.qd_max) + 1e-9)
    assert np.all(np.abs(ex.predicted_volts).max(0) <= VOLTAGE_FRACTION * budget + 1e-9)
    for end in (0, -1):
        np.testing.assert_allclose(ex.qd[end], 0, atol=1e-12)
        np.testing.assert_allclose(ex.q[end], ex.q[0], atol=1e-12)
    assert ex.rest.sum() == 100 and np.all(ex.qd[ex.rest] == 0)
    # deterministic under the seed, different between seeds and between fit and validation
    again = design_excitation(P, seed=3, validation=validation, volt_budget=budget)
    assert np.array_equal(again.q, ex.q)
    assert not np.allclose(design_excitation(P, seed=4, validation=validation,
                                             volt_budget=budget).q, ex.q)
    other = design_excitation(P, seed=3, validation=not validation, volt_budget=budget)
    assert other.frequencies != ex.frequencies


def test_the_free_run_is_the_simulated_arm_from_rest():
    """free_run (a simulated arm started at a state, driven open loop) from rest equals the
    plain SimulatedArm run on the same commands."""
    H = hidden_arm("soft")
    volts = RNG.uniform(-3, 3, (200, 2))
    arm = SimulatedArm(H.replace(**{"equipment.encoder_noise": (0.0, 0.0)}), seed=0)
    arm.reset(q0=(0.4, 1.3))
    ref = np.zeros((200, 2))
    for k in range(200):
        ref[k] = arm.read().info["q_true"]
        arm.write(volts[k])
        arm.wait_until((k + 1) * 0.01)
    np.testing.assert_array_equal(free_run(H, (0.4, 1.3), (0.0, 0.0), volts, 0.01), ref)


def test_the_truth_validates_and_a_wrong_model_does_not():
    """The validation can fail: the hidden arm's own parameters score a few percent on its
    data, the paper preset (the arm the identification is not) scores far worse."""
    from viscoarm.studies.identification import excitation_trajectory, run_excitation
    H = hidden_arm("heavy")
    import tempfile
    from pathlib import Path
    from viscoarm.studies.identification import read_log
    folder = Path(tempfile.mkdtemp())
    run_excitation(SimulatedArm(H, seed=1), P, role="validation", log_path=folder / "v.jsonl")
    rec = read_log(folder / "v.jsonl", P)
    assert np.all(validate(H, [rec]).nrmse < 0.05)
    assert np.all(validate(P, [rec]).nrmse > 0.2)
    del excitation_trajectory


def _record(n, cpr=None, dt=0.01, move=True):
    t = np.arange(n) * dt
    q = np.column_stack([0.4 + (0.3 * np.sin(t) if move else 0 * t), 1.3 + 0 * t])
    return Record(t=t, q=q, volts=np.column_stack([np.sin(t), 0 * t]), status=np.zeros(n, int),
                  counts_per_rev=cpr or P.equipment.encoder_counts, source="log.csv")


def test_logs_that_cannot_identify_are_refused_naming_what_is_missing():
    long = _record(3000)
    with pytest.raises(InputFileError, match="counts per revolution.*16384, 4096.*1024"):
        identify_records([_record(3000, cpr=(1024, 4096))], [long], P)
    with pytest.raises(InputFileError, match="sample time 0.01 s, got 0.02"):
        identify_records([_record(3000, dt=0.02)], [long], P)
    with pytest.raises(InputFileError, match="too short"):
        identify_records([_record(200)], [long], P)
    with pytest.raises(InputFileError, match="joint 2"):       # the elbow never moves
        identify_records([long], [long], P)
    with pytest.raises(ParameterError, match="q_min/q_max of joint 2"):
        design_excitation(P.replace(**{"arm.q_min": (-3.0, 1.0), "arm.q_max": (3.0, 1.2)}))
