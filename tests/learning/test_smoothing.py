"""Zero-phase training derivatives: exact on a cubic, and better than the causal processing."""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.errors import ParameterError
from viscoarm.learning.dataset import dataset_from_arrays
from viscoarm.learning.smoothing import window_ticks, zero_phase_dataset, zero_phase_states


def test_exact_on_a_cubic_and_without_lag():
    dt = 0.01
    t = np.arange(200) * dt
    q = np.column_stack([0.3 * t**3 - t, 0.1 * t**2 + 2])
    qs, qd, qdd = zero_phase_states(q, dt)
    np.testing.assert_allclose(qs, q, atol=1e-11)
    np.testing.assert_allclose(qd, np.column_stack([0.9 * t**2 - 1, 0.2 * t]), atol=1e-9)
    np.testing.assert_allclose(qdd, np.column_stack([1.8 * t, 0.2 + 0 * t]), atol=1e-7)


def test_quantised_reach_accelerations_beat_the_causal_processing():
    """Encoder-quantised minimum-jerk motion: the zero-phase acceleration error is a fraction of
    the causal (RC-filtered backward difference) one, the reason the residual learner uses it."""
    dt = 0.01
    t = np.arange(300) * dt
    s = np.clip((t - 0.5) / 1.5, 0, 1)
    pos = 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    acc = 0.3 * (60 * s - 180 * s**2 + 120 * s**3) / 1.5**2
    lsb = np.array([2 * np.pi / 16384, 2 * np.pi / 4096])
    q = np.round(np.column_stack([pos, pos]) / lsb) * lsb
    _, _, qdd = zero_phase_states(q, dt)
    causal = dataset_from_arrays(t, q, None, np.zeros_like(q)).qdd
    move = (t > 0.7) & (t < 1.8)
    err_zp = np.sqrt(np.mean((qdd[move] - acc[move, None]) ** 2, axis=0))
    err_c = np.sqrt(np.mean((causal[move] - acc[move, None]) ** 2, axis=0))
    assert np.all(err_zp < 0.25 * err_c), (err_zp, err_c)


def test_dataset_keeps_every_nth_row_and_records_the_processing():
    t = np.arange(100) * 0.01
    q = np.column_stack([np.sin(t), np.cos(t)])
    ds = zero_phase_dataset(t, q, np.zeros_like(q), keep_every=4)
    assert len(ds) == 25 and ds.meta["processing"]["derivatives"] == "zero-phase"
    assert window_ticks(0.25, 0.01) == 25 and window_ticks(0.01, 0.01) == 5
    with pytest.raises(ParameterError, match="keep_every"):
        zero_phase_dataset(t, q, np.zeros_like(q), keep_every=0)
    with pytest.raises(ParameterError, match="samples"):
        zero_phase_states(q[:3], 0.01)
