"""``viscoarm simulate``: the simulated equipment open loop from a voltage profile, or under a
plain PD controller on a trajectory.

Open loop::

    viscoarm simulate --voltages profile.csv [--preset P] [--seed N] [--modes N] [--dt DT]
                      [--q0 TH1 TH2] --out runs/open

The profile (columns ``t, v1, v2`` in s and V; other columns ignored) is shifted to start at
t = 0 and applied on the command grid ``k * dt`` (default: the preset's sample time) with a
zero-order hold: at tick k the command is the last row with ``t <= k dt``; the run lasts up to
the last row's time.

Closed loop under PD::

    viscoarm simulate --pd [--trajectory traj.csv] [--kp KP1 KP2] [--kd KD1 KD2] --out runs/pd

``tau = KP e + KD ed`` per joint with ``e = q_ref - q`` from the encoders and ``ed`` from the
encoder difference through an RC filter at ``--fc`` (10 Hz); the torque becomes volts through the
known chain ``v = tau / (Kt servo_gain buffer_gain)`` (no dead-zone compensation: a *plain* PD).
The trajectory is ``viscoarm.trajectories.default_trajectory`` unless ``--trajectory``
gives a CSV (columns ``t, theta1, theta2``).

Both write ``OUT.csv`` (one row per tick: time, reference, voltages, motor torques, measured and
true angles, encoder counts, status) and ``OUT.json`` (parameters, seed, version, options) through
:meth:`viscoarm.loop.run.Run.save` (atomic). Both run through :func:`viscoarm.simulate` with
the reference engine (the runner driving a ``SimulatedArm`` through the I/O protocol), so its
blow-up rule holds here too: a preset whose simulated state blows up writes nothing. Bad input
ends with one line on stderr and exit code 2.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import click
import numpy as np

from ..csvinput import numeric_columns
from ..errors import InputFileError, ParameterError, expect
from ..fileio import read_input_text
from ..params import MAX_MODES
from ..loop.run import Run
from .common import check_out_file
from .main import cli

#: Voltage profile columns (s, V, V).
VOLTAGE_COLUMNS = ("t", "v1", "v2")
#: Longest voltage profile accepted [s] (assumed, as trajectories.MAX_DURATION: a time column in
#: ms or a stray huge time is an error, not a grid of billions of ticks).
MAX_DURATION = 3600.0
#: Most ticks of an open-loop run (assumed: a million ticks already make a ~0.5 GB run file).
MAX_TICKS = 1_000_000
#: Largest voltage profile read [bytes] and most data rows (assumed, as the trajectory files':
#: checked before parsing).
MAX_CSV_BYTES = 16 << 20
MAX_CSV_ROWS = 200_000
#: Default PD design (assumed): closed-loop natural frequency [Hz] and damping ratio [-] of each
#: joint on the nominal inertias (paper eq. 57). 3 Hz leaves the 10 Hz velocity filter and the
#: one-sample delay of a 100 Hz loop a comfortable phase margin.
PD_BANDWIDTH_HZ = 3.0
PD_DAMPING = 0.7


# ----------------------------------------------------------------------------------- input
def load_voltage_profile(path) -> tuple[np.ndarray, np.ndarray, float]:
    """Read and validate a voltage profile CSV.

    Parameters
    ----------
    path : str or Path
        CSV with a header naming the columns ``t`` [s], ``v1``, ``v2`` [V] (any order, other
        columns ignored), one row per command change.

    Returns
    -------
    t : ndarray, shape (m,)
        Times [s] shifted to start at 0, strictly increasing.
    v : ndarray, shape (m, 2)
        Command voltages [V].
    t_offset : float
        The first row's original time [s].

    Raises
    ------
    InputFileError
        One line naming the file, the row (counted from 1 after the header) and the column,
        what was expected and what was found.
    """
    path = Path(path)
    text = read_input_text(path, what="voltage file", kind="CSV", max_bytes=MAX_CSV_BYTES,
                           max_lines=MAX_CSV_ROWS + 1)
    try:
        rows = [r for r in csv.reader(io.StringIO(text, newline="")) if any(c.strip() for c in r)]
    except csv.Error as exc:
        raise InputFileError(f"voltage file {path}: expected CSV, got {exc}") from None
    data = numeric_columns(rows, VOLTAGE_COLUMNS, what=f"voltage file {path.name}",
                           cell_prefix=f"voltage file {path.name}",
                           header_hint="a header line 't,v1,v2'",
                           columns_hint="columns t, v1, v2 (s, V)",
                           units={"t": "s", "v1": "V", "v2": "V"})
    m = len(data)
    expect(m >= 2, f"voltage file {path.name}", "at least 2 data rows", m, InputFileError)
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 2
        raise InputFileError(f"voltage file {path.name} row {i} column t: expected a time "
                             f"greater than the previous row ({float(t[i - 2])!r} s), got {float(t[i - 1])!r}")
    span = float(t[-1] - t[0])
    if not span <= MAX_DURATION:
        raise InputFileError(f"voltage file {path.name} column t: expected a duration of at most "
                             f"{MAX_DURATION:g} s (times in s), got {span!r} s")
    return t - t[0], data[:, 1:], float(t[0])


def hold_on_grid(t, v, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold of a profile ``(t (m,), v (m, 2))`` on the grid ``k dt`` up to ``t[-1]``.

    Returns the grid (n,) [s] and the command per tick (n, 2) [V]: the last row with
    ``t_i <= k dt`` (times within 1e-9 dt count as reached).
    """
    n = int(math.floor(t[-1] / dt + 1e-9)) + 1
    grid = np.arange(n) * dt
    row = np.searchsorted(t, grid + 1e-9 * dt, side="right") - 1
    return grid, v[row]


# ----------------------------------------------------------------------------------- controllers
@dataclass
class _Reference:
    """Minimal trajectory for the runner (duck-typed ``Trajectory``)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    hand: np.ndarray
    name: str
    meta: dict = field(default_factory=dict)


class VoltagePlayback:
    """Controller that plays a precomputed command per tick, whatever the arm does."""

    label = "open-loop"

    def __init__(self, volts):
        self.volts = np.asarray(volts, float)

    def reset(self, q0) -> None:  # noqa: ARG002
        """Nothing to reset."""

    def step(self, k: int, q_meas):  # noqa: ARG002
        """Command of tick ``k`` [V] (2,) and no parts."""
        return self.volts[k], {}

    def describe(self) -> dict:
        return {"kind": "voltage-playback", "n_steps": int(len(self.volts))}


def default_pd_gains(params) -> tuple[np.ndarray, np.ndarray]:
    """KP = m_hat w^2, KD = 2 zeta w m_hat per joint on the nominal inertias (paper eq. 57),
    w = 2 pi ``PD_BANDWIDTH_HZ``, zeta = ``PD_DAMPING`` (assumed design) [N m/rad, N m s/rad]."""
    from ..dynamics.nominal import nominal_inertias
    m = np.array(nominal_inertias(params))
    w = 2.0 * math.pi * PD_BANDWIDTH_HZ
    return m * w**2, 2.0 * PD_DAMPING * w * m


# ----------------------------------------------------------------------------------- command
def _pair(name: str, value, lo: float = 0.0) -> np.ndarray:
    arr = np.asarray(value, float)
    what = "two finite numbers" + ("" if lo == -math.inf else f" >= {lo:g}")
    expect(bool(np.all(np.isfinite(arr)) and np.all(arr >= lo)), name, what, list(value),
           ParameterError)
    return arr


@cli.command("simulate")
@click.option("--voltages", type=click.Path(path_type=Path), default=None,
              help="Voltage profile CSV (columns t, v1, v2 in s, V): run open loop.")
@click.option("--pd", "use_pd", is_flag=True, help="Run under a plain PD controller instead.")
@click.option("--trajectory", type=click.Path(path_type=Path), default=None,
              help="With --pd: trajectory CSV (t, theta1, theta2 in s, rad); default: the "
                   "default reach.")
@click.option("--kp", nargs=2, type=float, default=None, metavar="KP1 KP2",
              help="With --pd: stiffness [N m/rad] (default: 3 Hz on the nominal inertias).")
@click.option("--kd", nargs=2, type=float, default=None, metavar="KD1 KD2",
              help="With --pd: damping [N m s/rad] (default: damping ratio 0.7).")
@click.option("--fc", type=float, default=10.0, show_default=True,
              help="With --pd: velocity RC filter cut-off [Hz].")
@click.option("--preset", default="paper", show_default=True,
              help="Parameter preset name or .toml file.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="Seed of the encoder noise.")
@click.option("--modes", type=click.IntRange(0, MAX_MODES), default=None,
              help="Assumed modes of link 2 (0 = rigid; default: the preset's).")
@click.option("--dt", type=float, default=None,
              help="Open loop: command update period [s] (default: the preset's sample time).")
@click.option("--q0", nargs=2, type=float, default=None, metavar="TH1 TH2",
              help="Initial posture [rad] (default: the trajectory start; open loop 30, 90 deg).")
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Output stem: writes OUT.csv and OUT.json.")
def simulate(voltages, use_pd, trajectory, kp, kd, fc, preset, seed, modes, dt, q0, out) -> int:
    """Run the simulated equipment open loop from a voltage profile, or under a plain PD."""
    from ..loop.engine import SimulationBlowUp, simulate as simulate_run
    from ..trajectories import Q_START, default_trajectory, load_trajectory_csv
    from ..params import params_from_dict
    from .common import load_preset

    if (voltages is None) == (not use_pd):
        got = "both" if voltages is not None else "neither"
        raise ParameterError(f"simulate: expected exactly one of --voltages FILE or --pd, "
                             f"got {got}")
    if voltages is not None:
        for name, val in (("--trajectory", trajectory), ("--kp", kp), ("--kd", kd)):
            expect(val is None, name, "to be used with --pd only", val, ParameterError)
    if use_pd and dt is not None:
        raise ParameterError(f"--dt: expected to be used with --voltages only (the PD runs on the "
                             f"trajectory grid), got {dt!r}")
    try:
        out_is_dir = out.is_dir()
    except OSError:               # e.g. a name too long: check_out_file below says so
        out_is_dir = False
    if out_is_dir:
        raise ParameterError(f"--out: expected a file stem (OUT -> OUT.csv, OUT.json), got the "
                             f"folder {str(out)!r}")
    try:                          # a folder that can be made: fail before simulating, not after
        check_out_file(str(out), derived=Run.paths)
    except ParameterError as exc:
        raise ParameterError(f"--out: expected a writable file stem, got {str(out)[:200]!r} "
                             f"({str(exc).rsplit('(', 1)[-1]}") from None
    params = load_preset(preset)
    if modes is not None:
        # re-validate: e.g. clamped-mass shapes need a tip mass as soon as modes are retained
        params = params_from_dict(params.replace(**{"arm.n_modes": modes}).to_dict(),
                                  origin=params.name)
    meta = {"command": "simulate", "preset": str(preset), "n_modes": params.arm.n_modes}
    if voltages is not None:
        dt = params.sample_time if dt is None else dt
        expect(math.isfinite(dt) and 1e-5 <= dt <= 1.0, "--dt", "a period in [1e-5, 1] s", dt,
               ParameterError)
        t_file, v_file, t_offset = load_voltage_profile(voltages)
        expect(t_file[-1] / dt < MAX_TICKS, f"voltage file {voltages.name}",
               f"at most {MAX_TICKS} ticks of --dt {dt:g} s", f"{t_file[-1]:g} s", InputFileError)
        grid, volts = hold_on_grid(t_file, v_file, dt)
        expect(len(grid) >= 2, f"voltage file {voltages.name}",
               f"a duration of at least one period ({dt} s)", float(t_file[-1]), InputFileError)
        q_start = _pair("--q0", Q_START if q0 is None else q0, lo=-math.inf)
        nan = np.full((len(grid), 2), np.nan)
        traj = _Reference(t=grid, q=nan, qd=nan, qdd=nan, hand=nan,
                          name=f"voltages:{voltages.name}")
        controller = VoltagePlayback(volts)
        meta.update(mode="open-loop", voltages_file=str(voltages), t_offset=t_offset, dt=dt,
                    q0=q_start.tolist())
    else:
        expect(math.isfinite(fc) and fc > 0, "--fc", "a positive frequency [Hz]", fc,
               ParameterError)
        traj = (load_trajectory_csv(trajectory, params) if trajectory is not None
                else default_trajectory(params))
        kp0, kd0 = default_pd_gains(params)
        kp = kp0 if kp is None else _pair("--kp", kp)
        kd = kd0 if kd is None else _pair("--kd", kd)
        q_start = traj.q[0] if q0 is None else _pair("--q0", q0, lo=-math.inf)
        from ..control.feedback import PDFeedback
        from ..control.system import make_controller
        controller = make_controller(params, traj, feedback=PDFeedback(kp, kd), k=None,
                                     fc_velocity=fc)
        controller.label = "pd"            # OUT.json keeps its controller keys
        controller.meta.update(kind="pd", kp=np.asarray(kp, float).tolist(),
                               kd=np.asarray(kd, float).tolist(), fc=float(fc))
        meta.update(mode="pd", trajectory_file=None if trajectory is None else str(trajectory),
                    q0=np.asarray(q_start).tolist())
    try:        # the reference engine: the runner driving a SimulatedArm, any controller
        run = simulate_run(params, controller, traj, engine="reference", seed=seed, q0=q_start,
                           label=controller.label, meta=meta)
    except SimulationBlowUp as exc:     # extreme but individually valid preset values
        raise ParameterError(f"--{exc}") from None
    try:
        csv_path, json_path = run.save(out)
    except OSError as exc:
        raise ParameterError(f"--out: expected a writable file stem, got {str(out)!r} "
                             f"({type(exc).__name__}: {exc.strerror or exc})") from None
    summary = f"{len(run.t)} samples over {run.t[-1]:.3f} s"
    if use_pd:
        e = run.rmse()
        summary += f", RMSE {e[0]:.4g} / {e[1]:.4g} rad"
    click.echo(f"viscoarm simulate: wrote {csv_path} and {json_path} ({summary})")
    return 0
