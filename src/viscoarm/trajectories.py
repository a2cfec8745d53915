"""Target trajectories on the controller grid (paper section 4.1, Figures 7 and 14).

The paper's target is a human-like point-to-point reach whose link motions combine into a
translational hand movement, starting and ending at the postures of the viscoelasticity
measurement (section 5.1). The paper gives neither the postures nor the profile; we use a
minimum-jerk straight hand path (Flash & Hogan 1985, J Neurosci 5:1688) turned into joint angles by
inverse kinematics (elbow-up branch, theta2 > 0), with holds before and after (REFERENCE.md
section 7, assumed):

- start posture q_start = (30 deg, 90 deg) = (0.5236, 1.5708) rad: hand at (0.0732, 0.2732) m;
- the hand moves +6 cm in x and +6 cm in y in 1.5 s after a 1 s hold, then holds 3.5 s (6 s);
- end posture (41.99 deg, 52.44 deg) = (0.7329, 0.9152) rad: hand at (0.1332, 0.3332) m
  (computed by ``inverse_kinematics``; a test checks these numbers).

Joint velocities and accelerations are exact: ``qd = J^-1 xd`` and
``qdd = J^-1 (xdd - Jdot qd)`` with the analytic Jacobian derivative; a test checks them against
dense finite differences of the angles.

Trajectories from CSV files (columns ``t, theta1, theta2`` in s, rad) are validated row by row
and their derivatives come from a smoothing spline (generalised cross-validation), so that noisy
recorded angles give smooth velocities and accelerations.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dynamics.rigid import forward_kinematics, inverse_kinematics, jacobian
from .csvinput import numeric_columns
from .errors import InputFileError, ParameterError, expect
from .fileio import atomic_write_text, read_input_text
from .params import Params

#: Default start posture (theta1, theta2) [rad] = (30 deg, 90 deg); assumed (REFERENCE.md s. 7).
Q_START = (math.radians(30.0), math.radians(90.0))

CSV_COLUMNS = ("t", "theta1", "theta2")
#: Longest trajectory file accepted [s] (assumed: the paper's reaches last seconds; the limit
#: turns a time column in ms, or a stray huge time, into an error instead of a grid of billions).
MAX_DURATION = 3600.0
#: Most controller ticks a trajectory file may give (assumed: 1 h at 100 Hz is 3.6e5; a million
#: ticks already make a run file of about 0.5 GB).
MAX_TICKS = 1_000_000
#: Largest trajectory file read [bytes] and most data rows (assumed: 2e5 rows is over half an
#: hour at 100 Hz or 200 s at 1 kHz; both are checked before any row is parsed, so a file of ten
#: million rows is refused in milliseconds instead of parsed for minutes).
MAX_CSV_BYTES = 16 << 20
MAX_CSV_ROWS = 200_000


@dataclass(frozen=True)
class Trajectory:
    """A joint-space reference on the controller grid.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time [s], ``t[k] = k * dt``.
    q, qd, qdd : ndarray, shape (n, 2)
        Joint angles [rad], velocities [rad/s], accelerations [rad/s^2].
    hand : ndarray, shape (n, 2)
        Hand (tip of link 2) position [m] by forward kinematics of ``q``.
    name : str
        Short label (``"default"``, ``"reach"``, ``"curved"``, the file name, ...).
    meta : dict
        JSON-serialisable extras; ``"t_move"`` = [start, end] of the movement [s] when known.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    hand: np.ndarray
    name: str = "trajectory"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = np.shape(self.t)[0] if np.ndim(self.t) == 1 else -1
        expect(n >= 2, "Trajectory.t", "a 1-D array of at least 2 times [s]", np.shape(self.t),
               ParameterError)
        for nm in ("q", "qd", "qdd", "hand"):
            expect(np.shape(getattr(self, nm)) == (n, 2), f"Trajectory.{nm}",
                   f"an array of shape ({n}, 2)", np.shape(getattr(self, nm)), ParameterError)

    @property
    def n_steps(self) -> int:
        """Number of samples n."""
        return int(len(self.t))

    @property
    def dt(self) -> float:
        """Grid spacing [s]."""
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    def to_csv(self, path) -> Path:
        """Write columns ``t, theta1, theta2`` (s, rad) to ``path`` atomically; returns the path."""
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(CSV_COLUMNS)
        for tk, (a, b) in zip(self.t, self.q):
            w.writerow([repr(float(tk)), repr(float(a)), repr(float(b))])
        return atomic_write_text(path, buf.getvalue(), make_parents=False, what="trajectory file")


# --------------------------------------------------------------------------- profiles
def minimum_jerk(tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash & Hogan 1985).

    Parameters
    ----------
    tau : array_like
        Normalised time in [0, 1] (clipped outside).

    Returns
    -------
    s, ds, dds : ndarray
        s and its first and second derivatives with respect to tau (dimensionless).
    """
    x = np.clip(np.asarray(tau, float), 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def jacobian_dot(q, qd, params) -> np.ndarray:
    """Time derivative of the hand Jacobian, dJ/dt [m/(rad s)], shape (..., 2, 2)."""
    a = params.arm if isinstance(params, Params) else params
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    t1, t12 = q[..., 0], q[..., 0] + q[..., 1]
    w1, w12 = qd[..., 0], qd[..., 0] + qd[..., 1]
    s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12)
    row0 = np.stack([-a.L1 * c1 * w1 - a.L2 * c12 * w12, -a.L2 * c12 * w12], -1)
    row1 = np.stack([-a.L1 * s1 * w1 - a.L2 * s12 * w12, -a.L2 * s12 * w12], -1)
    return np.stack([row0, row1], -2)


def _grid(total: float, dt: float) -> np.ndarray:
    expect(dt > 0 and math.isfinite(dt), "dt", "a positive sample time [s]", dt, ParameterError)
    expect(total > 0 and math.isfinite(total), "trajectory duration", "a positive time [s]",
           total, ParameterError)
    n = int(round(total / dt)) + 1
    return np.arange(n) * dt


def _check_limits(q, qd, params, what: str) -> None:
    a = params.arm
    lo, hi, vmax = np.asarray(a.q_min), np.asarray(a.q_max), np.asarray(a.qd_max)
    for j in range(2):
        if q[:, j].min() < lo[j] or q[:, j].max() > hi[j]:
            raise ParameterError(f"{what}: expected theta{j + 1} within [{lo[j]}, {hi[j]}] rad, "
                                 f"got range [{q[:, j].min():.4f}, {q[:, j].max():.4f}] rad")
        if np.abs(qd[:, j]).max() > vmax[j]:
            raise ParameterError(f"{what}: expected |theta{j + 1} velocity| <= {vmax[j]} rad/s, "
                                 f"got {np.abs(qd[:, j]).max():.4f} rad/s")


def from_hand_path(params: Params, t, x, xd, xdd, *, name: str, meta: dict | None = None,
                   elbow: float = 1.0) -> Trajectory:
    """Joint trajectory of a hand path by inverse kinematics, with exact derivatives.

    Parameters
    ----------
    params : Params
    t : ndarray, shape (n,)
        Time grid [s].
    x, xd, xdd : ndarray, shape (n, 2)
        Hand position [m], velocity [m/s], acceleration [m/s^2].
    name : str
    meta : dict, optional
    elbow : float
        +1 for the elbow-up branch theta2 > 0 (the default), -1 for the other.

    Returns
    -------
    Trajectory
        ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)``.

    Raises
    ------
    ParameterError
        Path out of reach, through a singularity, or beyond the joint or speed limits.
    """
    try:
        q = inverse_kinematics(x, params, elbow=elbow)
    except ValueError as exc:
        raise ParameterError(f"{name} hand path: {exc}") from None
    q = np.unwrap(q, axis=0)
    J = jacobian(q, params)
    det = np.linalg.det(J)
    scale = params.arm.L1 * params.arm.L2
    expect(np.min(np.abs(det)) > 1e-3 * scale, f"{name} hand path",
           "postures away from the straight-arm singularity (|det J| > 1e-3 L1 L2)",
           float(np.min(np.abs(det))), ParameterError)
    qd = np.linalg.solve(J, xd[..., None])[..., 0]
    rhs = xdd - (jacobian_dot(q, qd, params) @ qd[..., None])[..., 0]
    qdd = np.linalg.solve(J, rhs[..., None])[..., 0]
    _check_limits(q, qd, params, f"{name} trajectory")
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, hand=forward_kinematics(q, params), name=name,
                      meta=dict(meta or {}))


def _timing(t_hold_before, t_move, t_hold_after):
    for nm, v, lo in (("t_hold_before", t_hold_before, 0.0), ("t_move", t_move, None),
                      ("t_hold_after", t_hold_after, 0.0)):
        ok = math.isfinite(v) and (v > 0 if lo is None else v >= lo)
        expect(ok, nm, "a positive time [s]" if lo is None else "a time >= 0 [s]", v,
               ParameterError)


def reach(params: Params, q_start, displacement, duration: float, *, t_hold_before: float = 0.0,
          t_hold_after: float = 0.0, dt: float | None = None, name: str = "reach",
          elbow: float = 1.0) -> Trajectory:
    """Minimum-jerk straight-line hand reach from posture ``q_start``.

    Parameters
    ----------
    params : Params
    q_start : array_like, shape (2,)
        Start posture (theta1, theta2) [rad].
    displacement : array_like, shape (2,)
        Hand displacement (dx, dy) [m].
    duration : float
        Movement time [s].
    t_hold_before, t_hold_after : float
        Rest at the start and at the end [s].
    dt : float, optional
        Grid spacing [s] (default ``params.sample_time``).
    name : str
    elbow : float
        IK branch, +1 (theta2 > 0) by default.

    Returns
    -------
    Trajectory
        ``meta`` holds ``t_move`` [s], ``q_start``, ``q_end`` [rad], ``hand_start``,
        ``hand_end`` [m] and ``profile = "minimum-jerk"``.
    """
    _timing(t_hold_before, duration, t_hold_after)
    dt = params.sample_time if dt is None else float(dt)
    q_start = np.asarray(q_start, float)
    d = np.asarray(displacement, float)
    expect(q_start.shape == (2,) and np.all(np.isfinite(q_start)), "q_start",
           "two finite angles [rad]", q_start.tolist(), ParameterError)
    expect(d.shape == (2,) and np.all(np.isfinite(d)), "displacement", "two finite lengths [m]",
           d.tolist(), ParameterError)
    t = _grid(t_hold_before + duration + t_hold_after, dt)
    x0 = forward_kinematics(q_start, params)
    s, ds, dds = minimum_jerk((t - t_hold_before) / duration)
    x = x0 + s[:, None] * d
    xd = (ds / duration)[:, None] * d
    xdd = (dds / duration**2)[:, None] * d
    meta = {"t_move": [t_hold_before, t_hold_before + duration], "profile": "minimum-jerk",
            "path": "straight", "displacement": d.tolist()}
    traj = from_hand_path(params, t, x, xd, xdd, name=name, meta=meta, elbow=elbow)
    traj.meta.update(q_start=traj.q[0].tolist(), q_end=traj.q[-1].tolist(),
                     hand_start=traj.hand[0].tolist(), hand_end=traj.hand[-1].tolist())
    return traj


def default_trajectory(params: Params, *, q_start=Q_START, dx: float = 0.06, dy: float = 0.06,
                       t_hold_before: float = 1.0, t_move: float = 1.5, t_hold_after: float = 3.5,
                       dt: float | None = None) -> Trajectory:
    """The default study's reach (REFERENCE.md section 7; assumed, the paper gives none).

    From (30 deg, 90 deg) the hand moves (+6 cm, +6 cm) along a straight line, minimum jerk,
    in 1.5 s after a 1 s hold, then holds 3.5 s: 6 s in all, 601 samples at 0.01 s. The end
    posture is (0.7329, 0.9152) rad. See :func:`reach` for the parameters (lengths in m,
    times in s, angles in rad).

    Examples
    --------
    >>> from viscoarm.params import load_params
    >>> from viscoarm.trajectories import default_trajectory
    >>> traj = default_trajectory(load_params("paper"))
    >>> traj.q.shape, round(float(traj.t[-1]), 2)          # rad, s
    ((601, 2), 6.0)
    >>> traj.q[-1].round(4).tolist()
    [0.7329, 0.9152]
    """
    return reach(params, q_start, (dx, dy), t_move, t_hold_before=t_hold_before,
                 t_hold_after=t_hold_after, dt=dt, name="default")


def curved_reach(params: Params, q_start, displacement, duration: float, *,
                 bulge: float = 0.02, t_hold_before: float = 0.0, t_hold_after: float = 0.0,
                 dt: float | None = None, name: str = "curved", elbow: float = 1.0) -> Trajectory:
    """Hand reach along a circular arc, minimum jerk in arc length.

    The arc joins the start hand point and start + ``displacement``; its sagitta (largest
    distance from the chord) is ``|bulge|``, on the left of the chord direction for
    ``bulge > 0``. ``bulge = 0`` gives the straight reach of :func:`reach`.

    Parameters
    ----------
    params : Params
    q_start : array_like, shape (2,)
        Start posture [rad].
    displacement : array_like, shape (2,)
        Chord from start to end hand point [m].
    duration : float
        Movement time [s].
    bulge : float
        Signed sagitta [m]; ``|bulge|`` must be below half the chord length (arc under a
        half circle).
    t_hold_before, t_hold_after, dt, name, elbow
        As in :func:`reach`.
    """
    if bulge == 0.0:
        return reach(params, q_start, displacement, duration, t_hold_before=t_hold_before,
                     t_hold_after=t_hold_after, dt=dt, name=name, elbow=elbow)
    _timing(t_hold_before, duration, t_hold_after)
    dt = params.sample_time if dt is None else float(dt)
    d = np.asarray(displacement, float)
    c = float(np.hypot(*d))
    expect(c > 0, "displacement", "a non-zero chord [m]", d.tolist(), ParameterError)
    expect(math.isfinite(bulge) and abs(bulge) < c / 2, "bulge",
           f"|bulge| < half the chord ({c / 2:.4f} m)", bulge, ParameterError)
    h = abs(bulge)
    rho = (c**2 / 4 + h**2) / (2 * h)                      # circle radius [m]
    x0 = forward_kinematics(np.asarray(q_start, float), params)
    mid = x0 + d / 2
    nrm = np.array([-d[1], d[0]]) / c * np.sign(bulge)     # unit normal towards the bulge
    centre = mid - nrm * (rho - h)
    phi0 = math.atan2(*(x0 - centre)[::-1])
    half = math.asin(c / (2 * rho))                        # half the subtended angle
    dphi = -2 * half * np.sign(bulge)                      # bulge left -> turn clockwise
    t = _grid(t_hold_before + duration + t_hold_after, dt)
    s, ds, dds = minimum_jerk((t - t_hold_before) / duration)
    phi = phi0 + dphi * s
    w = dphi * ds / duration
    wd = dphi * dds / duration**2
    e_r = np.stack([np.cos(phi), np.sin(phi)], -1)
    e_t = np.stack([-np.sin(phi), np.cos(phi)], -1)
    x = centre + rho * e_r
    xd = rho * w[:, None] * e_t
    xdd = rho * wd[:, None] * e_t - rho * (w**2)[:, None] * e_r
    meta = {"t_move": [t_hold_before, t_hold_before + duration], "profile": "minimum-jerk",
            "path": "arc", "radius": rho, "bulge": bulge, "displacement": d.tolist()}
    traj = from_hand_path(params, t, x, xd, xdd, name=name, meta=meta, elbow=elbow)
    traj.meta.update(q_start=traj.q[0].tolist(), q_end=traj.q[-1].tolist(),
                     hand_start=traj.hand[0].tolist(), hand_end=traj.hand[-1].tolist())
    return traj


# --------------------------------------------------------------------------- CSV input
def _read_rows(path: Path) -> tuple[np.ndarray, int]:
    """Parse the CSV into an (m, 3) array in column order t, theta1, theta2."""
    text = read_input_text(path, what="trajectory file", kind="CSV", max_bytes=MAX_CSV_BYTES,
                           max_lines=MAX_CSV_ROWS + 1)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputFileError(f"trajectory file {path}: expected CSV, got {exc}") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    data = numeric_columns(rows, CSV_COLUMNS, what=f"trajectory file {path}",
                           cell_prefix=f"trajectory file {path.name}",
                           header_hint="a header line 't,theta1,theta2'",
                           columns_hint="columns t, theta1, theta2 (s, rad)")
    return data, len(rows) - 1


def load_trajectory_csv(path, params: Params, *, dt: float | None = None,
                        smoothing: float | None = None) -> Trajectory:
    """Read a trajectory file with columns ``t, theta1, theta2`` (s, rad).

    Validation (each failure is an :class:`InputFileError` naming the row, counted from 1
    after the header, and the column): numbers only, no NaN or inf, strictly increasing time,
    angles within ``params.arm.q_min``/``q_max``, speeds within ``params.arm.qd_max`` (speeds
    from the smoothed derivative, so encoder-like noise does not trip it).

    The time axis is shifted to start at 0 and resampled onto the controller grid
    ``k * dt`` up to the last row. Angles, velocities and accelerations are a cubic smoothing
    spline of the rows (``scipy.interpolate.make_smoothing_spline``) and its derivatives; the
    penalty is chosen by generalised cross-validation unless ``smoothing`` is given
    (``meta["smoothing_max_dev"]`` reports the largest change of an angle [rad]). On exact
    data the cross-validated spline moves angles by about 1e-5 rad and accelerations by a few
    per cent at the jerk jumps of a minimum-jerk reach; ``smoothing=0`` interpolates. The
    spline's natural end conditions (zero second derivative) bias the derivatives within a
    few tenths of a second of the first and last rows unless the arm is at rest there.

    Parameters
    ----------
    path : str or Path
    params : Params
    dt : float, optional
        Grid spacing [s] (default ``params.sample_time``).
    smoothing : float, optional
        Spline penalty ``lam`` [s^3] (0 interpolates); ``None`` for cross-validation.

    Returns
    -------
    Trajectory
    """
    path = Path(path)
    dt = params.sample_time if dt is None else float(dt)
    data, m = _read_rows(path)
    expect(m >= 5, f"trajectory file {path.name}", "at least 5 data rows", m, InputFileError)
    t_raw = data[:, 0]
    steps = np.diff(t_raw)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 2
        raise InputFileError(f"trajectory file {path.name} row {i} column t: expected a time "
                             f"greater than the previous row ({float(t_raw[i - 2])!r} s), got "
                             f"{float(t_raw[i - 1])!r}")
    span = float(t_raw[-1] - t_raw[0])
    if not span <= MAX_DURATION:
        raise InputFileError(f"trajectory file {path.name} column t: expected a duration of at "
                             f"most {MAX_DURATION:g} s (times in s), got {span!r} s")
    if span / dt >= MAX_TICKS:
        raise InputFileError(f"trajectory file {path.name}: expected at most {MAX_TICKS} ticks of "
                             f"{dt:g} s, got a duration of {span:g} s ({span / dt:.3g} ticks)")
    a = params.arm
    lo, hi, vmax = np.asarray(a.q_min), np.asarray(a.q_max), np.asarray(a.qd_max)
    for j, col in ((1, "theta1"), (2, "theta2")):
        out = np.flatnonzero((data[:, j] < lo[j - 1]) | (data[:, j] > hi[j - 1]))
        if out.size:
            i = int(out[0])
            raise InputFileError(f"trajectory file {path.name} row {i + 1} column {col}: "
                                 f"expected an angle within [{lo[j - 1]}, {hi[j - 1]}] rad, "
                                 f"got {float(data[i, j])!r}")
    from scipy.interpolate import make_smoothing_spline   # here: 0.3 s of import otherwise

    t0 = t_raw - t_raw[0]
    splines = []
    for j in (1, 2):
        try:
            splines.append(make_smoothing_spline(t0, data[:, j], lam=smoothing))
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise InputFileError(f"trajectory file {path.name} column theta{j}: expected "
                                 f"a smoothable signal, got {exc}") from None
    for j, sp in enumerate(splines):
        v = sp.derivative(1)(t0)
        over = np.flatnonzero(np.abs(v) > vmax[j])
        if over.size:
            i = int(over[0])
            raise InputFileError(f"trajectory file {path.name} row {i + 1} column theta{j + 1}: "
                                 f"expected a speed within {vmax[j]} rad/s, got {v[i]:.4g} rad/s")
    n = int(math.floor(t0[-1] / dt + 1e-9)) + 1
    expect(n >= 2, f"trajectory file {path.name}", f"a duration of at least one sample ({dt} s)",
           float(t0[-1]), InputFileError)
    t = np.arange(n) * dt
    q = np.stack([sp(t) for sp in splines], -1)
    qd = np.stack([sp.derivative(1)(t) for sp in splines], -1)
    qdd = np.stack([sp.derivative(2)(t) for sp in splines], -1)
    dev = float(max(np.max(np.abs(sp(t0) - data[:, j + 1])) for j, sp in enumerate(splines)))
    on_grid = bool(np.allclose(t0, np.arange(m) * dt, atol=1e-9 * max(1.0, t0[-1])))
    meta = {"source": str(path), "t_offset": float(t_raw[0]), "rows": m, "on_grid": on_grid,
            "smoothing": "gcv" if smoothing is None else float(smoothing),
            "smoothing_max_dev": dev}
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, hand=forward_kinematics(q, params),
                      name=path.stem, meta=meta)
