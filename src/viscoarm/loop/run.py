"""The result of one closed-loop run: :class:`Run` (arrays, metadata, save/load, plot).

Saved as two files: ``NAME.csv`` (one row per controller tick, columns below) and ``NAME.json``
(metadata: parameters, seed, version, controller description, faults). Both written atomically.

CSV columns: ``t`` [s]; ``ref1, ref2`` [rad]; ``refd1, refd2`` [rad/s]; ``q1, q2`` measured
(encoder) [rad]; ``q_true1, q_true2`` [rad] (NaN when the device does not report them);
``qd_est1, qd_est2`` [rad/s]; ``v1, v2`` commanded voltage [V]; ``<part>1, <part>2`` for each
controller component (``feedback``, ``feedforward``, ``operator``) [V]; ``tau1, tau2`` motor
torque [N m] (NaN if unknown); ``x, y`` hand and ``x_ref, y_ref`` target hand [m]; ``status``;
``counts1, counts2`` raw encoder counts when the run holds them; ``delta1, ..., deltaN`` the
modal tip deflections of link 2 [m] when the run holds them (a flexible simulated arm). Files
without the last two groups load as before.
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..fileio import (MAX_JSON_BYTES, atomic_write_json, atomic_write_text, check_output_path,
                      read_input_text)


#: Largest run CSV :meth:`Run.load` reads [bytes] (assumed: about 500 bytes per tick, so two
#: million ticks, the most any runner makes being a million).
MAX_RUN_BYTES = 1 << 30

@dataclass
class Run:
    """One closed-loop run, one row per controller tick (shape (n,) or (n, 2) arrays).

    Attributes
    ----------
    t : (n,) [s]; ref, ref_qd : (n, 2) [rad, rad/s] reference; q : (n, 2) [rad] measured angle;
    q_true : (n, 2) [rad]; qd_est : (n, 2) [rad/s] controller velocity estimate;
    volts : (n, 2) [V] commanded; parts : dict of (n, 2) [V] per controller component;
    tau : (n, 2) [N m] motor torque; hand, hand_ref : (n, 2) [m]; status : (n,) device flags;
    faults : list of dict; meta : dict; counts : (n, 2) int64 raw encoder counts, or None;
    modes : (n, n_modes) [m] modal tip deflections of link 2 (assumed modes, phi_j(L) = 1), or
    None (rigid arm, or a device that does not report them).

    Examples
    --------
    >>> import viscoarm as va
    >>> p = va.load_params("paper").replace(**{"arm.n_modes": 0})
    >>> traj = va.default_trajectory(p)
    >>> run = va.simulate(p, va.make_controller(p, traj, feedforward="mechanical"), traj)
    >>> run.t.shape, run.q.shape, sorted(run.parts)
    ((601,), (601, 2), ['feedback', 'feedforward', 'operator'])
    >>> bool(run.rmse().max() < 0.02)                        # rad per link, paper eq. 60
    True
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> csv_path, json_path = run.save(folder / "run")
    >>> bool((va.Run.load(csv_path).q == run.q).all())
    True
    """

    t: np.ndarray
    ref: np.ndarray
    ref_qd: np.ndarray
    q: np.ndarray
    q_true: np.ndarray
    qd_est: np.ndarray
    volts: np.ndarray
    parts: dict
    tau: np.ndarray
    hand: np.ndarray
    hand_ref: np.ndarray
    status: np.ndarray
    faults: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    counts: np.ndarray | None = None
    modes: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """Tracking error ref - q [rad], (n, 2)."""
        return self.ref - self.q

    def rmse(self) -> np.ndarray:
        """RMSE per link [rad] (paper eq. 60) between reference and measured angle, (2,)."""
        from .metrics import rmse
        return rmse(self.ref, self.q)

    def metrics(self) -> dict:
        """The standard metrics of :func:`viscoarm.loop.metrics.tracking_metrics`."""
        from .metrics import tracking_metrics
        return tracking_metrics(self)

    # -- persistence -----------------------------------------------------------------------
    def _columns(self) -> dict:
        cols = {"t": self.t}
        pairs = [("ref", self.ref), ("refd", self.ref_qd), ("q", self.q), ("q_true", self.q_true),
                 ("qd_est", self.qd_est), ("v", self.volts)]
        pairs += [(k, v) for k, v in self.parts.items()]
        pairs += [("tau", self.tau)]
        for name, arr in pairs:
            cols[f"{name}1"], cols[f"{name}2"] = arr[:, 0], arr[:, 1]
        cols["x"], cols["y"] = self.hand[:, 0], self.hand[:, 1]
        cols["x_ref"], cols["y_ref"] = self.hand_ref[:, 0], self.hand_ref[:, 1]
        cols["status"] = self.status
        if self.counts is not None:
            cols["counts1"], cols["counts2"] = self.counts[:, 0], self.counts[:, 1]
        if self.modes is not None:
            for j in range(self.modes.shape[1]):
                cols[f"delta{j + 1}"] = self.modes[:, j]
        return cols

    def to_csv_text(self) -> str:
        """The run as CSV text (see module docstring for the columns)."""
        cols = self._columns()
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cols.keys())
        data = np.column_stack([np.asarray(v, float) for v in cols.values()])
        # each value as repr(float), the shortest text that reads back to the same number
        # (a number never needs CSV quoting)
        return buf.getvalue() + "".join([",".join(map(repr, row)) + "\n"
                                         for row in data.tolist()])

    @staticmethod
    def paths(path) -> tuple[Path, Path]:
        """The CSV and JSON files of the run stem ``path`` (either file or the common stem)."""
        path = Path(path)
        base = path.with_suffix("") if path.suffix in (".csv", ".json") else path
        return base.with_suffix(".csv"), base.with_suffix(".json")

    def save(self, path) -> tuple[Path, Path]:
        """Write ``path`` with suffix .csv and .json (atomically); returns both paths."""
        csv_path, json_path = self.paths(path)
        meta = dict(self.meta)
        meta["faults"] = self.faults
        meta["parts"] = list(self.parts)
        # strict JSON: an open-loop run has no reference, its RMSE is null rather than NaN
        meta["rmse"] = [x if np.isfinite(x) else None for x in self.rmse().tolist()]
        for p in (csv_path, json_path):        # both refused or both written
            check_output_path(p, "run file")
        atomic_write_text(csv_path, self.to_csv_text(), what="run file")
        atomic_write_json(json_path, meta, what="run file")
        return csv_path, json_path

    @classmethod
    def load(cls, path) -> "Run":
        """Load a run saved by :meth:`save` (give either file or the common stem)."""
        path = Path(path)
        base = path.with_suffix("") if path.suffix in (".csv", ".json") else path
        csv_path, json_path = base.with_suffix(".csv"), base.with_suffix(".json")
        try:
            meta = json.loads(read_input_text(json_path, what="run file", kind="JSON",
                                              max_bytes=MAX_JSON_BYTES))
            raw = np.genfromtxt(io.StringIO(read_input_text(
                csv_path, what="run file", kind="CSV", max_bytes=MAX_RUN_BYTES)),
                delimiter=",", names=True)
        except ValueError as exc:
            raise InputFileError(f"run {base}: expected readable {csv_path.name} and "
                                 f"{json_path.name}, got {exc.__class__.__name__}: {exc}")
        raw = np.atleast_1d(raw)

        def pair(name):
            return np.column_stack([raw[f"{name}1"], raw[f"{name}2"]])
        parts = {k: pair(k) for k in meta.get("parts", [])}
        faults = meta.pop("faults", [])
        counts = pair("counts").astype(np.int64) if "counts1" in raw.dtype.names else None
        deltas = [nm for nm in raw.dtype.names if nm.startswith("delta") and nm[5:].isdigit()]
        deltas.sort(key=lambda nm: int(nm[5:]))
        modes = np.column_stack([raw[nm] for nm in deltas]) if deltas else None
        return cls(t=raw["t"], ref=pair("ref"), ref_qd=pair("refd"), q=pair("q"),
                   q_true=pair("q_true"), qd_est=pair("qd_est"), volts=pair("v"), parts=parts,
                   tau=pair("tau"), hand=np.column_stack([raw["x"], raw["y"]]),
                   hand_ref=np.column_stack([raw["x_ref"], raw["y_ref"]]),
                   status=raw["status"].astype(np.int64), faults=faults, meta=meta,
                   counts=counts, modes=modes)

    # -- animation -------------------------------------------------------------------------
    def animate(self, path, *, params=None, fps: float = 10.0, scale: float | None = None,
                dpi: int = 80, max_frames: int | None = None):
        """Write an animation of the arm (link 2 with its deflection, scaled, the scale
        shown) and the target to ``path`` (``.gif``; ``.mp4`` where matplotlib finds ffmpeg);
        see :func:`viscoarm.loop.animation.animate_runs`. Returns the path."""
        from .animation import animate_runs
        return animate_runs({self.meta.get("label", "run"): self}, path, params=params,
                            fps=fps, scale=scale, dpi=dpi, max_frames=max_frames)

    # -- plotting ---------------------------------------------------------------------------
    def plot(self, axes=None, *, label: str | None = None, show_ref: bool = True):
        """Angles (reference and measured) and voltages per link; returns the axes (2, 2)."""
        import matplotlib.pyplot as plt
        if axes is None:
            _, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, constrained_layout=True)
        axes = np.asarray(axes)
        lab = label or self.meta.get("label", "measured")
        for j in range(2):
            ax = axes[0, j]
            if show_ref:
                ax.plot(self.t, self.ref[:, j], "k--", lw=1.2, label="target")
            ax.plot(self.t, self.q[:, j], lw=1.2, label=lab)
            ax.set_ylabel(f"theta{j + 1} [rad]")
            ax.set_title(f"Link {j + 1}")
            ax.legend(loc="best", fontsize=8)
            ax2 = axes[1, j]
            ax2.plot(self.t, self.volts[:, j], lw=1.0, label=lab)
            ax2.set_ylabel(f"v{j + 1} [V]")
            ax2.set_xlabel("time [s]")
        return axes
