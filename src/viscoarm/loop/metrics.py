"""Tracking metrics: RMSE per link (paper eq. 60) and the ones users of tracking studies expect."""
from __future__ import annotations

import numpy as np


def rmse(ref, q) -> np.ndarray:
    """Root mean squared error per link, sqrt(1/n sum (f_i - y_i)^2) (paper eq. 60) [rad], (2,)."""
    e = np.asarray(ref, float) - np.asarray(q, float)
    return np.sqrt(np.mean(e**2, axis=0))


def quantisation_floor(counts_per_rev) -> np.ndarray:
    """RMSE of an ideal tracker seen through the encoders: LSB / sqrt(12) per link [rad]
    (1.1e-4 and 4.4e-4 rad for 16384 and 4096 counts/rev)."""
    lsb = 2 * np.pi / np.asarray(counts_per_rev, float)
    return lsb / np.sqrt(12.0)


def settling_time(t, e, t_end_move: float, band) -> np.ndarray:
    """Time after ``t_end_move`` [s] from which |e| stays within ``band`` [rad] per link (NaN if
    never)."""
    t = np.asarray(t)
    out = np.full(2, np.nan)
    for j in range(2):
        after = t >= t_end_move
        ok = np.abs(e[:, j]) <= np.asarray(band, float).reshape(-1)[j % np.size(band)]
        idx = np.nonzero(after)[0]
        if idx.size == 0:
            continue
        bad = idx[~ok[idx]]
        if bad.size == 0:
            out[j] = 0.0
        elif bad[-1] + 1 < len(t):
            out[j] = t[bad[-1] + 1] - t_end_move
    return out


def tracking_metrics(run) -> dict:
    """Metrics of a :class:`~viscoarm.loop.run.Run` as plain floats/lists.

    Keys: ``rmse`` [rad] (eq. 60), ``max_abs_error`` [rad], ``rmse_move`` [rad] (during the
    movement window of the trajectory, ``meta["t_move"] = [start, end]``), ``final_error`` [rad]
    (mean over the last 0.5 s), ``settling_time`` [s] (within 2 encoder counts after the move),
    ``quantisation_floor`` [rad] and ``rmse_over_floor`` [-].
    """
    e = run.ref - run.q
    out = {"rmse": rmse(run.ref, run.q).tolist(),
           "max_abs_error": np.max(np.abs(e), axis=0).tolist()}
    tm = run.meta.get("t_move")
    if tm:
        sel = (run.t >= tm[0]) & (run.t <= tm[1])
        # a run cut short (e.g. by a safety fault) may end before the movement starts
        out["rmse_move"] = (rmse(run.ref[sel], run.q[sel]).tolist() if sel.any()
                            else [float("nan")] * 2)
    last = run.t >= run.t[-1] - 0.5
    out["final_error"] = np.mean(e[last], axis=0).tolist()
    cpr = run.meta.get("counts_per_rev")
    if cpr:
        floor = quantisation_floor(cpr)
        out["quantisation_floor"] = floor.tolist()
        out["rmse_over_floor"] = (np.asarray(out["rmse"]) / floor).tolist()
        if tm:
            band = 2 * 2 * np.pi / np.asarray(cpr, float)
            out["settling_time"] = settling_time(run.t, e, tm[1], band).tolist()
    return out


def hand_errors(run) -> dict:
    """Hand-path tracking of a run [m]: ``hand_rmse_m`` (whole run), ``hand_max_m``,
    ``hand_rmse_move_m`` (during the movement window ``meta["t_move"]``, default the whole run)
    and ``hand_final_m`` (mean over the last 0.5 s) of ``|hand - hand_ref|``."""
    e = np.linalg.norm(run.hand - run.hand_ref, axis=1)
    tm = run.meta.get("t_move", [run.t[0], run.t[-1]])
    last = run.t >= run.t[-1] - 0.5
    move = (run.t >= tm[0]) & (run.t <= tm[1])
    return {"hand_rmse_m": float(np.sqrt(np.mean(e**2))), "hand_max_m": float(np.max(e)),
            "hand_rmse_move_m": float(np.sqrt(np.mean(e[move]**2))),
            "hand_final_m": float(np.mean(e[last]))}
