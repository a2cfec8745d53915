"""Hand-space stiffness and viscosity: the published case and finite differences of the force."""
import numpy as np
import pytest

from viscoarm.dynamics import forward_kinematics, inverse_kinematics, jacobian
from viscoarm.errors import ParameterError
from viscoarm.human import ellipse, hand_stiffness, hand_viscosity, load_viscoelasticity
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def ve():
    return load_viscoelasticity("shadmehr1994")


def hand_force(q, qd, R, D, q0, arm):
    """Force the hand exerts back on a manipulandum: J^T F = tau = -R (q - q0) - D qd."""
    tau = -R @ (q - q0) - D @ qd
    return np.linalg.solve(jacobian(q, arm).T, tau)


def test_shadmehr_hand_stiffness_reference_case(ve):
    K = hand_stiffness(np.radians([45, 90]), ve.R, ve.arm)
    # REFERENCE.md section 3: [[67, -18], [-18, 246]] N/m (integers)
    np.testing.assert_allclose(K, [[67, -18], [-18, 246]], atol=0.5)


def test_hand_stiffness_by_finite_differences(ve):
    arm, q0 = ve.arm, np.radians([45, 90])
    x0 = forward_kinematics(q0, arm)
    h = 1e-6
    K_fd = np.empty((2, 2))
    for j in range(2):
        dx = np.zeros(2)
        dx[j] = h
        fp = hand_force(inverse_kinematics(x0 + dx, arm), np.zeros(2), ve.R, ve.D, q0, arm)
        fm = hand_force(inverse_kinematics(x0 - dx, arm), np.zeros(2), ve.R, ve.D, q0, arm)
        K_fd[:, j] = -(fp - fm) / (2 * h)
    np.testing.assert_allclose(hand_stiffness(q0, ve.R, arm), K_fd, rtol=1e-6, atol=1e-6)


def test_hand_viscosity_by_finite_differences(ve):
    arm, q0 = ve.arm, np.radians([30, 100])
    x0 = forward_kinematics(q0, arm)
    h = 1e-6
    B_fd = np.empty((2, 2))
    for j in range(2):
        v = np.zeros(2)
        v[j] = 1.0
        # joint velocity of the hand moving at v, by differencing inverse kinematics
        qd = (inverse_kinematics(x0 + v * h, arm) - inverse_kinematics(x0 - v * h, arm)) / (2 * h)
        B_fd[:, j] = -hand_force(q0, qd, ve.R, ve.D, q0, arm)
    np.testing.assert_allclose(hand_viscosity(q0, ve.D, arm), B_fd, rtol=1e-6, atol=1e-6)


def test_along_a_trajectory_and_robot_params(ve):
    p = load_params("paper")
    q = np.column_stack([np.linspace(0.3, 0.9, 7), np.linspace(1.2, 1.8, 7)])
    K = hand_stiffness(q, ve.R, p)
    assert K.shape == (7, 2, 2)
    for i in range(7):
        np.testing.assert_allclose(K[i], hand_stiffness(q[i], ve.R, p.arm), rtol=1e-13)
    B = hand_viscosity(q.reshape(7, 1, 2), ve.D, p)
    assert B.shape == (7, 1, 2, 2)


def test_ellipse_known_cases():
    assert ellipse(np.diag([3.0, 1.0])) == pytest.approx((3.0, 1.0, 0.0))
    for deg, expect in ((30, 30), (120, -60), (-89, -89), (90, 90)):
        a = np.radians(deg)
        Rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        major, minor, ang = ellipse(Rot @ np.diag([5.0, 2.0]) @ Rot.T)
        assert (major, minor) == pytest.approx((5.0, 2.0))
        assert np.degrees(ang) == pytest.approx(expect)
    Ks = np.stack([np.diag([1.0, 4.0]), np.diag([2.0, 1.0])])
    major, minor, ang = ellipse(Ks)
    np.testing.assert_allclose(major, [4, 2])
    np.testing.assert_allclose(np.degrees(ang), [90, 0])


def test_singular_posture_is_an_error(ve):
    with pytest.raises(ParameterError, match="singularity"):
        hand_stiffness([0.5, 0.0], ve.R, ve.arm)


def test_ellipses_along_path_are_the_hand_stiffness_at_evenly_spaced_postures():
    from viscoarm.dynamics.rigid import forward_kinematics
    from viscoarm.human.handspace import ellipses_along_path
    from viscoarm.params import load_params
    from viscoarm.trajectories import default_trajectory
    p = load_params("paper")
    traj = default_trajectory(p)
    R = np.array([[0.49, 0.093], [0.093, 0.117]])
    D = 0.1 * R
    ell = ellipses_along_path(traj.t, traj.q, traj.hand, R, D, p, n=7)
    assert len(ell) == 7 and ell[0]["t"] == 0.0           # the first sample starts the path
    for e in ell:
        np.testing.assert_allclose(e["K_hand"], hand_stiffness(np.array(e["q"]), R, p))
        np.testing.assert_allclose(e["hand"], forward_kinematics(np.array(e["q"]), p),
                                   atol=1e-12)
        assert e["major"] >= e["minor"] > 0
    arcs = np.linalg.norm(np.diff([e["hand"] for e in ell], axis=0), axis=1)
    assert arcs.max() < 1.2 * arcs.min()                  # evenly spaced along a straight path
