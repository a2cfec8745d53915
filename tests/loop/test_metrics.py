"""Hand-path metrics of a run against hand-made cases."""
import numpy as np

from viscoarm.loop.metrics import hand_errors
from viscoarm.loop.run import Run


def _run(hand, hand_ref, t_move=None):
    n = len(hand)
    z = np.zeros((n, 2))
    return Run(t=np.arange(n) * 0.1, ref=z, ref_qd=z, q=z, q_true=z, qd_est=z, volts=z,
               parts={}, tau=z, hand=np.asarray(hand, float), hand_ref=np.asarray(hand_ref, float),
               status=np.zeros(n, np.int64), meta={} if t_move is None else {"t_move": t_move})


def test_hand_errors_of_a_known_offset():
    ref = np.zeros((20, 2))
    hand = ref.copy()
    hand[10:, 0] = 0.003                  # 3 mm off in x for the second half (t >= 1.0 s)
    e = hand_errors(_run(hand, ref, t_move=[0.0, 0.9]))
    assert e["hand_max_m"] == 0.003 and np.isclose(e["hand_final_m"], 0.003, rtol=1e-12)
    assert np.isclose(e["hand_rmse_m"], 0.003 / np.sqrt(2))
    assert e["hand_rmse_move_m"] == 0.0   # inside the window the hand was on target
    assert hand_errors(_run(ref, ref))["hand_rmse_m"] == 0.0
