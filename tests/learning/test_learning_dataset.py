"""Datasets: RC filter against its recurrence and the continuous RC circuit, processing, files."""
from __future__ import annotations

import json
import math
import os

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from viscoarm.errors import InputFileError, ParameterError, ViscoarmError
import viscoarm.fileio.outputs as io_mod
from viscoarm.learning.dataset import (CSV_COLUMNS, Dataset, backward_difference, concat,
                                       dataset_from_arrays, load_dataset, plot_dataset,
                                       rc_coefficient, rc_filter, save_dataset, sidecar_path)
from viscoarm.learning.synthetic import synthetic_dataset


def rc_loop(x, fc, dt, y_prev):
    """The recurrence of REFERENCE.md section 5, written out."""
    tau = 1.0 / (2.0 * math.pi * fc)
    a = dt / (tau + dt)
    y = np.empty_like(x, dtype=float)
    for k in range(len(x)):
        y_prev = y_prev + a * (x[k] - y_prev)
        y[k] = y_prev
    return y


# ---------------------------------------------------------------- RC filter
def test_rc_filter_equals_recurrence():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 2))
    y = rc_filter(x, 10.0, 0.01)
    for j in range(2):
        np.testing.assert_allclose(y[:, j], rc_loop(x[:, j], 10.0, 0.01, x[0, j]), rtol=0, atol=1e-13)
    y0 = rc_filter(x[:, 0], 7.0, 0.002, y0=0.0)
    np.testing.assert_allclose(y0, rc_loop(x[:, 0], 7.0, 0.002, 0.0), rtol=0, atol=1e-13)


def test_rc_coefficient_value():
    # tau = 1 / (2 pi 10) = 15.915 ms, a = 10 / 25.915
    assert rc_coefficient(10.0, 0.01) == pytest.approx(0.01 / (1 / (20 * math.pi) + 0.01), rel=1e-15)
    assert rc_coefficient(10.0, 0.01) == pytest.approx(0.38587, abs=1e-5)


def test_rc_step_response_matches_continuous_circuit():
    # small dt: the discrete filter approaches tau y' + y = x, y = 1 - exp(-t / tau)
    fc, dt = 5.0, 1e-5
    t = np.arange(1, 20001) * dt
    y = rc_filter(np.ones_like(t), fc, dt, y0=0.0)
    tau = 1 / (2 * math.pi * fc)
    np.testing.assert_allclose(y, 1 - np.exp(-t / tau), atol=5 * dt / tau)
    # exact discrete step response: 1 - (1 - a)^(k + 1)
    a = rc_coefficient(fc, dt)
    np.testing.assert_allclose(y[:50], 1 - (1 - a) ** np.arange(1, 51), rtol=1e-12)


def test_rc_gain_at_cutoff_is_minus_3db():
    fc, dt = 10.0, 1e-4
    t = np.arange(0, 2.0, dt)
    y = rc_filter(np.sin(2 * np.pi * fc * t), fc, dt)
    amp = np.max(np.abs(y[t > 1.0]))
    assert amp == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_rc_constant_passes_unchanged_and_bad_cutoff():
    np.testing.assert_array_equal(rc_filter(np.full(50, 0.3), 10.0, 0.01), np.full(50, 0.3))
    for bad in (0.0, -1.0, float("nan"), float("-inf")):
        with pytest.raises(ParameterError, match="fc"):
            rc_filter(np.ones(5), bad, 0.01)
    x = np.sin(np.arange(20.0))                   # an infinite cut-off does not filter
    np.testing.assert_array_equal(rc_filter(x, float("inf"), 0.01), x)
    with pytest.raises(ParameterError, match="dt"):
        rc_filter(np.ones(5), 10.0, 0.0)


# ---------------------------------------------------------------- processing
def _pd_like_log(n=400, dt=0.01, seed=0):
    """A minimum-jerk-like motion, quantised like the encoders (16384 and 4096 counts/rev)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    s = np.clip((t - 0.5) / 2.0, 0, 1)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    q_true = np.column_stack([0.52 + 0.4 * shape, 1.57 - 0.6 * shape])
    res = 2 * np.pi / np.array([16384, 4096])
    q = np.round(q_true / res) * res
    volts = rng.normal(0, 0.5, (n, 2))
    return t, q, q_true, volts


def test_dataset_from_arrays_paper_processing():
    t, q, q_true, volts = _pd_like_log()
    dt = 0.01
    ds = dataset_from_arrays(t, q, None, volts, fc_link2=10.0, meta={"trajectory": "reach"})
    raw = backward_difference(q, dt)
    np.testing.assert_allclose(raw[1:], np.diff(q, axis=0) / dt)
    assert np.all(raw[0] == 0)
    np.testing.assert_array_equal(ds.qd[:, 0], raw[:, 0])                 # link 1: as measured
    np.testing.assert_allclose(ds.qd[:, 1], rc_loop(raw[:, 1], 10.0, dt, raw[0, 1]), atol=1e-12)
    np.testing.assert_allclose(ds.qdd, rc_filter(backward_difference(ds.qd, dt), 10.0, dt))
    assert ds.meta["trajectory"] == "reach"
    assert ds.meta["processing"]["cutoff_link2"] == 10.0
    assert ds.meta["processing"]["cutoff_link1"] is None
    np.testing.assert_array_equal(ds.volts, volts)
    # the filter removes quantisation noise of link 2's velocity: its error against the true
    # velocity (delayed by the filter) is smaller than the raw difference's
    v_true = backward_difference(q_true, dt)[:, 1]
    err_raw = np.std(raw[:, 1] - v_true)
    err_f = np.std(ds.qd[:, 1] - rc_filter(v_true, 10.0, dt))
    assert err_f < 0.5 * err_raw


def test_dataset_from_arrays_given_velocity_and_options():
    t, q, _, volts = _pd_like_log(100)
    qd = np.random.default_rng(1).normal(size=(100, 2))
    ds = dataset_from_arrays(t, q, qd, volts, fc_link2=None, fc_link1=None, fc_accel=None)
    np.testing.assert_array_equal(ds.qd, qd)
    np.testing.assert_allclose(ds.qdd, backward_difference(qd, 0.01))
    ds1 = dataset_from_arrays(t, q, qd, volts, fc_link1=5.0)
    np.testing.assert_allclose(ds1.qd[:, 0], rc_filter(qd[:, 0], 5.0, 0.01))


def test_dataset_from_arrays_rejects_nonuniform_time():
    t, q, _, volts = _pd_like_log(50)
    t = t.copy()
    t[20] += 0.003
    with pytest.raises(ParameterError, match="uniform"):
        dataset_from_arrays(t, q, None, volts)


# ---------------------------------------------------------------- Dataset object
def test_dataset_validation():
    n = 10
    ok = dict(t=np.arange(n) * 0.01, q=np.zeros((n, 2)), qd=np.zeros((n, 2)),
              qdd=np.zeros((n, 2)), volts=np.zeros((n, 2)))
    ds = Dataset(**ok)
    assert len(ds) == n and ds.X.shape == (n, 6) and ds.y.shape == (n, 2)
    with pytest.raises(ValueError):
        ds.q[0, 0] = 1.0                       # read-only
    with pytest.raises(ParameterError, match="volts"):
        Dataset(**{**ok, "volts": np.zeros((n, 3))})
    with pytest.raises(ParameterError, match="q"):
        Dataset(**{**ok, "q": np.zeros((n - 1, 2))})
    bad_t = ok["t"].copy()
    bad_t[4] = bad_t[3]
    with pytest.raises(ParameterError, match=r"t\[4\]"):
        Dataset(**{**ok, "t": bad_t})
    nan_q = ok["q"].copy()
    nan_q[2, 1] = np.nan
    with pytest.raises(ParameterError, match=r"q\[2, 1\]"):
        Dataset(**{**ok, "q": nan_q})


def test_concat():
    a, b = synthetic_dataset(30, seed=1), synthetic_dataset(20, seed=2)
    c = concat([a, b])
    assert len(c) == 50
    assert np.all(np.diff(c.t) > 0)
    np.testing.assert_array_equal(c.q[:30], a.q)
    np.testing.assert_array_equal(c.volts[30:], b.volts)
    np.testing.assert_allclose(np.diff(c.t)[29], 0.01)
    assert c.meta["segments"] == [[0, 30], [30, 50]]
    assert c.meta["parts"][1]["seed"] == 2
    with pytest.raises(ParameterError):
        concat([])


# ---------------------------------------------------------------- files
def test_save_load_round_trip_exact(tmp_path):
    ds = synthetic_dataset(40, seed=5)
    ds = Dataset(t=ds.t, q=ds.q, qd=ds.qd, qdd=ds.qdd, volts=ds.volts,
                 meta={"source": "synthetic", "seed": np.int64(5), "cutoff": 10.0})
    p = save_dataset(ds, tmp_path / "train.csv")
    assert sidecar_path(p) == tmp_path / "train.json"
    header = p.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS) == "t,theta1,theta2,omega1,omega2,alpha1,alpha2,v1,v2"
    back = load_dataset(p)
    for name in ("t", "q", "qd", "qdd", "volts"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
    assert back.meta == {"source": "synthetic", "seed": 5, "cutoff": 10.0}
    side = json.loads(sidecar_path(p).read_text())
    assert side["format"] == "viscoarm-dataset" and side["version"] == 1
    assert side["units"]["v1"] == "V" and side["n_samples"] == 40
    assert sorted(os.listdir(tmp_path)) == ["train.csv", "train.json"]   # no temp files left


def _write(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return path


def _rows(n=5):
    return [[0.01 * k] + [0.1 * k] * 8 for k in range(n)]


@pytest.mark.parametrize("mutate, match", [
    (lambda h, r: (h[:3] + h[4:], [x[:3] + x[4:] for x in r]), "missing omega1"),
    (lambda h, r: (h, r[:2] + [r[2][:5] + ["nan"] + r[2][6:]] + r[3:]),
     r"row 3 \(line 4\) column alpha1: expected a finite number"),
    (lambda h, r: (h, r[:1] + [r[1][:8] + ["abc"]] + r[2:]), r"row 2 \(line 3\) column v2: expected a number"),
    (lambda h, r: (h, r[:3] + [[0.0] + r[3][1:]] + r[4:]), r"row 4 \(line 5\) column t: expected a time greater"),
    (lambda h, r: (h, r[:2] + [r[2][:7]] + r[3:]), r"row 3 \(line 4\): expected 9 fields, got 7"),
    (lambda h, r: (h + ["t"], [x + [1.0] for x in r]), "duplicates"),
    (lambda h, r: (h, r[:1]), "at least 2 data rows"),
])
def test_load_rejects_bad_csv(tmp_path, mutate, match):
    h, r = mutate(list(CSV_COLUMNS), [list(x) for x in _rows()])
    p = _write(tmp_path / "bad.csv", h, r)
    with pytest.raises(InputFileError, match=match) as exc:
        load_dataset(p)
    assert "\n" not in str(exc.value)
    assert isinstance(exc.value, ViscoarmError) and exc.value.exit_code == 2


def test_load_other_software_csv_without_sidecar(tmp_path):
    order = ["v2", "v1", "t", "extra"] + list(CSV_COLUMNS[1:7])
    rows = [[2.0 + k, 1.0 + k, 0.01 * k, 99] + [0.5 * k] * 6 for k in range(4)]
    p = _write(tmp_path / "log.csv", [" " + c for c in order], rows)
    ds = load_dataset(p)
    assert ds.meta == {}
    np.testing.assert_array_equal(ds.volts[:, 1], [2, 3, 4, 5])
    np.testing.assert_array_equal(ds.t, [0, 0.01, 0.02, 0.03])


def test_load_checks_sidecar(tmp_path):
    p = save_dataset(synthetic_dataset(10), tmp_path / "d.csv")
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-2]) + "\n")                     # truncated CSV
    with pytest.raises(InputFileError, match="expected 10 data rows"):
        load_dataset(p)
    save_dataset(synthetic_dataset(10), p)
    side = sidecar_path(p)
    side.write_text(side.read_text().replace('"version": 1', '"version": 7'))
    with pytest.raises(InputFileError, match="version: expected 1, got 7"):
        load_dataset(p)
    side.write_text("{not json")
    with pytest.raises(InputFileError, match="JSON"):
        load_dataset(p)
    with pytest.raises(InputFileError, match="existing"):
        load_dataset(tmp_path / "none.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(InputFileError, match="empty"):
        load_dataset(tmp_path / "empty.csv")


def test_interrupted_write_keeps_old_file(tmp_path, monkeypatch):
    p = save_dataset(synthetic_dataset(10, seed=1), tmp_path / "d.csv")
    before = p.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(io_mod.os, "replace", boom)
    with pytest.raises(OSError):
        save_dataset(synthetic_dataset(20, seed=2), p)
    assert p.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["d.csv", "d.json"]


# ---------------------------------------------------------------- plot
def test_plot_dataset_like_figure_8():
    ds = synthetic_dataset(50)
    axes = plot_dataset(ds)
    assert axes.shape == (3, 2)
    assert "[V]" in axes[0, 0].get_ylabel() and "[rad]" in axes[1, 1].get_ylabel()
    assert "[rad/s]" in axes[2, 0].get_ylabel() and "[s]" in axes[2, 1].get_xlabel()
    np.testing.assert_array_equal(axes[1, 1].lines[0].get_ydata(), ds.q[:, 1])
    np.testing.assert_array_equal(axes[0, 0].lines[0].get_ydata(), ds.volts[:, 0])
    import matplotlib.pyplot as plt
    plt.close(axes[0, 0].figure)
    with pytest.raises(ParameterError, match="axes"):
        plot_dataset(ds, axes=np.empty((2, 2), dtype=object))
