"""Figures 6 and 7: the plot functions draw what they say and return axes / figure."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from viscoarm.dynamics import forward_kinematics, inverse_kinematics  # noqa: E402
from viscoarm.human import (ellipse, hand_stiffness, load_viscoelasticity,  # noqa: E402
                            plot_stiffness_ellipses, plot_viscoelasticity, scale_to_robot)
from viscoarm.params import load_params  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    p = load_params("paper")
    sc = scale_to_robot(load_viscoelasticity(), p)
    # straight 8.5 cm hand path from (30, 90) deg, minimum-jerk timing (uneven in time)
    x0 = forward_kinematics(np.array([np.pi / 6, np.pi / 2]), p)
    s = np.linspace(0, 1, 50)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    q = inverse_kinematics(x0 + np.outer(s, [0.06, 0.06]), p)
    return p, sc, q


def test_stiffness_ellipses(setup, tmp_path):
    p, sc, q = setup
    ax = plot_stiffness_ellipses(q, sc.R, p, n=5, scale=1e-3, show_arm=True)
    ells = [a for a in ax.patches if isinstance(a, Ellipse)]
    assert len(ells) == 5
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    # each ellipse sits on a sample of the hand path (first and last included), with
    # semi-axes scale * eigenvalues of K_hand at that sample, evenly spread in arc length
    hand = forward_kinematics(q, p)
    idx = [int(np.argmin(np.linalg.norm(hand - np.asarray(e.center), axis=1))) for e in ells]
    assert idx[0] == 0 and idx[-1] == len(q) - 1
    for e, i in zip(ells, idx):
        major, minor, ang = ellipse(hand_stiffness(q[i], sc.R, p))
        np.testing.assert_allclose(e.center, hand[i])
        np.testing.assert_allclose([e.width, e.height], [2e-3 * major, 2e-3 * minor])
        assert e.angle == pytest.approx(np.degrees(ang))
    gaps = np.diff([np.linalg.norm(hand[i] - hand[0]) for i in idx])
    np.testing.assert_allclose(gaps, gaps.mean(), rtol=0.15)      # straight path
    ax.figure.savefig(tmp_path / "fig7.png", dpi=50)
    plt.close(ax.figure)


def test_viscoelasticity_bars(setup):
    _, sc, _ = setup
    fig = plot_viscoelasticity(sc.human, sc)
    axR, axD = fig.axes
    assert axR.get_ylabel() == "R [N m/rad]" and axD.get_ylabel() == "D [N m s/rad]"
    heights = [b.get_height() for b in axR.patches]
    np.testing.assert_allclose(heights, list(sc.human.R.ravel()) + list(sc.R.ravel()))
    plt.close(fig)
    fig, axes = plt.subplots(1, 2)
    assert plot_viscoelasticity((sc.human.R, sc.human.D), (sc.R, sc.D), ax=axes) is fig
    plt.close(fig)
