"""The held-out benchmark: 30 reaches and paths no learner is trained or tuned on, shipped as data.

Made once by :func:`write_heldout` from :data:`DESIGN` and shipped in
``viscoarm/studies/data/heldout/`` (one CSV per case with the columns ``t, theta1, theta2,
omega1, omega2, alpha1, alpha2`` in s, rad, rad/s, rad/s^2 on the 0.01 s grid, and
``index.json`` with the design of each case), so the benchmark stays the same when the
trajectory code changes. :func:`load_heldout` reads it; a test checks the files against the
design and the limits. Each CSV is also a valid ``viscoarm run --trajectory`` file (the extra
columns are ignored there and the derivatives recomputed by the smoothing spline).

The design (:data:`DESIGN`), minimum-jerk hand movements with a 0.5 s rest before and 1.5 s after:

- ``reach``: 12 straight reaches from the default start posture (30 deg, 90 deg) in the
  directions 15, 45, ..., 345 deg, distances 2-10 cm, durations 0.6-2 s;
- ``curved``: 6 circular-arc paths from the same posture (chords every 60 deg, 4-9 cm,
  sagitta 1-2.5 cm either side);
- ``posture-b``: 6 reaches and paths from (60 deg, 75 deg), hand at (-0.041, 0.315) m;
- ``posture-c``: 6 reaches and paths from (-15 deg, 110 deg), hand at (0.176, 0.147) m.

No case is the default reach (45 deg, 8.5 cm, 1.5 s) or a reach of the excitation set
(:mod:`viscoarm.studies.excitation`: directions 0, 30, ... deg from three other posture
combinations or sizes).
"""
from __future__ import annotations

import csv
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from ..dynamics.rigid import forward_kinematics
from ..errors import InputFileError, ParameterError
from ..trajectories import Trajectory, curved_reach, reach

#: Rest before and after each movement [s] (assumed: the rest after the movement is part of
#: the test; the stuck error a dead zone leaves shows there).
HOLD = (0.5, 1.5)
COLUMNS = ("t", "theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2")
DATA = "data/heldout"


def _case(name, family, q_start, direction, distance, duration, bulge=0.0):
    return {"name": name, "family": family, "q_start_deg": list(q_start),
            "direction_deg": float(direction), "distance_m": float(distance),
            "duration_s": float(duration), "bulge_m": float(bulge)}


_A = (30.0, 90.0)
_B = (60.0, 75.0)
_C = (-15.0, 110.0)
#: The 30 cases (module docstring). Distances are of the chord for the curved ones.
DESIGN = tuple(
    [_case(f"reach-{d}deg", "reach", _A, d, dist, dur) for d, dist, dur in (
        (15, 0.06, 1.0), (45, 0.10, 1.6), (75, 0.04, 0.6), (105, 0.08, 1.2), (135, 0.02, 0.8),
        (165, 0.08, 1.5), (195, 0.06, 2.0), (225, 0.10, 1.4), (255, 0.03, 0.7),
        (285, 0.07, 1.8), (315, 0.05, 0.9), (345, 0.09, 1.3))]
    + [_case(f"curved-{d}deg", "curved", _A, d, dist, dur, b) for d, dist, dur, b in (
        (0, 0.07, 1.2, 0.015), (60, 0.05, 0.8, -0.010), (120, 0.09, 1.8, 0.025),
        (180, 0.06, 1.0, -0.020), (240, 0.08, 1.6, 0.015), (300, 0.04, 0.6, -0.010))]
    + [_case(f"b-{d}deg", "posture-b", _B, d, dist, dur, b) for d, dist, dur, b in (
        (0, 0.05, 1.0, 0.0), (60, 0.03, 0.6, 0.0), (120, 0.08, 1.4, 0.015),
        (180, 0.06, 2.0, 0.0), (240, 0.10, 1.2, -0.020), (300, 0.04, 0.8, 0.0))]
    + [_case(f"c-{d}deg", "posture-c", _C, d, dist, dur, b) for d, dist, dur, b in (
        (30, 0.07, 1.1, 0.0), (90, 0.04, 0.7, 0.010), (150, 0.09, 1.7, 0.0),
        (210, 0.02, 0.6, 0.0), (270, 0.06, 1.3, -0.015), (330, 0.08, 1.9, 0.0))])


def build_case(params, case: dict) -> Trajectory:
    """The trajectory of one design case (how the shipped files were made)."""
    q0 = tuple(math.radians(v) for v in case["q_start_deg"])
    a = math.radians(case["direction_deg"])
    disp = (case["distance_m"] * math.cos(a), case["distance_m"] * math.sin(a))
    kw = dict(t_hold_before=HOLD[0], t_hold_after=HOLD[1], name=case["name"])
    if case["bulge_m"]:
        return curved_reach(params, q0, disp, case["duration_s"], bulge=case["bulge_m"], **kw)
    return reach(params, q0, disp, case["duration_s"], **kw)


def write_heldout(folder, params) -> Path:
    """Write the benchmark files of :data:`DESIGN` into ``folder`` (done once; shipped)."""
    from ..fileio import atomic_write_json, atomic_write_text
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    index = []
    for case in DESIGN:
        tr = build_case(params, case)
        rows = [",".join(COLUMNS)]
        for k in range(len(tr.t)):
            rows.append(f"{tr.t[k]:.2f}," + ",".join(
                f"{v + 0.0:.12g}" for v in (*tr.q[k], *tr.qd[k], *tr.qdd[k])))
        atomic_write_text(folder / f"{case['name']}.csv", "\n".join(rows) + "\n")
        index.append({**case, "file": f"{case['name']}.csv", "t_move": tr.meta["t_move"],
                      "n_steps": len(tr.t)})
    atomic_write_json(folder / "index.json", {
        "format": "viscoarm-heldout", "version": 1, "hold_s": list(HOLD),
        "made_with": {"preset": params.name, "L1": params.arm.L1, "L2": params.arm.L2},
        "cases": index})
    return folder


def _folder():
    return resources.files("viscoarm.studies").joinpath(DATA)


def heldout_index() -> dict:
    """The shipped ``index.json`` (design of every case)."""
    return json.loads(_folder().joinpath("index.json").read_text())


def _read_case(text: str, name: str) -> np.ndarray:
    rows = list(csv.reader(text.splitlines()))
    if not rows or tuple(c.strip() for c in rows[0]) != COLUMNS:
        raise InputFileError(f"held-out case {name}: expected the header {','.join(COLUMNS)}, "
                             f"got {','.join(rows[0]) if rows else 'an empty file'}")
    try:
        return np.array([[float(v) for v in r] for r in rows[1:]])
    except ValueError as exc:
        raise InputFileError(f"held-out case {name}: expected numbers, got {exc}") from None


def load_heldout(params, *, quick: bool = False) -> list:
    """The held-out trajectories (every third case with ``quick``), validated against the
    joint and speed limits of ``params``.

    Returns
    -------
    list of Trajectory
        Named as the cases; ``meta`` holds the case's design, ``t_move`` [s] and
        ``"heldout": True``. ``hand`` is the forward kinematics of ``params``.
    """
    index = heldout_index()
    cases = index["cases"][::3] if quick else index["cases"]
    out = []
    a = params.arm
    for case in cases:
        data = _read_case(_folder().joinpath(case["file"]).read_text(), case["name"])
        t, q, qd, qdd = data[:, 0], data[:, 1:3], data[:, 3:5], data[:, 5:7]
        if not np.allclose(np.diff(t), params.sample_time, atol=1e-9):
            raise ParameterError(f"held-out case {case['name']}: expected the controller grid "
                                 f"of {params.sample_time} s, got steps of {np.diff(t)[0]:g} s")
        for j in range(2):
            if (q[:, j].min() < a.q_min[j] or q[:, j].max() > a.q_max[j]
                    or np.abs(qd[:, j]).max() > a.qd_max[j]):
                raise ParameterError(f"held-out case {case['name']}: expected joint {j + 1} "
                                     f"within the preset's angle and speed limits, got angles "
                                     f"[{q[:, j].min():.3f}, {q[:, j].max():.3f}] rad, speed "
                                     f"{np.abs(qd[:, j]).max():.3f} rad/s")
        meta = {k: case[k] for k in ("family", "q_start_deg", "direction_deg", "distance_m",
                                     "duration_s", "bulge_m")}
        meta.update(t_move=case["t_move"], heldout=True, q_start=q[0].tolist(),
                    q_end=q[-1].tolist())
        out.append(Trajectory(t=t, q=q, qd=qd, qdd=qdd, hand=forward_kinematics(q, params),
                              name=case["name"], meta=meta))
    return out


def heldout_path(name: str) -> str:
    """Absolute path of the shipped CSV of case ``name`` (for ``viscoarm run --trajectory``)."""
    return str(_folder().joinpath(f"{name}.csv"))


def heldout_digest() -> str:
    """SHA-256 of the shipped benchmark files (names and bytes), for cache keys."""
    import hashlib
    h = hashlib.sha256()
    folder = _folder()
    for name in sorted(p.name for p in folder.iterdir() if p.name.endswith((".csv", ".json"))):
        h.update(name.encode())
        h.update(b"\0")
        h.update(folder.joinpath(name).read_bytes())
    return h.hexdigest()
