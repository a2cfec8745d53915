"""Target trajectories: default reach, general and curved reaches, CSV files."""
import math
import os

import numpy as np
import pytest

from viscoarm.dynamics import forward_kinematics, jacobian
from viscoarm.errors import InputFileError, ParameterError
from viscoarm.trajectories import (Q_START, Trajectory, curved_reach,
                                               default_trajectory, jacobian_dot,
                                               load_trajectory_csv, minimum_jerk, reach)
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def traj(params):
    return default_trajectory(params)


def test_default_grid_and_postures(params, traj):
    assert traj.n_steps == 601
    np.testing.assert_array_equal(traj.t, np.arange(601) * 0.01)
    assert traj.duration == pytest.approx(6.0)
    np.testing.assert_allclose(traj.q[0], np.radians([30.0, 90.0]), atol=1e-12)
    np.testing.assert_allclose(traj.hand[-1] - traj.hand[0], [0.06, 0.06], atol=1e-12)
    # end posture written in the module docstring
    np.testing.assert_allclose(traj.q[-1], [0.7329, 0.9152], atol=1e-4)
    assert np.all(traj.q[:, 1] > 0)                                  # elbow-up branch
    np.testing.assert_allclose(traj.hand, forward_kinematics(traj.q, params), atol=1e-15)
    assert traj.meta["t_move"] == [1.0, 2.5]


def test_default_holds_and_profile(traj):
    hold = (traj.t < 1.0 - 1e-9) | (traj.t > 2.5 + 1e-9)
    assert np.abs(traj.qd[hold]).max() == 0.0
    assert np.abs(traj.qdd[hold]).max() == 0.0
    assert np.ptp(traj.q[traj.t <= 1.0], axis=0).max() < 1e-14
    # straight hand line: distance from the chord is zero
    d = np.array([0.06, 0.06]) / math.hypot(0.06, 0.06)
    rel = traj.hand - traj.hand[0]
    assert np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]).max() < 1e-12
    # minimum-jerk speed: peak 1.875 |dx| / T at mid-movement (Flash & Hogan 1985)
    speed = np.linalg.norm(np.gradient(traj.hand, traj.dt, axis=0), axis=1)
    i = int(np.argmax(speed))
    assert traj.t[i] == pytest.approx(1.75)
    assert speed[i] == pytest.approx(1.875 * math.hypot(0.06, 0.06) / 1.5, rel=1e-3)


def test_minimum_jerk_profile_against_finite_differences():
    tau = np.linspace(0, 1, 20001)
    s, ds, dds = minimum_jerk(tau)
    assert s[0] == 0 and s[-1] == 1 and ds[0] == ds[-1] == 0 and dds[0] == dds[-1] == 0
    np.testing.assert_allclose(np.gradient(s, tau)[1:-1], ds[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(ds, tau)[1:-1], dds[1:-1], atol=1e-6)


def test_jacobian_dot_against_finite_differences(params):
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (50, 2)) + [0, 1.5]
    qd = rng.normal(size=(50, 2))
    h = 1e-6
    fd = (jacobian(q + h * qd, params) - jacobian(q - h * qd, params)) / (2 * h)
    np.testing.assert_allclose(jacobian_dot(q, qd, params), fd, atol=1e-8)


def test_joint_derivatives_exact_against_dense_angles(params):
    """qd, qdd from J^-1 and Jdot agree with dense numerical derivatives of the angles."""
    dense = reach(params, Q_START, (0.06, 0.06), 1.5, t_hold_before=0.2, t_hold_after=0.2,
                  dt=1e-4)
    fd_qd = np.gradient(dense.q, dense.dt, axis=0)
    fd_qdd = np.gradient(dense.qd, dense.dt, axis=0)
    # central differences are O(h^2) except across the jerk jumps at the start and end of
    # the movement (min-jerk has a discontinuous third derivative there): leave those out
    ok = (np.abs(dense.t - 0.2) > 3e-4) & (np.abs(dense.t - 1.7) > 3e-4)
    ok[[0, 1, -2, -1]] = False
    assert np.abs(fd_qd[ok] - dense.qd[ok]).max() < 1e-6 * np.abs(dense.qd).max()
    assert np.abs(fd_qdd[ok] - dense.qdd[ok]).max() < 1e-6 * np.abs(dense.qdd).max()
    # and the hand moves as the analytic min-jerk line
    s, _, _ = minimum_jerk((dense.t - 0.2) / 1.5)
    np.testing.assert_allclose(dense.hand, dense.hand[0] + s[:, None] * [0.06, 0.06], atol=1e-13)


def test_curved_reach_arc(params):
    tr = curved_reach(params, Q_START, (0.06, 0.0), 1.0, bulge=0.02, t_hold_before=0.5,
                      t_hold_after=0.5)
    np.testing.assert_allclose(tr.hand[-1] - tr.hand[0], [0.06, 0.0], atol=1e-12)
    # sagitta: largest distance from the chord, on the left (+y for a +x chord)
    dev = tr.hand[:, 1] - tr.hand[0, 1]
    assert dev.max() == pytest.approx(0.02, abs=1e-12)
    assert dev.min() > -1e-12
    # constant radius about the centre
    rho = tr.meta["radius"]
    assert rho == pytest.approx((0.03**2 + 0.02**2) / 0.04)
    centre = tr.hand[0] + [0.03, 0.02 - rho]
    r = np.linalg.norm(tr.hand - centre, axis=1)
    np.testing.assert_allclose(r, rho, atol=1e-12)
    fd = np.gradient(tr.q, tr.dt, axis=0)
    assert np.abs(fd - tr.qd)[5:-5].max() < 2e-3 * np.abs(tr.qd).max()
    right = curved_reach(params, Q_START, (0.06, 0.0), 1.0, bulge=-0.02)
    assert (right.hand[:, 1] - right.hand[0, 1]).min() == pytest.approx(-0.02, abs=1e-12)


def test_curved_reach_zero_bulge_is_straight(params):
    a = curved_reach(params, Q_START, (0.05, 0.02), 1.0, bulge=0.0)
    b = reach(params, Q_START, (0.05, 0.02), 1.0)
    np.testing.assert_array_equal(a.q, b.q)


def test_bad_reaches_raise(params):
    with pytest.raises(ParameterError, match="reach"):
        reach(params, Q_START, (0.5, 0.5), 1.0)              # out of the workspace
    with pytest.raises(ParameterError, match="bulge"):
        curved_reach(params, Q_START, (0.06, 0.0), 1.0, bulge=0.04)
    with pytest.raises(ParameterError, match="t_move"):
        default_trajectory(params, t_move=0.0)
    fast = params.replace(**{"arm.qd_max": (0.1, 0.1)})
    with pytest.raises(ParameterError, match="velocity"):
        default_trajectory(fast)
    with pytest.raises(ParameterError, match="Trajectory.q"):
        Trajectory(t=np.arange(3.0), q=np.zeros((2, 2)), qd=np.zeros((3, 2)),
                   qdd=np.zeros((3, 2)), hand=np.zeros((3, 2)))


# ------------------------------------------------------------------ CSV
def test_csv_round_trip(params, traj, tmp_path):
    path = traj.to_csv(tmp_path / "ref.csv")
    assert os.listdir(tmp_path) == ["ref.csv"]                # no temporary file left
    assert path.read_text().splitlines()[0] == "t,theta1,theta2"
    exact = load_trajectory_csv(path, params, smoothing=0.0)  # interpolating spline
    np.testing.assert_allclose(exact.q, traj.q, atol=1e-15)
    assert np.abs(exact.qd - traj.qd).max() < 1e-5
    assert np.abs(exact.qdd - traj.qdd).max() < 1e-3 * np.abs(traj.qdd).max()
    smooth = load_trajectory_csv(path, params)                # cross-validated smoothing
    assert smooth.meta["smoothing_max_dev"] < 1e-4            # well below one encoder count
    assert np.abs(smooth.qd - traj.qd).max() < 1e-2 * np.abs(traj.qd).max()
    assert smooth.name == "ref" and smooth.meta["on_grid"]


def _write(path, rows, header="t,theta1,theta2"):
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for r in rows:
            fh.write(",".join(str(x) for x in r) + "\n")
    return path


def test_noisy_sinusoid_gives_smooth_derivatives(params, tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(600) * 0.01
    A, w = 0.3, 2 * np.pi * 0.5
    noise = 1e-3                                          # rad, about one elbow encoder count
    q1 = 0.5 + A * np.sin(w * t) + rng.normal(0, noise, t.size)
    q2 = 1.0 + A * np.cos(w * t) + rng.normal(0, noise, t.size)
    tr = load_trajectory_csv(_write(tmp_path / "n.csv", zip(t, q1, q2)), params)
    qd_true = np.stack([A * w * np.cos(w * tr.t), -A * w * np.sin(w * tr.t)], -1)
    qdd_true = np.stack([-A * w**2 * np.sin(w * tr.t), -A * w**2 * np.cos(w * tr.t)], -1)
    # interior: the spline's natural end conditions (zero second derivative) bias the first
    # and last half second of a signal that is not at rest there
    inner = slice(50, -50)
    err_qd = np.sqrt(((tr.qd - qd_true)[inner] ** 2).mean(0))
    fd = np.gradient(np.stack([q1, q2], -1), 0.01, axis=0)
    err_fd = np.sqrt(((fd - qd_true)[inner] ** 2).mean(0))
    assert np.all(err_qd < 0.01 * A * w)                  # 1 % of the velocity amplitude
    assert np.all(err_qd < err_fd / 5)                    # far better than finite differences
    # accelerations from 1 mrad noise: within 10 % of the amplitude (GCV picks the penalty per
    # joint; measured 3 % and 9 % for this seed), against 800 % by second differences
    err_qdd = np.sqrt(((tr.qdd - qdd_true)[inner] ** 2).mean(0))
    fd2 = np.gradient(fd, 0.01, axis=0)
    err_fd2 = np.sqrt(((fd2 - qdd_true)[inner] ** 2).mean(0))
    assert np.all(err_qdd < 0.1 * A * w**2)
    assert np.all(err_qdd < err_fd2 / 20)


def test_csv_resampled_onto_the_grid(params, tmp_path):
    t = 2.0 + np.arange(0, 430) * 0.007                   # 7 ms file grid, starts at 2 s
    q1 = 0.5 + 0.2 * np.sin(t - 2.0)
    q2 = 1.2 + 0.1 * (t - 2.0)
    tr = load_trajectory_csv(_write(tmp_path / "r.csv", zip(t, q1, q2)), params,
                             smoothing=0.0)
    np.testing.assert_allclose(tr.t, np.arange(len(tr.t)) * 0.01)
    assert tr.t[-1] <= t[-1] - 2.0 + 1e-12 and len(tr.t) == 301
    # interpolating cubic spline with natural ends: error far below one encoder count
    np.testing.assert_allclose(tr.q[:, 0], 0.5 + 0.2 * np.sin(tr.t), atol=1e-6)
    np.testing.assert_allclose(tr.qd[:, 1], 0.1, atol=1e-9)       # a line is reproduced
    assert tr.meta["t_offset"] == 2.0 and not tr.meta["on_grid"]


@pytest.mark.parametrize("rows, match", [
    ([(0, 0.5, 1), (0.01, 0.5, 1), (0.02, "nan", 1), (0.03, 0.5, 1), (0.04, 0.5, 1)],
     r"row 3 column theta1: expected a finite number"),
    ([(0, 0.5, 1), (0.01, 0.5, 1), (0.01, 0.5, 1), (0.03, 0.5, 1), (0.04, 0.5, 1)],
     r"row 3 column t: expected a time greater than the previous row"),
    ([(0, 0.5, 1), (0.01, 0.5, 1), (0.02, 0.5, 1), (0.03, 0.5, 2.7), (0.04, 0.5, 1)],
     r"row 4 column theta2: expected an angle within \[-2.6, 2.6\] rad"),
    ([(0, 0.5, 1), (0.01, 0.5, "x"), (0.02, 0.5, 1), (0.03, 0.5, 1), (0.04, 0.5, 1)],
     r"row 2 column theta2: expected a number, got 'x'"),
    ([(0, 0.5, 1), (0.01, 0.5, 1)], r"expected at least 5 data rows"),
])
def test_bad_files_name_row_and_column(params, tmp_path, rows, match):
    with pytest.raises(InputFileError, match=match) as exc:
        load_trajectory_csv(_write(tmp_path / "bad.csv", rows), params)
    assert exc.value.exit_code == 2 and "\n" not in str(exc.value)


def test_speed_limit_and_header(params, tmp_path):
    t = np.arange(50) * 0.01
    fast = 0.1 + 20.0 * np.clip(t - 0.2, 0, 0.05)          # 20 rad/s for 50 ms
    with pytest.raises(InputFileError, match=r"column theta1: expected a speed within 10.0"):
        load_trajectory_csv(_write(tmp_path / "f.csv", zip(t, fast, np.ones(50))), params,
                            smoothing=0.0)
    with pytest.raises(InputFileError, match="header"):
        load_trajectory_csv(_write(tmp_path / "h.csv", [(0, 1, 1)] * 6, header="time,a,b"),
                            params)
    with pytest.raises(InputFileError, match="readable"):
        load_trajectory_csv(tmp_path / "missing.csv", params)
