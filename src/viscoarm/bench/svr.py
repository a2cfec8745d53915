"""Speed of the SVR fast path against per-sample scikit-learn ``SVR.predict`` (one control tick).

Used by ``benchmarks/bench_svr.py`` (and by ``viscoarm bench``). A control tick needs the
feedforward voltage of both links at one reference state. Three ways are timed side by side,
interleaved within every repetition so that machine load affects them alike:

- ``fast``: :meth:`FastSVRPredictor.voltage(q, qd, qdd)`, the compiled path the controller
  calls per tick;
- ``svr_predict``: ``SVR.predict`` of each link on its one-row, already standardised feature
  array (the bare scikit-learn cost, no feature building);
- ``model_predict``: :meth:`SVRFeedforward.predict` on a one-row state matrix (features,
  standardisation and both ``SVR.predict`` calls).

Each is the median over ``repeats`` of the mean time per tick within a block of calls.
"""
from __future__ import annotations

import time

import numpy as np

from ..learning.svr import SVRFeedforward, from_dataset
from ..learning.synthetic import synthetic_dataset


def _per_call(fn, states, n_calls: int) -> float:
    m = len(states)
    t0 = time.perf_counter()
    for i in range(n_calls):
        fn(states[i % m])
    return (time.perf_counter() - t0) / n_calls


def bench_svr(repeats: int = 7, *, n_train: int = 600, n_calls: int = 2000,
              n_sklearn_calls: int = 200, features=("paper", "extended"), C: float = 0.1,
              seed: int = 0) -> dict:
    """Time the fast path and per-sample ``SVR.predict`` per control tick; check they agree.

    Parameters
    ----------
    repeats : int, default 7
        Repetitions; each times a block of every method, interleaved; medians are reported.
    n_train : int, default 600
        Training samples (600 = 6 s at 100 Hz, one default reach), synthetic data
        (:func:`~viscoarm.learning.synthetic.synthetic_dataset`).
    n_calls : int, default 2000
        Ticks per block for the fast path.
    n_sklearn_calls : int, default 200
        Ticks per block for the scikit-learn paths (about 100 us each).
    features : sequence of {"paper", "extended"}
        Feature sets to benchmark.
    C : float, default 0.1
        Regularisation (the paper's choice).
    seed : int, default 0
        Seed of the data.

    Returns
    -------
    dict
        ``{"n_train", "repeats", "results": {features: {"n_support" [S1, S2], "fast_us",
        "svr_predict_us", "model_predict_us" (median us per tick), "speedup_vs_svr_predict",
        "speedup_vs_model_predict", "max_abs_diff_V" (fast vs scikit-learn over ``n_check``
        random states, both batch and per tick), "n_check"}}}``.
    """
    ds = synthetic_dataset(n_train, seed=seed)
    X, y = from_dataset(ds)
    rng = np.random.default_rng(seed + 1)
    states = X + rng.normal(0.0, 0.05, X.shape) * X.std(axis=0)
    out = {"n_train": int(n_train), "repeats": int(repeats), "results": {}}
    for feats in features:
        model = SVRFeedforward(features=feats, C=C).fit(X, y)
        fast = model.fast_predictor()
        est = model.estimators_
        tick_states = [(s[0:2].copy(), s[2:4].copy(), s[4:6].copy()) for s in states[:256]]
        rows = [s[None, :].copy() for s in states[:256]]
        link_rows = [(model.link_features(r, 0), model.link_features(r, 1)) for r in rows]
        fast.voltage(*tick_states[0])                      # compile / load the cache

        def f_fast(s):
            return fast.voltage(*s)

        def f_svr(z):
            return est[0].predict(z[0]), est[1].predict(z[1])

        t_fast, t_svr, t_model = [], [], []
        for _ in range(max(1, int(repeats))):
            t_fast.append(_per_call(f_fast, tick_states, n_calls))
            t_svr.append(_per_call(f_svr, link_rows, n_sklearn_calls))
            t_model.append(_per_call(model.predict, rows, n_sklearn_calls))
        ref = model.predict(states)
        diff_batch = np.max(np.abs(fast.predict(states) - ref))
        per_tick = np.array([fast.voltage(s[0:2], s[2:4], s[4:6]) for s in states])
        diff_tick = np.max(np.abs(per_tick - ref))
        med = {k: float(np.median(v)) * 1e6 for k, v in
               (("fast_us", t_fast), ("svr_predict_us", t_svr), ("model_predict_us", t_model))}
        out["results"][feats] = {
            "n_support": model.n_support_.tolist(), **med,
            "speedup_vs_svr_predict": med["svr_predict_us"] / med["fast_us"],
            "speedup_vs_model_predict": med["model_predict_us"] / med["fast_us"],
            "max_abs_diff_V": float(max(diff_batch, diff_tick)), "n_check": int(len(states))}
    return out


def format_bench(result: dict) -> str:
    """Plain-text table of a :func:`bench_svr` result."""
    lines = [f"SVR feedforward, one control tick (both links), {result['n_train']} training "
             f"samples, medians of {result['repeats']} interleaved repetitions",
             f"{'features':<10}{'n_support':>12}{'fast [us]':>11}{'SVR.predict x2 [us]':>21}"
             f"{'model.predict [us]':>20}{'speed-up':>10}{'max |diff| [V]':>16}"]
    for feats, r in result["results"].items():
        lines.append(f"{feats:<10}{str(r['n_support']):>12}{r['fast_us']:>11.2f}"
                     f"{r['svr_predict_us']:>21.1f}{r['model_predict_us']:>20.1f}"
                     f"{r['speedup_vs_svr_predict']:>9.0f}x{r['max_abs_diff_V']:>16.2e}")
    lines.append("speed-up = per-sample SVR.predict (both links) / fast path")
    return "\n".join(lines)
