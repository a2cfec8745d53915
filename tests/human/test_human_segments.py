"""Human arm segments on the robot's two-link formulas, checked against the textbook form."""
import numpy as np
import pytest

from viscoarm.dynamics import forward_dynamics
from viscoarm.errors import ParameterError
from viscoarm.human import ArmSegments, human_mass_matrix, load_viscoelasticity
from viscoarm.human.perturbation import arm_accel


@pytest.fixture
def seg():
    return load_viscoelasticity("shadmehr1994").arm


def textbook_M(q2, s):
    # Spong / Shadmehr & Mussa-Ivaldi form, written independently of viscoarm.dynamics
    c = np.cos(q2)
    m11 = s.I1 + s.I2 + s.m1 * s.lc1**2 + s.m2 * (s.l1**2 + s.lc2**2 + 2 * s.l1 * s.lc2 * c)
    m12 = s.I2 + s.m2 * (s.lc2**2 + s.l1 * s.lc2 * c)
    m22 = s.I2 + s.m2 * s.lc2**2
    return np.array([[m11, m12], [m12, m22]])


def test_mass_matrix_equals_textbook(seg):
    for q2 in np.linspace(-2.5, 2.5, 11):
        np.testing.assert_allclose(human_mass_matrix([0.3, q2], seg), textbook_M(q2, seg),
                                   rtol=1e-14)
    # the value at the posture of the entry
    np.testing.assert_allclose(human_mass_matrix(np.radians([45, 90]), seg),
                               [[0.30584425, 0.073672], [0.073672, 0.073672]], rtol=1e-7)


def test_scalar_accel_equals_forward_dynamics(seg):
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd, tau = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        ref = forward_dynamics(q, qd, tau, seg)
        np.testing.assert_allclose(arm_accel(*q, *qd, *tau, seg), ref, rtol=1e-12, atol=1e-12)


def test_segments_validation():
    good = dict(l1=0.3, l2=0.3, m1=2.0, m2=1.5, I1=0.01, I2=0.01, lc1=0.15, lc2=0.15)
    ArmSegments.from_mapping(good)
    with pytest.raises(ParameterError, match="segments.m2: expected a positive"):
        ArmSegments.from_mapping({**good, "m2": -1.0})
    with pytest.raises(ParameterError, match="missing value"):
        ArmSegments.from_mapping({k: v for k, v in good.items() if k != "I1"})
    with pytest.raises(ParameterError, match="within the segment"):
        ArmSegments.from_mapping({**good, "lc2": 0.4})
    with pytest.raises(ParameterError, match="unknown key"):
        ArmSegments.from_mapping({**good, "l3": 0.1})
