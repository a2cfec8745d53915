"""Viscoelastic and PD feedback (eq. 51, 52) and the torque <-> volt chain."""
import numpy as np
import pytest

from viscoarm.control.feedback import (PDFeedback, ViscoelasticFeedback, chain_gain,
                                       torque_to_volts, volts_to_torque)
from viscoarm.errors import ParameterError
from viscoarm.params import load_params

R = [[0.49, 0.093], [0.093, 0.117]]
D = [[0.076, 0.014], [0.014, 0.017]]


def test_viscoelastic_torque_by_hand():
    fb = ViscoelasticFeedback(R, D)
    e, ed = np.array([0.01, -0.02]), np.array([0.5, 0.1])
    # C(e) = D ed + R e, written out
    t1 = 0.076 * 0.5 + 0.014 * 0.1 + 0.49 * 0.01 + 0.093 * -0.02
    t2 = 0.014 * 0.5 + 0.017 * 0.1 + 0.093 * 0.01 + 0.117 * -0.02
    np.testing.assert_allclose(fb.torque(e, ed), [t1, t2], rtol=1e-14)
    batch = fb.torque(np.tile(e, (4, 1)), np.tile(ed, (4, 1)))
    assert batch.shape == (4, 2)
    np.testing.assert_allclose(batch, np.tile([t1, t2], (4, 1)), rtol=1e-14)


def test_full_matrix_used_not_transposed():
    Rn = [[1.0, 2.0], [0.5, 3.0]]                      # non-symmetric: row vs column matters
    fb = ViscoelasticFeedback(Rn, np.zeros((2, 2)))
    np.testing.assert_allclose(fb.torque([1.0, 0.0], [0, 0]), [1.0, 0.5])


def test_pd_is_diagonal_viscoelastic():
    pd = PDFeedback([0.49, 0.117], [0.076, 0.017])
    ve = ViscoelasticFeedback(np.diag([0.49, 0.117]), np.diag([0.076, 0.017]))
    rng = np.random.default_rng(0)
    e, ed = rng.normal(size=(10, 2)), rng.normal(size=(10, 2))
    np.testing.assert_array_equal(pd.torque(e, ed), ve.torque(e, ed))
    np.testing.assert_allclose(pd.torque([1, 1], [0, 0]), [0.49, 0.117])


def test_chain_numbers():
    p = load_params("paper")
    np.testing.assert_allclose(chain_gain(p), [0.38 * 0.1, 0.0234 * 0.1])
    np.testing.assert_allclose(torque_to_volts([0.038, 1e-3], p), [1.0, 1e-3 / 2.34e-3])
    rng = np.random.default_rng(1)
    tau = rng.normal(size=(5, 2))
    np.testing.assert_allclose(volts_to_torque(torque_to_volts(tau, p), p), tau, rtol=1e-15)


@pytest.mark.parametrize("args, match", [
    (([[1, 0, 0], [0, 1, 0]], D), "R: expected a finite 2x2"),
    ((R, [[0.1, np.nan], [0, 0.1]]), "D: expected a finite 2x2"),
    (([[-1, 0], [0, 1]], D), "R: expected a positive semi-definite"),
    ((R, "abc"), "D: expected"),
])
def test_bad_matrices(args, match):
    with pytest.raises(ParameterError, match=match):
        ViscoelasticFeedback(*args)


def test_bad_pd_gains():
    with pytest.raises(ParameterError, match="Kp"):
        PDFeedback([-1, 1], [0, 0])
    with pytest.raises(ParameterError, match="Kd"):
        PDFeedback([1, 1], [0, 0, 0])
