"""Training data of the SVR feedforward, as the paper logs it under PD control (section 4.2).

A :class:`Dataset` holds, per controller tick, the measured angles, the processed angular
velocities and accelerations, and the voltage applied to each motor driver. On disk it is a CSV
file with the columns :data:`CSV_COLUMNS` (SI units, one row per tick) and a JSON sidecar
``<stem>.json`` beside it holding the metadata::

    t, theta1, theta2, omega1, omega2, alpha1, alpha2, v1, v2
    [s] [rad]  [rad]   [rad/s] [rad/s] [rad/s^2] [rad/s^2] [V] [V]

Processing (:func:`dataset_from_arrays`): the paper filters link 2's angular velocity through
an RC filter because its encoder (1024 pulses/rev) makes the difference quotient noisy; link 1's
velocity (4096 pulses/rev) is used as measured unless ``fc_link1`` is given. Accelerations, used
only by the ``extended`` features, are the backward difference of the processed velocities
through the same kind of RC filter.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.velocity import rc_coefficient
from ..errors import InputFileError, ParameterError
from ..fileio import (MAX_JSON_BYTES, atomic_write_text, check_output_path, is_existing_file,
                      jsonable, read_input_text, require_file)
from .features import STATE_COLUMNS

#: Columns of a dataset CSV file, in the order they are written.
CSV_COLUMNS = ("t",) + STATE_COLUMNS + ("v1", "v2")
#: Largest dataset CSV read [bytes] and most data rows (assumed: 2e5 samples is over half an
#: hour of 100 Hz logs, twenty times the study's largest training set; checked before parsing).
MAX_CSV_BYTES = 64 << 20
MAX_CSV_ROWS = 200_000
#: Unit of every CSV column.
CSV_UNITS = {"t": "s", "theta1": "rad", "theta2": "rad", "omega1": "rad/s", "omega2": "rad/s",
             "alpha1": "rad/s^2", "alpha2": "rad/s^2", "v1": "V", "v2": "V"}
DATASET_FORMAT = "viscoarm-dataset"
DATASET_VERSION = 1

#: Default RC cutoff [Hz] of link 2's velocity filter. Assumed: the paper uses an RC filter but
#: gives no cutoff; 10 Hz keeps the default minimum-jerk reach (content below about 3 Hz) and
#: removes most quantisation noise of the 1024-pulse encoder at 100 Hz (REFERENCE.md section 5:
#: 5-20 Hz).
DEFAULT_FC = 10.0


def _as_float(a, name: str, shape_tail: tuple) -> np.ndarray:
    arr = np.array(a, dtype=float)   # copy: a Dataset owns its arrays
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(n,)" if not shape_tail else f"(n, {shape_tail[0]})"
        raise ParameterError(f"{name}: expected an array of shape {want}, got shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class Dataset:
    """Training data logged under PD control (paper section 4.2, Figure 8).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time [s], strictly increasing (controller grid ``k * sample_time``).
    q : ndarray, shape (n, 2)
        Measured angles (theta1, theta2) [rad].
    qd : ndarray, shape (n, 2)
        Measured angular velocities [rad/s]; link 2's through the RC filter (see
        :func:`dataset_from_arrays`).
    qdd : ndarray, shape (n, 2)
        Angular accelerations [rad/s^2] (filtered second difference; ``extended`` features only).
    volts : ndarray, shape (n, 2)
        Voltage applied to each motor driver [V] (the SVR's output).
    meta : dict
        JSON-serialisable metadata: source, filter cutoffs [Hz], params name, seed, trajectory
        name, ...

    The arrays are copied and made read-only on construction.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    volts: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        t = _as_float(self.t, "t", ())
        n = t.shape[0]
        arrays = {"t": t}
        for name in ("q", "qd", "qdd", "volts"):
            a = _as_float(getattr(self, name), name, (2,))
            if a.shape[0] != n:
                raise ParameterError(
                    f"{name}: expected {n} rows (the length of t), got {a.shape[0]}")
            arrays[name] = a
        if n < 2:
            raise ParameterError(f"dataset: expected at least 2 samples, got {n}")
        for name, a in arrays.items():
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                raise ParameterError(
                    f"{name}[{', '.join(map(str, bad[0]))}]: expected a finite number, "
                    f"got {a[tuple(bad[0])]!r}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0)) + 1
            raise ParameterError(
                f"t[{k}]: expected strictly increasing time (> {t[k - 1]!r}), got {t[k]!r}")
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "meta", dict(self.meta or {}))

    # ---- views ----
    @property
    def n_samples(self) -> int:
        """Number of samples (rows)."""
        return int(self.t.shape[0])

    def __len__(self) -> int:
        return self.n_samples

    @property
    def X(self) -> np.ndarray:
        """State matrix, shape (n, 6), columns :data:`~viscoarm.learning.features.STATE_COLUMNS`."""
        return np.column_stack([self.q, self.qd, self.qdd])

    @property
    def y(self) -> np.ndarray:
        """Learning target, the motor-driver voltages, shape (n, 2) [V]."""
        return np.array(self.volts)

    def table(self) -> np.ndarray:
        """All columns as one array, shape (n, 9), in :data:`CSV_COLUMNS` order."""
        return np.column_stack([self.t, self.q, self.qd, self.qdd, self.volts])

    # ---- files ----
    def save(self, path) -> Path:
        """Write the CSV file ``path`` and its JSON sidecar (see :func:`save_dataset`)."""
        return save_dataset(self, path)

    @classmethod
    def load(cls, path) -> "Dataset":
        """Read a dataset CSV and its sidecar (see :func:`load_dataset`)."""
        return load_dataset(path)

    def plot(self, axes=None):
        """Figure-8-style plot (see :func:`plot_dataset`)."""
        return plot_dataset(self, axes=axes)


# ---------------------------------------------------------------------------------------------
# signal processing
# ---------------------------------------------------------------------------------------------
def rc_filter(x, fc: float = DEFAULT_FC, dt: float = 0.01, *, axis: int = 0, y0=None) -> np.ndarray:
    """Discrete first-order RC low-pass filter (REFERENCE.md section 5).

    ``y_k = y_{k-1} + a (x_k - y_{k-1})``, ``a = Ts / (tau + Ts)``, ``tau = 1 / (2 pi fc)``
    (backward-Euler discretisation of ``tau y' + y = x``), evaluated with
    :func:`scipy.signal.lfilter`.

    Parameters
    ----------
    x : array_like
        Signal sampled every ``dt``, filtered along ``axis`` (any unit; ``y`` has the same).
    fc : float, default 10.0
        Cutoff frequency [Hz]. The 10 Hz default is assumed (paper gives no value, see
        :data:`DEFAULT_FC`).
    dt : float, default 0.01
        Sample time Ts [s] (paper: 0.01 s).
    axis : int, default 0
        Time axis of ``x``.
    y0 : float or array_like, optional
        Filter state before the first sample, ``y_{-1}``. Assumed default: ``x_0``, i.e. the
        filter starts in steady state, so a signal that is constant from the start (an arm at
        rest) passes unchanged instead of showing an artificial start-up transient.

    Returns
    -------
    ndarray
        Filtered signal, same shape as ``x``.
    """
    a = rc_coefficient(fc, dt)
    x = np.asarray(x, dtype=float)
    if x.shape[axis] == 0:
        return x.copy()
    x0 = np.take(x, [0], axis=axis)
    prev = x0 if y0 is None else np.broadcast_to(np.asarray(y0, dtype=float), x0.shape)
    # direct form II transposed: y_k = a x_k + z_{k-1}, z_k = (1 - a) y_k,
    # so z_{-1} = (1 - a) y_{-1}
    from scipy.signal import lfilter
    y, _ = lfilter([a], [1.0, -(1.0 - a)], x, axis=axis, zi=(1.0 - a) * prev)
    return y


def backward_difference(x, dt: float, *, axis: int = 0) -> np.ndarray:
    """``(x_k - x_{k-1}) / dt`` with ``x_{-1} = x_0`` (so the first sample is 0).

    Parameters
    ----------
    x : array_like
        Signal sampled every ``dt`` [unit].
    dt : float
        Sample time [s].
    axis : int, default 0
        Time axis.

    Returns
    -------
    ndarray
        Difference quotient [unit/s], same shape as ``x``.
    """
    x = np.asarray(x, dtype=float)
    return np.diff(x, axis=axis, prepend=np.take(x, [0], axis=axis)) / dt


def _uniform_dt(t: np.ndarray) -> float:
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.shape[0] - 1))
    worst = int(np.argmax(np.abs(steps - dt)))
    if not dt > 0 or abs(steps[worst] - dt) > 1e-6 * dt + 1e-12:
        raise ParameterError(
            f"t: expected a uniform sample time (the RC filter needs one), got a step of "
            f"{steps[worst]!r} s at sample {worst + 1} against a mean of {dt!r} s")
    return dt


def dataset_from_arrays(t, q, qd_raw, volts, *, fc_link2: float | None = DEFAULT_FC,
                        fc_link1: float | None = None, fc_accel: float | None = DEFAULT_FC,
                        meta: dict | None = None) -> Dataset:
    """Build a :class:`Dataset` from a logged PD run with the paper's processing (section 4.2).

    Parameters
    ----------
    t : array_like, shape (n,)
        Tick times [s], uniform sample time (e.g. ``k * 0.01``).
    q : array_like, shape (n, 2)
        Measured angles [rad] (encoder counts converted to angles).
    qd_raw : array_like, shape (n, 2), or None
        Unfiltered angular velocities [rad/s], normally the encoder backward difference
        ``(q_k - q_{k-1}) / Ts``. ``None``: computed here that way from ``q``. Do not pass an
        already filtered estimate (e.g. the controller's) unless the filters below are off.
    volts : array_like, shape (n, 2)
        Voltage applied to each motor driver [V] at each tick (DA command, feedforward plus
        feedback).
    fc_link2 : float or None, default 10.0
        RC cutoff [Hz] for link 2's velocity (paper section 4.2; value assumed, see
        :data:`DEFAULT_FC`). ``None``: no filter.
    fc_link1 : float or None, default None
        RC cutoff [Hz] for link 1's velocity. Default ``None``: link 1's velocity is used as
        measured, as in the paper, which filters only link 2 ("greatly affected by the
        measurement noise"; link 1's encoder has 4x the resolution).
    fc_accel : float or None, default 10.0
        RC cutoff [Hz] applied to the backward difference of the processed velocities, which
        gives ``qdd``. Assumed (not in the paper; ``qdd`` is only used by the ``extended``
        features). ``None``: the raw second difference.
    meta : dict, optional
        Metadata to keep (source, params name, seed, trajectory name, ...). The processing
        settings are added under ``meta["processing"]``.

    Returns
    -------
    Dataset
    """
    t = _as_float(t, "t", ())
    if t.shape[0] < 2:
        raise ParameterError(f"t: expected at least 2 samples, got {t.shape[0]}")
    dt = _uniform_dt(t)
    q = _as_float(q, "q", (2,))
    if qd_raw is None:
        qd_raw = backward_difference(q, dt)
        velocity_source = "backward difference of q"
    else:
        velocity_source = "given (qd_raw)"
    qd_raw = _as_float(qd_raw, "qd_raw", (2,))
    for name, a in (("q", q), ("qd_raw", qd_raw)):
        if a.shape[0] != t.shape[0]:
            raise ParameterError(f"{name}: expected {t.shape[0]} rows (the length of t), "
                                 f"got {a.shape[0]}")
    qd = qd_raw.copy()
    for j, fc in ((0, fc_link1), (1, fc_link2)):
        if fc is not None:
            qd[:, j] = rc_filter(qd_raw[:, j], fc, dt)
    qdd = backward_difference(qd, dt)
    if fc_accel is not None:
        qdd = rc_filter(qdd, fc_accel, dt)
    info = dict(meta or {})
    info["processing"] = {"sample_time": dt, "velocity": velocity_source,
                          "cutoff_link1": fc_link1, "cutoff_link2": fc_link2,
                          "cutoff_accel": fc_accel, "filter": "RC, y_k = y_k-1 + a (x_k - y_k-1)"}
    return Dataset(t=t, q=q, qd=qd, qdd=qdd, volts=volts, meta=info)


def concat(datasets) -> Dataset:
    """Join several excitation runs into one training set.

    Each run keeps its own processed signals; times are shifted so that ``t`` stays strictly
    increasing (each run starts one of its own sample steps after the previous run's end).

    Parameters
    ----------
    datasets : sequence of Dataset
        At least one.

    Returns
    -------
    Dataset
        ``meta = {"source": "concat", "parts": [meta of each], "segments": [[start, stop], ...]}``
        with row ranges of each part.
    """
    datasets = list(datasets)
    if not datasets or not all(isinstance(d, Dataset) for d in datasets):
        raise ParameterError(
            f"datasets: expected a non-empty sequence of Dataset, got {datasets!r:.80}")
    ts, segments, start = [], [], 0
    end = None
    for d in datasets:
        t = d.t
        if end is not None:
            t = t - t[0] + end + (t[1] - t[0])
        ts.append(t)
        end = t[-1]
        segments.append([start, start + d.n_samples])
        start += d.n_samples
    cat = lambda name: np.concatenate([getattr(d, name) for d in datasets])  # noqa: E731
    meta = {"source": "concat", "parts": [d.meta for d in datasets], "segments": segments}
    return Dataset(t=np.concatenate(ts), q=cat("q"), qd=cat("qd"), qdd=cat("qdd"),
                   volts=cat("volts"), meta=meta)


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------
def sidecar_path(path) -> Path:
    """The JSON sidecar of a dataset CSV: ``data.csv`` -> ``data.json``."""
    return Path(path).with_suffix(".json")


def to_json(obj, what: str) -> str:
    """JSON text of ``obj`` (numpy scalars/arrays and paths converted); ParameterError if not."""
    try:
        return json.dumps(obj, default=jsonable, indent=1, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{what}: expected JSON-serialisable values, got {exc}")


def save_dataset(ds: Dataset, path) -> Path:
    """Write ``ds`` as CSV (:data:`CSV_COLUMNS`, 17 significant digits) plus JSON sidecar.

    Both files are written atomically (temp file, then ``os.replace``); the CSV first, then the
    sidecar, which records the row count so that a CSV truncated later is detected on load.

    Parameters
    ----------
    ds : Dataset
    path : str or os.PathLike
        The CSV file; the sidecar is :func:`sidecar_path` of it.

    Returns
    -------
    pathlib.Path
        The CSV path.
    """
    path = Path(path)
    side = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "columns": list(CSV_COLUMNS),
            "units": CSV_UNITS, "n_samples": ds.n_samples, "meta": ds.meta}
    side_text = to_json(side, "dataset meta")
    buf = io.StringIO()
    np.savetxt(buf, ds.table(), fmt="%.17g", delimiter=",", header=",".join(CSV_COLUMNS),
               comments="")
    for p in (path, sidecar_path(path)):       # both refused, or both written
        check_output_path(p, "dataset file")
    atomic_write_text(path, buf.getvalue(), make_parents=False, what="dataset file")
    atomic_write_text(sidecar_path(path), side_text + "\n", make_parents=False,
                      what="dataset file")
    return path


def _read_sidecar(path: Path) -> dict | None:
    side = sidecar_path(path)
    if not is_existing_file(side):
        return None
    try:
        info = json.loads(read_input_text(side, what="dataset sidecar", kind="JSON",
                                          max_bytes=MAX_JSON_BYTES))
    except ValueError as exc:   # JSONDecodeError, UnicodeDecodeError, > 4300 digits
        raise InputFileError(
            f"{side}: expected a JSON dataset sidecar, got unreadable JSON ({exc})")
    if not isinstance(info, dict) or info.get("format") != DATASET_FORMAT:
        got = info.get("format") if isinstance(info, dict) else type(info).__name__
        raise InputFileError(f"{side} format: expected {DATASET_FORMAT!r}, got {got!r}")
    if info.get("version") != DATASET_VERSION:
        raise InputFileError(
            f"{side} version: expected {DATASET_VERSION}, got {info.get('version')!r}")
    if not isinstance(info.get("meta", {}), dict):
        raise InputFileError(f"{side} meta: expected a JSON object, got {info.get('meta')!r:.60}")
    return info


def load_dataset(path) -> Dataset:
    """Read a dataset CSV file and its JSON sidecar, validating every cell.

    Columns may come in any order and extra columns are ignored; every column of
    :data:`CSV_COLUMNS` must be present, every cell a finite number, ``t`` strictly increasing.
    A missing sidecar gives ``meta = {}`` (e.g. a log written by other software); a present one
    must be valid and its row count must match.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    Dataset

    Raises
    ------
    InputFileError
        Naming the file, the row (1-based data row and file line) and the column at fault.
    """
    path = require_file(path, "dataset file", "CSV")
    text = read_input_text(path, what="dataset file", kind="CSV", max_bytes=MAX_CSV_BYTES,
                           max_lines=MAX_CSV_ROWS + 1)
    try:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(io.StringIO(text)))
                if any(c.strip() for c in r)]
    except csv.Error as exc:
        raise InputFileError(f"{path}: expected CSV, got {exc}") from None
    if not rows:
        raise InputFileError(
            f"{path}: expected a header line {','.join(CSV_COLUMNS)}, got an empty file")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise InputFileError(f"{path} header: expected unique column names, got duplicates {dup}")
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise InputFileError(
            f"{path} header: expected columns {', '.join(CSV_COLUMNS)}, "
            f"missing {', '.join(missing)}")
    idx = [header.index(c) for c in CSV_COLUMNS]
    data = np.empty((len(rows) - 1, len(CSV_COLUMNS)))
    prev_t = -math.inf
    for r, (line, fields) in enumerate(rows[1:]):
        where = f"{path} row {r + 1} (line {line})"
        if len(fields) != len(header):
            raise InputFileError(f"{where}: expected {len(header)} fields, got {len(fields)}")
        for j, (c, k) in enumerate(zip(CSV_COLUMNS, idx)):
            cell = fields[k].strip()
            try:
                v = float(cell)
            except ValueError:
                raise InputFileError(
                    f"{where} column {c}: expected a number, got {cell!r}") from None
            if not math.isfinite(v):
                raise InputFileError(f"{where} column {c}: expected a finite number, got {cell!r}")
            data[r, j] = v
        if not data[r, 0] > prev_t:
            raise InputFileError(
                f"{where} column t: expected a time greater than {prev_t!r} s (strictly "
                f"increasing), got {data[r, 0]!r}")
        prev_t = data[r, 0]
    if data.shape[0] < 2:
        raise InputFileError(f"{path}: expected at least 2 data rows, got {data.shape[0]}")
    info = _read_sidecar(path)
    meta = {}
    if info is not None:
        if info.get("n_samples") != data.shape[0]:
            raise InputFileError(
                f"{path}: expected {info.get('n_samples')!r} data rows (from its sidecar "
                f"{sidecar_path(path).name}), got {data.shape[0]}")
        meta = info.get("meta", {})
    return Dataset(t=data[:, 0], q=data[:, 1:3], qd=data[:, 3:5], qdd=data[:, 5:7],
                   volts=data[:, 7:9], meta=meta)


# ---------------------------------------------------------------------------------------------
# plot
# ---------------------------------------------------------------------------------------------
def plot_dataset(ds: Dataset, axes=None):
    """Plot a dataset like the paper's Figure 8: voltage, angle and velocity of each link.

    Parameters
    ----------
    ds : Dataset
    axes : ndarray of matplotlib Axes, shape (3, 2), optional
        Rows: voltage [V], angle [rad], angular velocity [rad/s]; columns: link 1, link 2.
        Created (with their figure) when omitted.

    Returns
    -------
    ndarray of Axes, shape (3, 2)
        The axes; the figure is ``axes[0, 0].figure``.
    """
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(3, 2, sharex=True, figsize=(9.0, 7.0), constrained_layout=True)
        fig.suptitle(str(ds.meta.get("title", "Training data of link 1 and link 2")))
    axes = np.asarray(axes)
    if axes.shape != (3, 2):
        raise ParameterError(f"axes: expected an array of 3 x 2 Axes, got shape {axes.shape}")
    rows = (("volts", "voltage [V]"), ("q", "angle [rad]"), ("qd", "angular velocity [rad/s]"))
    for i, (name, label) in enumerate(rows):
        for j in range(2):
            ax = axes[i, j]
            ax.plot(ds.t, getattr(ds, name)[:, j], lw=1.0)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title(f"link {j + 1}")
            if i == 2:
                ax.set_xlabel("time [s]")
    return axes
