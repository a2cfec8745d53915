"""Perturbation log: the data a joint viscoelasticity estimate is made from.

A log is a CSV file with a header row and one row per sample. Required columns (any order,
extra columns are ignored):

=========  ========  ===============================================================
column     unit      meaning
=========  ========  ===============================================================
t          s         sample time, strictly increasing
dq1, dq2   rad       shoulder / elbow angle minus the unperturbed angle (posture)
dqd1, dqd2 rad/s     angular velocity minus the unperturbed velocity
dqdd1,     rad/s^2   angular acceleration minus the unperturbed acceleration
dqdd2
dtau1,     N m       perturbation torque applied to the arm at each joint (positive in
dtau2                the direction of increasing angle), e.g. from the manipulandum's
                     force sensor mapped through J^T
=========  ========  ===============================================================

The estimators fit the linearised model (REFERENCE.md section 3)
``dtau = M dqdd + D dqd + R dq``. For a posture-maintenance experiment the "unperturbed" values
are the posture and zero; during movement subtract the unperturbed trajectory.

An optional JSON sidecar with the same name and the extension ``.json`` (``log.csv`` ->
``log.json``) holds what is not per-sample::

    {"format": "viscoarm-perturbation-log", "version": 1,
     "inertia": [[M11, M12], [M12, M22]],     # arm inertia at the posture [kg m^2]
     "posture": [q1, q2],                     # posture [rad] (information)
     ... anything else (a simulation adds "truth", "noise", "seed", "entry")}

Without ``inertia`` (no sidecar, no ``--inertia``) the inertia must be estimated with the other
parameters (``estimate_inertia=True``). Reading validates the file: missing columns, values that
are not finite numbers and non-increasing time are :class:`~viscoarm.errors.InputFileError`
naming the row (1 = first data row) and the column.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..fileio import (MAX_JSON_BYTES, atomic_write_text, check_output_path, is_existing_file,
                      read_input_text, require_file)

COLUMNS = ("t", "dq1", "dq2", "dqd1", "dqd2", "dqdd1", "dqdd2", "dtau1", "dtau2")
FORMAT = "viscoarm-perturbation-log"
#: Largest perturbation log read [bytes] and most data rows (assumed: 2e5 rows is half an hour at
#: 100 Hz; checked before parsing).
MAX_CSV_BYTES = 64 << 20
MAX_CSV_ROWS = 200_000


@dataclass
class PerturbationLog:
    """One perturbation experiment (module docstring for the meaning of each signal).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    dq : ndarray, shape (n, 2)
        Angle deviations [rad].
    dqd : ndarray, shape (n, 2)
        Velocity deviations [rad/s].
    dqdd : ndarray, shape (n, 2)
        Acceleration deviations [rad/s^2].
    dtau : ndarray, shape (n, 2)
        Perturbation torques [N m].
    inertia : ndarray, shape (2, 2) or None
        Arm inertia at the posture [kg m^2], if known.
    posture : ndarray, shape (2,) or None
        Posture [rad], if known.
    meta : dict
        Everything else of the sidecar (a simulation stores ``truth``, ``noise``, ``seed``).
    """

    t: np.ndarray
    dq: np.ndarray
    dqd: np.ndarray
    dqdd: np.ndarray
    dtau: np.ndarray
    inertia: np.ndarray | None = None
    posture: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return len(self.t)

    def sidecar(self) -> dict:
        """The JSON sidecar content."""
        out = {"format": FORMAT, "version": 1}
        if self.inertia is not None:
            out["inertia"] = np.asarray(self.inertia).tolist()
        if self.posture is not None:
            out["posture"] = np.asarray(self.posture).tolist()
        out.update({k: v for k, v in self.meta.items() if k not in out})
        return out

    def save(self, path) -> Path:
        """Write ``path`` (CSV) and its ``.json`` sidecar atomically (temp file + os.replace).

        Returns
        -------
        Path
            The CSV path.
        """
        path = Path(path)
        data = np.column_stack([self.t, self.dq, self.dqd, self.dqdd, self.dtau])
        lines = [",".join(COLUMNS)] + [",".join(repr(float(v)) for v in row) for row in data]
        for p in (path, sidecar_path(path)):       # both refused, or both written
            check_output_path(p, "perturbation log")
        atomic_write_text(path, "\n".join(lines) + "\n", what="perturbation log")
        atomic_write_text(sidecar_path(path), json.dumps(self.sidecar(), indent=1) + "\n",
                          what="perturbation log")
        return path

    @classmethod
    def load(cls, path) -> "PerturbationLog":
        """Same as :func:`read_log`."""
        return read_log(path)


def sidecar_path(path) -> Path:
    """``log.csv`` -> ``log.json``."""
    return Path(path).with_suffix(".json")




def _matrix2(value, what: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputFileError(f"{what}: expected [[M11, M12], [M21, M22]] [kg m^2], got {value!r}")
    if a.shape != (2, 2) or not np.all(np.isfinite(a)):
        raise InputFileError(f"{what}: expected a finite 2x2 matrix [kg m^2], got {value!r}")
    if abs(a[0, 1] - a[1, 0]) > 1e-9 * np.max(np.abs(a)) or np.linalg.eigvalsh(
            0.5 * (a + a.T))[0] <= 0:
        raise InputFileError(f"{what}: expected a symmetric positive definite inertia [kg m^2], "
                             f"got {a.tolist()!r}")
    return 0.5 * (a + a.T)


def read_log(path, *, require_sidecar: bool = False) -> PerturbationLog:
    """Read and validate a perturbation log (module docstring for the format).

    Parameters
    ----------
    path : str or Path
        CSV file; its ``.json`` sidecar is read if present.
    require_sidecar : bool
        Raise if there is no sidecar.

    Returns
    -------
    PerturbationLog

    Raises
    ------
    InputFileError
        Missing file or column, a value that is not a finite number (names row and column),
        time not strictly increasing (names the row), fewer than 10 rows, bad sidecar.
    """
    path = require_file(path, "perturbation log", "CSV")
    name = path.name
    content = read_input_text(path, what="perturbation log", kind="CSV",
                              max_bytes=MAX_CSV_BYTES, max_lines=MAX_CSV_ROWS + 1,
                              encoding="utf-8-sig")
    try:
        with io.StringIO(content, newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise InputFileError(f"{name}: expected a header row with columns "
                                     f"{', '.join(COLUMNS)}, got an empty file")
            missing = [c for c in COLUMNS if c not in header]
            if missing:
                raise InputFileError(f"{name}: missing column {missing[0]!r} (expected columns "
                                     f"{', '.join(COLUMNS)}), got {', '.join(header)}")
            col = {c: header.index(c) for c in COLUMNS}
            rows, rownums = [], []
            for r, row in enumerate(reader, start=1):
                if not row or all(not s.strip() for s in row):
                    continue
                vals = []
                for c in COLUMNS:
                    i = col[c]
                    text = row[i].strip() if i < len(row) else ""
                    try:
                        v = float(text)
                    except ValueError:
                        raise InputFileError(f"{name} row {r} column {c}: expected a number, "
                                             f"got {text!r}")
                    if not math.isfinite(v):
                        raise InputFileError(f"{name} row {r} column {c}: expected a finite "
                                             f"number, got {text!r}")
                    vals.append(v)
                rows.append(vals)
                rownums.append(r)
    except csv.Error as exc:
        raise InputFileError(f"{name}: expected CSV, got {exc}")
    if len(rows) < 10:
        raise InputFileError(f"{name}: expected at least 10 data rows, got {len(rows)}")
    data = np.array(rows)
    t = data[:, 0]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise InputFileError(f"{name} row {rownums[i]} column t: expected time increasing "
                             f"(> {t[i - 1]!r} s), got {t[i]!r}")
    inertia = posture = None
    meta: dict = {}
    side = sidecar_path(path)
    if is_existing_file(side):
        try:
            meta = json.loads(read_input_text(side, what="perturbation log sidecar",
                                              kind="JSON", max_bytes=MAX_JSON_BYTES))
        except ValueError as exc:   # JSONDecodeError, UnicodeDecodeError, > 4300 digits
            raise InputFileError(f"{side.name}: expected a JSON object, got invalid JSON ({exc})")
        if not isinstance(meta, dict):
            raise InputFileError(f"{side.name}: expected a JSON object, got {type(meta).__name__}")
        if "inertia" in meta:
            inertia = _matrix2(meta.pop("inertia"), f"{side.name}: inertia")
        if "posture" in meta:
            p = meta.pop("posture")
            try:
                posture = np.array(p, dtype=float)
            except (TypeError, ValueError, OverflowError):
                posture = None
            if posture is None or posture.shape != (2,) or not np.all(np.isfinite(posture)):
                raise InputFileError(f"{side.name}: posture: expected 2 finite angles [rad], got {p!r}")
        meta.pop("format", None)
        meta.pop("version", None)
    elif require_sidecar:
        raise InputFileError(f"{name}: expected a sidecar {side.name} with the inertia, got none")
    return PerturbationLog(t=t, dq=data[:, 1:3], dqd=data[:, 3:5], dqdd=data[:, 5:7],
                           dtau=data[:, 7:9], inertia=inertia, posture=posture, meta=meta)


def parse_inertia(text: str, what: str = "--inertia") -> np.ndarray:
    """``"M11,M12,M22"`` [kg m^2] -> symmetric 2x2 array (InputFileError if malformed)."""
    try:
        v = [float(s) for s in str(text).split(",")]
    except ValueError:
        raise InputFileError(f"{what}: expected three numbers M11,M12,M22 [kg m^2], got {text!r}")
    if len(v) != 3:
        raise InputFileError(f"{what}: expected three numbers M11,M12,M22 [kg m^2], got {text!r}")
    return _matrix2([[v[0], v[1]], [v[1], v[2]]], what)
