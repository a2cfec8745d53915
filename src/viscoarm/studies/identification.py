"""System identification on a device, or from logs: what ``viscoarm identify`` runs.

On a device (:func:`identify_device`), two excitation runs are made and logged, each under the
safety supervisor (:class:`~viscoarm.equipment.supervisor.SafetySupervisor`, limits from the
preset) through the real-time loop :func:`~viscoarm.loop.realtime.run_realtime` with its
crash-safe tick log (:mod:`viscoarm.loop.ticklog`):

1. the fit excitation, then 2. the validation excitation (other frequencies and phases), both
   from :func:`viscoarm.identification.excitation.design_excitation`: a rest at zero command,
   then joint-space multisines within the joint, speed and voltage limits, tracked by a PD
   controller (gains for a 2 Hz, 0.7-damped loop on the preset's inertia) plus the preset's
   mechanical feedforward, clipped to the voltage budget (:func:`voltage_budget`).

A free-running device (hardware, ``device-sim --clock wall``) is paced by the wall clock; a
lockstep or in-process simulated device runs in simulated time, as fast as it answers (the loop
is given a host clock that moves only when it waits). The counts per revolution of the device
must be the preset's before anything is written to it.

From logs (:func:`identify_logs`): tick logs (``*.jsonl``, e.g. those two) or run CSVs saved by
:meth:`viscoarm.loop.run.Run.save`. A log whose header names its role (``identification.role``
= ``"fit"`` or ``"validation"``, as the device runs write) is used for that; otherwise, with
several logs the last one validates, and a single log is split, its last
:data:`VALIDATION_SHARE` validating.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.feedback import PDFeedback
from ..control.system import make_controller
from ..dynamics.rigid import forward_kinematics, mass_matrix
from ..errors import InputFileError, ParameterError
from ..fileio import is_existing_file
from ..identification.excitation import Excitation, design_excitation
from ..identification.identify import Identification, identify_records
from ..identification.signals import Record
from ..loop.realtime import raise_if_faulted, run_realtime
from ..loop.run import Run
from ..loop.ticklog import read_ticklog
from ..params import Params
from ..trajectories import Trajectory
from ..equipment.supervisor import SafetyLimits, SafetySupervisor

#: Share of a single log (without roles) that validates [-] (assumed).
VALIDATION_SHARE = 1.0 / 3.0
#: Natural frequency and damping ratio of the excitation's PD loop on the preset's inertia
#: [Hz], [-] (assumed: fast enough to follow the 2 Hz excitation, slow enough that the encoder
#: noise stays inside the dead zone at rest).
PD_FREQUENCY = 2.0
PD_DAMPING = 0.7
#: Longest reply round trip accepted from a simulated-time (lockstep) device [s]: it has no
#: deadline to miss, so only a dead link matters (assumed; the wall-clock limit is 3 ms).
SIMULATED_TIME_LATENCY = 1.0
#: Readings with unchanged counts under a command above 1 V before the supervisor suspects a
#: frozen encoder, during an excitation [-] (assumed: the excitation's slow reversals can keep
#: a soft elbow within one count for more than the default 0.1 s; 0.3 s still catches a frozen
#: sensor before the arm has moved far).
FREEZE_TICKS = 30
#: Share of each amplifier's saturation voltage the excitation may command [-] (assumed).
CURRENT_MARGIN = 0.8


class _SimulatedHostClock:
    """A host clock for the real-time loop on a simulated-time device: it moves only when the
    loop sleeps (and 1 us per reading), so the loop never waits for the wall clock and never
    misses a deadline while the device computes."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1e-6
        return self.now

    def sleep(self, d: float) -> None:
        self.now += max(float(d), 0.0)


class ExcitationController:
    """The excitation's controller: PD + the preset's mechanical feedforward tracking the
    designed reference (a :class:`~viscoarm.control.system.ControlSystem`), zero command during
    the initial rest.

    Parameters
    ----------
    params : Params
        The preset (the controller's model).
    traj : Trajectory
        The excitation reference.
    rest : ndarray of bool, shape (n,)
        Ticks of zero command.
    volt_limit : array_like (2,)
        Output clip [V].
    """

    def __init__(self, params: Params, traj: Trajectory, rest, volt_limit):
        M = mass_matrix(np.asarray(traj.q[0], float), params)
        w = 2 * np.pi * PD_FREQUENCY
        kp = np.diag(M) * w**2
        kd = 2 * PD_DAMPING * np.diag(M) * w
        self.inner = make_controller(params, traj, feedforward="mechanical",
                                     feedback=PDFeedback(kp, kd), k=None, volt_limit=volt_limit)
        self.params = params
        self.rest = np.asarray(rest, bool)
        self.label = "identification excitation (PD + mechanical feedforward)"

    def reset(self, q0) -> None:
        """Rest at ``q0`` [rad]."""
        self.inner.reset(q0)

    def step(self, k: int, q_meas):
        """Volts (2,) [V] and parts for tick ``k``."""
        v, parts = self.inner.step(k, q_meas)
        if self.rest[k]:
            v = np.zeros(2)
        return v, parts

    def describe(self) -> dict:
        """JSON-serialisable description."""
        d = self.inner.describe()
        d["label"] = self.label
        return d


def voltage_budget(params: Params) -> np.ndarray:
    """Largest command per joint [V] the excitation may use: the DA range, and
    :data:`CURRENT_MARGIN` of the voltage at which the preset's amplifier reaches its current
    limit (beyond its dead zone)."""
    eq = params.equipment
    sat = (np.asarray(eq.current_limit, float)
           / (np.asarray(eq.servo_gain, float) * np.asarray(eq.buffer_gain, float)
              * np.asarray(eq.deadzone_slope_right, float))
           + np.asarray(eq.deadzone_right, float) / np.asarray(eq.buffer_gain, float))
    return np.minimum(eq.da_range, CURRENT_MARGIN * sat)


def excitation_trajectory(params: Params, *, seed: int = 0,
                          validation: bool = False) -> tuple[Trajectory, Excitation]:
    """The designed excitation as a :class:`Trajectory` (and the design)."""
    ex = design_excitation(params, seed=seed, validation=validation,
                           volt_budget=voltage_budget(params))
    traj = Trajectory(t=ex.t, q=ex.q, qd=ex.qd, qdd=ex.qdd, hand=forward_kinematics(ex.q, params),
                      name="identification-validation" if validation else "identification-fit",
                      meta={"excitation": ex.describe()})
    return traj, ex


def _is_simulated_time(device) -> bool:
    inner = getattr(device, "inner", device)
    return bool(getattr(inner, "lockstep", True))


def run_excitation(device, params: Params, *, role: str, log_path, seed: int = 0) -> Run:
    """One excitation run (``role`` ``"fit"`` or ``"validation"``) on ``device`` under the
    supervisor, logged to ``log_path``; a safety fault ends it with exit code 3 (the log keeps
    what ran)."""
    traj, ex = excitation_trajectory(params, seed=seed, validation=(role == "validation"))
    ctrl = ExcitationController(params, traj, ex.rest, voltage_budget(params))
    meta = {"identification": {"role": role, "excitation": ex.describe(),
                               "preset": params.name}}
    over = {"freeze_ticks": FREEZE_TICKS}
    kw = {}
    if _is_simulated_time(device):
        clock = _SimulatedHostClock()
        kw = dict(clock=clock, sleep=clock.sleep, spin=0.0)
        # simulated time has no deadline: a slow reply is not stale (the link's timeout rules)
        over["max_latency"] = SIMULATED_TIME_LATENCY
    limits = SafetyLimits.from_params(params, **over)
    if isinstance(device, SafetySupervisor):
        sup = device
    else:
        sup = SafetySupervisor(device, limits, **({"clock": kw["clock"]} if kw else {}))
    run = run_realtime(sup, ctrl, traj, log=log_path, seed=seed, params=params, meta=meta, **kw)
    return raise_if_faulted(run)


def check_device(device, params: Params) -> None:
    """The device's counts per revolution must be the preset's (before any voltage)."""
    cpr = tuple(int(c) for c in params.equipment.encoder_counts)
    got = tuple(int(c) for c in device.counts_per_rev)
    if got != cpr:
        raise ParameterError(f"device counts per revolution: expected the preset's {cpr} "
                             f"(equipment.encoder_counts of {params.name}), got {got}")


def identify_device(device, params: Params, *, log_prefix, seed: int = 0,
                    name: str | None = None) -> tuple[Identification, list[Path]]:
    """Excite ``device`` (fit and validation runs), log both, and identify.

    Parameters
    ----------
    device : Equipment
        Any device of the I/O protocol (``UdpEquipment``, an in-process ``SimulatedArm``).
    params : Params
        The preset: the controller's model, the limits, the scale and geometry.
    log_prefix : str or Path
        The logs are ``PREFIX.fit.ticks.jsonl`` and ``PREFIX.validation.ticks.jsonl``.
    seed : int
        Seed of the excitation's phases and of a simulated device's noise.
    name : str, optional
        Name of the identified parameter set.

    Returns
    -------
    (Identification, [fit log, validation log])

    Raises
    ------
    ParameterError
        Counts per revolution that differ from the preset's (nothing written to the device).
    SafetyFault
        A fault during an excitation run (exit code 3; the logs keep what ran).
    """
    check_device(device, params)
    prefix = str(log_prefix)
    paths = [Path(prefix + ".fit.ticks.jsonl"), Path(prefix + ".validation.ticks.jsonl")]
    for role, path in zip(("fit", "validation"), paths):
        run_excitation(device, params, role=role, log_path=path, seed=seed)
    return identify_logs(paths, params, name=name), paths


# ------------------------------------------------------------------------------------ logs
def read_log(path, params: Params) -> Record:
    """A tick log (``.jsonl``) or a run CSV (``Run.save``) as a :class:`Record`; the role from
    its header, when it has one, in ``record.meta["role"]``."""
    path = Path(path)
    if not is_existing_file(path):
        raise InputFileError(f"--log {str(path)[:200]!r}: expected an existing tick log (.jsonl) "
                             f"or run CSV file, got none there")
    if path.suffix == ".jsonl":
        data = read_ticklog(path)
        if not data.ticks:
            raise InputFileError(f"{path.name}: expected tick records, got none (a log too short)")
        try:
            t, counts, volts, status = (data.column(f) for f in ("t", "counts", "volts", "status"))
        except InputFileError as exc:         # name the file
            raise InputFileError(f"{path.name}: {exc}") from None
        except (ValueError, TypeError) as exc:  # ragged or non-numeric fields
            raise InputFileError(f"{path.name}: t, counts, volts, status: expected numbers in "
                                 f"every tick, got {exc.__class__.__name__}: "
                                 f"{str(exc)[:120]}") from None
        counts, status = counts.astype(np.int64), status.astype(np.int64)
        if counts.shape != (t.size, 2) or volts.shape != (t.size, 2):
            raise InputFileError(f"{path.name}: counts, volts: expected two numbers per tick, "
                                 f"got shapes {counts.shape}, {volts.shape}")
        cpr = data.meta.get("counts_per_rev") or list(params.equipment.encoder_counts)
        meta = dict(data.meta.get("identification") or {})
        q = 2 * np.pi * counts / np.asarray(cpr, float)
        return Record(t=t, q=q, volts=volts, status=status, counts_per_rev=tuple(cpr),
                      counts=counts, source=path.name, meta=meta)
    if path.suffix in (".csv", ".json"):
        run = Run.load(path)
        cpr = run.meta.get("counts_per_rev") or list(params.equipment.encoder_counts)
        if run.t.size == 0:
            raise InputFileError(f"{path.name}: expected ticks, got none (a log too short)")
        if not np.all(np.isfinite(run.volts)):
            bad = int(np.argmax(~np.isfinite(run.volts).all(1)))
            raise InputFileError(f"{path.name}: row {bad + 1}: expected finite voltages v1, v2, "
                                 f"got {run.volts[bad].tolist()}")
        meta = dict(run.meta.get("identification") or {})
        return Record(t=run.t, q=run.q, volts=run.volts, status=run.status,
                      counts_per_rev=tuple(cpr), counts=run.counts, source=path.name, meta=meta)
    raise InputFileError(f"--log {path.name}: expected a tick log (.jsonl) or a run CSV (.csv), "
                         f"got a {path.suffix or 'suffix-less'} file")


def split_roles(records: list[Record]) -> tuple[list[Record], list[Record]]:
    """Fit and validation records (module docstring)."""
    roles = [r.meta.get("role") for r in records]
    if any(roles):
        fit = [r for r, ro in zip(records, roles) if ro != "validation"]
        val = [r for r, ro in zip(records, roles) if ro == "validation"]
        if fit and val:
            return fit, val
    if len(records) > 1:
        return records[:-1], records[-1:]
    r = records[0]
    k = int(round(r.n * (1.0 - VALIDATION_SHARE)))
    return [r.slice(0, k, f"{r.source} (first {100 * (1 - VALIDATION_SHARE):.0f} %)")], \
        [r.slice(k, r.n, f"{r.source} (last {100 * VALIDATION_SHARE:.0f} %)")]


def identify_logs(paths, params: Params, *, name: str | None = None) -> Identification:
    """Identify from logs (module docstring)."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise InputFileError("--log: expected at least one tick log or run CSV, got none")
    records = [read_log(p, params) for p in paths]
    fit, val = split_roles(records)
    return identify_records(fit, val, params, name=name)

