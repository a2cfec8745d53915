"""Scaling human viscoelasticity to the robot: REFERENCE.md section 7 values, what is kept."""
import numpy as np
import pytest

from viscoarm.dynamics import mass_matrix
from viscoarm.errors import ParameterError
from viscoarm.human import (DEFAULT_ROBOT_POSTURE, default_gains, feedback_effort,
                            load_viscoelasticity, loop_modes, scale_to_robot,
                            viscoelasticity_from_matrices)
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def sc(params):
    return scale_to_robot(load_viscoelasticity("shadmehr1994"), params)


def test_reproduces_reference_values(sc):
    # REFERENCE.md section 7: about R = [[0.49, 0.093], [0.093, 0.117]],
    # D = [[0.076, 0.014], [0.014, 0.017]] (robot at (30, 90) deg, human at (45, 90) deg)
    np.testing.assert_allclose(np.degrees(sc.q_robot), [30, 90])
    np.testing.assert_allclose(np.degrees(sc.q_human), [45, 90])
    np.testing.assert_allclose(sc.R, [[0.49, 0.093], [0.093, 0.117]], rtol=0.015)
    np.testing.assert_allclose(sc.D, [[0.076, 0.014], [0.014, 0.017]], rtol=0.03)


def test_definition_and_kept_quantities(sc, params):
    ve = sc.human
    Mr = mass_matrix(DEFAULT_ROBOT_POSTURE, params)
    s = np.sqrt(np.diag(Mr) / np.diag(sc.M_human))
    np.testing.assert_allclose(sc.R, np.outer(s, s) * ve.R, rtol=1e-14)
    np.testing.assert_allclose(sc.D, np.outer(s, s) * ve.D, rtol=1e-14)
    # per-joint natural frequency and damping ratio identical
    for M, R, D in ((sc.M_human, ve.R, ve.D), (sc.M_robot, sc.R, sc.D)):
        w = np.sqrt(np.diag(R) / np.diag(M))
        np.testing.assert_allclose(w, sc.before.joint_frequency, rtol=1e-12)
        np.testing.assert_allclose(np.diag(D) / (2 * np.sqrt(np.diag(R) * np.diag(M))),
                                   sc.before.joint_damping, rtol=1e-12)
    # symmetric positive definite, coupling ratio kept
    assert np.all(sc.R == sc.R.T) and np.all(np.linalg.eigvalsh(sc.R) > 0)
    assert np.all(np.linalg.eigvalsh(sc.D) > 0)
    np.testing.assert_allclose(sc.R[0, 1] / np.sqrt(sc.R[0, 0] * sc.R[1, 1]),
                               ve.R[0, 1] / np.sqrt(ve.R[0, 0] * ve.R[1, 1]), rtol=1e-12)
    # coupled modes only approximately kept (robot inertial coupling differs): within 10 %
    np.testing.assert_allclose(sc.frequencies_after, sc.frequencies_before, rtol=0.10)
    np.testing.assert_allclose(sc.damping_after, sc.damping_before, rtol=0.10)


def test_loop_modes_against_independent_computations(sc):
    M, R, D = sc.M_robot, sc.R, sc.D
    m = loop_modes(M, R, D)
    w_ref = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.inv(M) @ R).real))
    np.testing.assert_allclose(m.modal_frequency, w_ref, rtol=1e-10)
    for s in m.poles:   # each pole is a root of det(M s^2 + D s + R)
        det = np.linalg.det(M * s**2 + D * s + R)
        assert abs(det) < 1e-10 * np.linalg.det(R)
    # proportional damping: modal damping ratio exact, poles -zeta w +- i w sqrt(1 - zeta^2)
    Dp = 0.1 * M + 0.02 * R
    mp = loop_modes(M, R, Dp)
    zeta = (0.1 / mp.modal_frequency + 0.02 * mp.modal_frequency) / 2
    np.testing.assert_allclose(mp.modal_damping, zeta, rtol=1e-10)


def test_default_gains(params, sc):
    R, D = default_gains(params)
    np.testing.assert_array_equal(R, sc.R)
    np.testing.assert_array_equal(D, sc.D)
    R[0, 0] = 99.0   # a copy: does not alter the cached entry
    np.testing.assert_array_equal(default_gains(params)[0], sc.R)


def test_feedback_effort_few_volts(sc, params):
    eff = feedback_effort(sc.R, params, error=0.05)
    eq = params.equipment
    tau = np.abs(sc.R).sum(1) * 0.05
    np.testing.assert_allclose(eff.torque, tau)
    np.testing.assert_allclose(eff.voltage, tau / (np.array(eq.Kt) * np.array(eq.servo_gain)
                                                   * np.array(eq.buffer_gain)))
    # measured: 0.77 V (shoulder), 4.5 V (elbow; 0.45 A of the 0.5 A limit)
    assert np.all(eff.voltage < 5.0) and eff.within_limits
    # the unscaled human values would need tens of amperes
    human = feedback_effort(sc.human.R, params, error=0.05)
    assert human.current.max() > 10 and not human.within_limits


def test_missing_segments_or_posture(params):
    ve = viscoelasticity_from_matrices(np.eye(2), np.eye(2), name="bare")
    with pytest.raises(ParameterError, match="posture"):
        scale_to_robot(ve, params)
    ve = viscoelasticity_from_matrices(np.eye(2), np.eye(2), name="bare", posture=[0.7, 1.5])
    with pytest.raises(ParameterError, match="segments"):
        scale_to_robot(ve, params)
    seg = load_viscoelasticity().segments
    sc = scale_to_robot(ve, params, segments=seg)
    assert np.all(np.linalg.eigvalsh(sc.R) > 0)
