"""The slow supervised move to a run's start posture, and the device that makes it before every
run (back-to-back runs without a person on an arm whose RESET leaves it where it is).

A real arm does not move by itself: its RESET zeroes the outputs and starts a session, and the
arm stays where the last run left it. :class:`PositionedDevice` wraps such a device (one that
declares ``hold``: ``CAP_HOLD`` in its HELLO reply, every real arm, ``viscoarm device-sim
--reset hold``) so that ``reset(q0=...)`` means what every runner expects, "start at q0":

1. RESET (outputs zero; the first RESET after power-up homes the counters at q0, like an arm
   placed by hand and homed, and then nothing moves);
2. :func:`move_to`: a minimum-jerk joint move from the measured posture to q0, bounded in speed
   and voltage, tracked by PD plus the preset's mechanical feedforward (plus a slow integral
   that pushes through the driver's dead zone), then held until the arm has settled: the mean
   of the last :attr:`MoveSettings.settle_ticks` readings within ``tolerance`` of q0 and no
   drift between their halves. All of it under its own
   :class:`~viscoarm.equipment.supervisor.SafetySupervisor` (speed limit ``qd_max``, voltage
   limit ``volts``); not settled ``timeout`` seconds after the planned move is a ``move`` fault
   (outputs zero, :class:`~viscoarm.errors.SafetyFault`, exit code 3);
3. RESET again: outputs zero, a new session at device time 0 with the arm at rest at q0 (within
   the tolerance), the run's seed.

A device without ``hold`` (``device-sim --reset teleport``, a simulation) places the arm at q0
itself: ``reset`` is passed through. Every move is recorded in :attr:`PositionedDevice.moves`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..equipment.protocol import counts_to_angle
from ..equipment.supervisor import SafetyLimits, SafetySupervisor
from ..errors import ParameterError, SafetyFault


@dataclass(frozen=True)
class MoveSettings:
    """How the host brings the arm to a run's start posture (every value assumed; docs/SAFETY.md
    "Moves between runs").

    Attributes
    ----------
    speed : float
        Peak joint speed of the planned move [rad/s] (assumed 0.5 rad/s: a fifth of the
        default reach's peak, slow enough to stop within a few degrees).
    min_duration : float
        Shortest planned move [s] (assumed 0.5 s).
    volts : float
        Command bound during the move [V] (assumed 3 V: the controller clips there, the
        supervisor faults beyond it; the reach needs about 1.5 V).
    qd_max : float
        Supervisor speed limit during the move [rad/s] (assumed 2 rad/s: four times ``speed``,
        above the encoder-difference noise of joint 2, 0.15 rad/s per count).
    tolerance : tuple of float
        Largest distance [encoder counts] per joint between q0 and the mean of the settle window
        (assumed 2 counts: 0.77 and 3.1 mrad on the paper's encoders, a tenth of the reach's
        tracking error).
    settle_ticks : int
        Readings of the settle window (assumed 20 = 0.2 s at 100 Hz).
    timeout : float
        Time allowed after the planned move to settle [s] (assumed 3 s); then a ``move`` fault.
    frequency : float
        Natural frequency of the PD on the preset's inertia at q0 [Hz] (assumed 3 Hz).
    damping : float
        Damping ratio of that PD [-] (assumed 0.8).
    integral_time : float
        Integral time of the slow integral action [s] (assumed 0.3 s), clamped to
        ``integral_volts``.
    integral_volts : float
        Largest integral command [V] (assumed 0.6 V: three times the paper's assumed dead zone).
    """

    speed: float = 0.5
    min_duration: float = 0.5
    volts: float = 3.0
    qd_max: float = 2.0
    tolerance: tuple = (2.0, 2.0)
    settle_ticks: int = 20
    timeout: float = 3.0
    frequency: float = 3.0
    damping: float = 0.8
    integral_time: float = 0.3
    integral_volts: float = 0.6

    def __post_init__(self):
        for name in ("speed", "min_duration", "volts", "qd_max", "timeout", "frequency",
                     "damping", "integral_time", "integral_volts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ParameterError(f"move {name}: expected a positive number, got {v!r}")
        tol = np.asarray(self.tolerance, float).reshape(-1)
        if tol.shape != (2,) or not np.all(np.isfinite(tol)) or np.any(tol <= 0):
            raise ParameterError(f"move tolerance: expected two positive numbers of counts, got "
                                 f"{self.tolerance!r}")
        if isinstance(self.settle_ticks, bool) or not isinstance(self.settle_ticks, int) \
                or self.settle_ticks < 4:
            raise ParameterError(f"move settle_ticks: expected an integer >= 4, got "
                                 f"{self.settle_ticks!r}")

    def limits(self, params, base: SafetyLimits | None = None) -> SafetyLimits:
        """The supervisor's limits during a move: the preset's (or ``base``, e.g. the run's
        with the pre-flight's stale-reply limit), with the move's speed and voltage bounds.
        Without ``base`` there is no round-trip limit (a lockstep device)."""
        qd = np.minimum(np.asarray(params.arm.qd_max, float), self.qd_max)
        base = base or SafetyLimits.from_params(params, max_latency=None)
        return SafetyLimits(**{**base.__dict__, "qd_max": tuple(qd.tolist()),
                               "v_max": (self.volts * 1.001, self.volts * 1.001)})


def minimum_jerk_move(q_from, q_to, dt: float, settings: MoveSettings):
    """The planned joint move: ``(q, qd, qdd)`` arrays (n, 2) on the grid ``k dt`` from
    ``q_from`` to ``q_to`` [rad], a minimum-jerk profile per joint whose duration gives a peak
    speed of at most ``settings.speed`` (1.875 |dq| / T) and at least ``min_duration``."""
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    dq = q_to - q_from
    T = max(settings.min_duration, 1.875 * float(np.max(np.abs(dq))) / settings.speed)
    n = int(math.ceil(T / dt)) + 1
    s = np.clip(np.arange(n) * dt / T, 0.0, 1.0)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
    return (q_from + p[:, None] * dq, dp[:, None] * dq, ddp[:, None] * dq)


class _MoveController:
    """PD + the preset's mechanical feedforward along the planned move, plus a clamped integral
    of the error, clipped to ``settings.volts``."""

    def __init__(self, params, q, qd, qdd, settings: MoveSettings):
        from ..control.feedback import PDFeedback, torque_to_volts
        from ..control.feedforward import MechanicalFeedforward
        from ..control.velocity import VelocityEstimator
        from ..dynamics.rigid import mass_matrix
        M = np.diag(mass_matrix(q[-1], params))
        w = 2 * np.pi * settings.frequency
        self.fb = PDFeedback(M * w * w, 2 * settings.damping * M * w)
        self.ff = torque_to_volts(MechanicalFeedforward(params).torque(q, qd, qdd), params)
        self.to_volts = lambda tau: torque_to_volts(tau, params)
        self.kp_volts = torque_to_volts(M * w * w, params)
        self.q, self.qd, self.s = q, qd, settings
        self.dt = params.sample_time
        self.vel = VelocityEstimator(self.dt)
        self.integral = np.zeros(2)

    def reset(self, q0) -> None:
        self.vel.reset(np.asarray(q0, float))
        self.integral = np.zeros(2)

    def step(self, k: int, q_meas) -> np.ndarray:
        i = min(k, len(self.q) - 1)
        qd_est = self.vel.update(q_meas)
        e = self.q[i] - q_meas
        v = self.to_volts(self.fb.torque(e, self.qd[i] - qd_est)) + (self.ff[i] if k == i else 0)
        lim = self.s.integral_volts
        self.integral = np.clip(self.integral + self.kp_volts * e * self.dt / self.s.integral_time,
                                -lim, lim)
        return np.clip(v + self.integral, -self.s.volts, self.s.volts)


@dataclass
class MoveRecord:
    """What one move did.

    Attributes
    ----------
    target : list of float
        The start posture moved to [rad].
    start : list of float
        The posture measured before the move [rad].
    planned_s : float
        Duration of the planned move [s].
    settled_s : float or None
        Device time at which the arm was found settled [s] (None: it did not settle).
    error_counts : list of float
        Mean of the settle window minus the target, per joint [counts].
    ticks : int
        Readings taken.
    """

    target: list
    start: list
    planned_s: float
    settled_s: float | None
    error_counts: list
    ticks: int

    def to_dict(self) -> dict:
        return asdict(self)


def move_to(sup: SafetySupervisor, params, q0, *, seed=None,
            settings: MoveSettings = MoveSettings()) -> MoveRecord:
    """Bring the arm behind ``sup`` to rest at ``q0`` [rad] (module docstring, step 1-2).

    ``sup`` is the move's supervisor around the raw device; it is reset here (RESET: outputs
    zero) and commands zero when the move ends. Raises :class:`SafetyFault` (the supervisor's,
    outputs zero) on any violation and, kind ``move``, when the arm has not settled
    ``settings.timeout`` seconds after the planned move.
    """
    dt = params.sample_time
    cpr = np.asarray(sup.counts_per_rev, float)
    lsb = 2 * np.pi / cpr
    tol = np.asarray(settings.tolerance, float) * lsb
    reading = sup.reset(q0=q0, seed=seed)
    q_now = counts_to_angle(reading.counts, sup.counts_per_rev)
    q, qd, qdd = minimum_jerk_move(q_now, q0, dt, settings)
    ctrl = _MoveController(params, q, qd, qdd, settings)
    ctrl.reset(q_now)
    n_plan = len(q)
    n_max = n_plan + int(math.ceil(settings.timeout / dt))
    window = []
    record = MoveRecord(target=[float(x) for x in q0], start=q_now.tolist(),
                        planned_s=(n_plan - 1) * dt, settled_s=None, error_counts=[], ticks=0)
    try:
        for k in range(n_max):
            if k > 0:
                reading = sup.read()
            qk = counts_to_angle(reading.counts, sup.counts_per_rev)
            record.ticks = k + 1
            if k >= n_plan - 1:
                window.append(qk)
                if len(window) > settings.settle_ticks:
                    window.pop(0)
                if len(window) == settings.settle_ticks:
                    w = np.asarray(window)
                    err = w.mean(axis=0) - np.asarray(q0, float)
                    half = settings.settle_ticks // 2
                    drift = w[half:].mean(axis=0) - w[:half].mean(axis=0)
                    record.error_counts = (err / lsb).tolist()
                    if np.all(np.abs(err) <= tol) and np.all(np.abs(drift) <= tol / 2):
                        record.settled_s = float(reading.t)
                        return record
            sup.write(ctrl.step(k, qk))
            sup.wait_until((k + 1) * dt)
        err = np.asarray(record.error_counts or [math.nan, math.nan])
        raise sup.trip("move", f"the arm did not settle at the start posture "
                               f"({', '.join(f'{x:.4f}' for x in q0)}) rad within "
                               f"{settings.timeout:g} s after a {record.planned_s:.2f} s move: "
                               f"mean error ({err[0]:.1f}, {err[1]:.1f}) counts, tolerance "
                               f"({settings.tolerance[0]:g}, {settings.tolerance[1]:g})")
    finally:
        sup.command_zero()


class PositionedDevice:
    """An Equipment whose ``reset(q0=...)`` starts the session with the arm at rest at q0
    (module docstring), for any runner: the real-time loop, the identification's excitation.

    Parameters
    ----------
    device : Equipment
        The raw device (e.g. :class:`~viscoarm.equipment.udp.UdpEquipment`); ``device.hold``
        says whether RESET leaves the arm where it is (False or missing: passed through).
    params : Params
        The preset: the move's model, gains and limits.
    settings : MoveSettings
    limits : SafetyLimits, optional
        The runs' limits (the pre-flight's stale-reply limit for a free-running device): the
        move's supervisor uses them with the move's speed and voltage bounds
        (:meth:`MoveSettings.limits`; default the preset's without a round-trip limit).
    clock : callable, optional
        Host clock of the move's supervisor (a lockstep device: a simulated clock).

    Attributes
    ----------
    moves : list of MoveRecord
    homed_here : bool
        The first RESET of this object homed the counters (the device was not homed before).
    """

    def __init__(self, device, params, *, settings: MoveSettings = MoveSettings(), limits=None,
                 clock=None):
        self.inner = device
        self.params = params
        self.settings = settings
        self.counts_per_rev = tuple(int(c) for c in device.counts_per_rev)
        self.moves: list[MoveRecord] = []
        self.hold = bool(getattr(device, "hold", False))
        self._homed = bool(getattr(device, "homed", False))
        self.homed_here = False
        self._limits = settings.limits(params, limits)
        self._clock = clock

    # attributes of the raw device the runners read
    @property
    def lockstep(self) -> bool:
        return bool(getattr(self.inner, "lockstep", True))

    @property
    def url(self):
        return getattr(self.inner, "url", None)

    @property
    def t(self):
        return getattr(self.inner, "t", math.nan)

    def reset(self, *, q0=None, seed=None):
        """Start a session with the arm at rest at ``q0`` [rad] (steps 1-3 of the module
        docstring on a hold device; one RESET otherwise).

        Raises
        ------
        SafetyFault
            The move faulted or did not settle (outputs zero).
        """
        if not self.hold or q0 is None:
            return self.inner.reset(q0=q0, seed=seed)
        if not self._homed:                 # the first RESET homes: the arm is at q0, at rest
            reading = self.inner.reset(q0=q0, seed=seed)
            self._homed = self.homed_here = True
            return reading
        kw = {} if self._clock is None else {"clock": self._clock}
        sup = SafetySupervisor(self.inner, self._limits, **kw)
        try:
            rec = move_to(sup, self.params, np.asarray(q0, float), seed=seed,
                          settings=self.settings)
        except SafetyFault:
            self.moves.append(_failed_record(sup, q0))
            raise
        self.moves.append(rec)
        return self.inner.reset(q0=q0, seed=seed)

    def read(self):
        return self.inner.read()

    def write(self, volts) -> None:
        self.inner.write(volts)

    def wait_until(self, t: float) -> None:
        self.inner.wait_until(t)

    def pop_link_events(self) -> list:
        pop = getattr(self.inner, "pop_link_events", None)
        return pop() if callable(pop) else []

    def close(self) -> None:
        self.inner.close()

    def __repr__(self) -> str:
        return f"PositionedDevice({self.inner!r})"


def _failed_record(sup, q0) -> MoveRecord:
    f = sup.fault
    return MoveRecord(target=[float(x) for x in q0], start=[], planned_s=math.nan,
                      settled_s=None, error_counts=[], ticks=0) if f is None else MoveRecord(
        target=[float(x) for x in q0], start=[], planned_s=math.nan, settled_s=None,
        error_counts=[], ticks=int(f.tick))
