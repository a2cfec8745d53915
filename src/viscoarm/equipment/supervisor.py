"""Safety supervisor: the only path from a controller to a device (see ``docs/SAFETY.md``).

:class:`SafetySupervisor` wraps any Equipment and is itself one; runners hold only the
supervised device, so every command a controller computes passes its checks. On the first
violation it

1. commands zero voltage to the device at once (in the same call that detected it),
2. latches: every later ``write`` sends zero whatever it is given, ``reset`` is refused until
   :meth:`SafetySupervisor.acknowledge`,
3. records why and when (:class:`FaultRecord`: tick, device time, host time, kind, reason),
4. raises :class:`~viscoarm.errors.SafetyFault` (exit code 3) to end the run.

Checks (limits in :class:`SafetyLimits`):

=================  ============================================================================
kind               condition
=================  ============================================================================
``command``        a commanded voltage is NaN/inf, or beyond ``v_max`` (policy "fault"; with
                   ``voltage_policy="clamp"`` it is clipped instead)
``reading``        device time or counts NaN/inf, or the device is not homed
``angle``          a measured joint angle outside ``[q_min, q_max]``
``speed``          encoder speed ``|dq/dt|`` between two readings above ``qd_max`` (also what an
                   encoder glitch looks like: a jump of counts)
``stale``          device time not advancing, or more than ``max_gap`` between two readings,
                   or a reply round trip above ``max_latency``
``out_of_order``   device time going backwards, or the link reports a reply arriving after a
                   newer request (sequence numbers)
``duplicate``      the link reports a reply to an already answered request
``link``           no reply (timeout, after retransmission), a retransmission, a malformed or
                   unexpected packet, an ERROR reply
``device``         the device reports ``STATUS_DEVICE_FAULT`` or its watchdog tripped
``saturation``     the device reports the current limit for ``saturation_ticks`` ticks in a row
``freeze``         a joint's counts unchanged for ``freeze_ticks`` ticks in a row while its
                   command stays at or above ``freeze_volts`` in magnitude (heuristic)
``deadline``       raised by the real-time loop through :meth:`SafetySupervisor.trip`
=================  ============================================================================
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ParameterError, SafetyFault
from .protocol import (STATUS_CURRENT_LIMIT, STATUS_DEVICE_FAULT, STATUS_NOT_HOMED,
                       STATUS_WATCHDOG, counts_to_angle)
from .udp import LinkError
# link events that end a run at once (kind -> fault kind)
_LINK_FAULTS = {"duplicate": "duplicate", "out_of_order": "out_of_order", "unexpected": "link",
                "malformed": "link", "old_version": "link", "retransmit": "link"}
_PRIORITY = ("duplicate", "out_of_order", "unexpected", "malformed", "old_version",
             "retransmit")


def _pair(value, what: str, unit: str, positive: bool = False) -> tuple:
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.array([np.nan])
    if a.shape == (1,):
        a = np.repeat(a, 2)
    if a.shape != (2,) or not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        kind = "positive " if positive else ""
        raise ParameterError(f"safety limit {what}: expected two {kind}finite numbers [{unit}], "
                             f"got {value!r}")
    return (float(a[0]), float(a[1]))


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of the safety supervisor (per-joint values are (joint 1, joint 2)).

    Attributes
    ----------
    v_max : tuple of float
        Largest command magnitude [V]. Default 10 V: the DA range (paper section 3.2.3, 12 bit
        over +-10 V assumed); a controller asking for more is asking for what the board cannot do.
    q_min, q_max : tuple of float
        Joint angle limits [rad] (default: the paper preset's, assumed).
    qd_max : tuple of float
        Joint speed limits [rad/s], checked on encoder differences (default 10 rad/s, assumed).
    max_gap : float
        Longest device time between two readings [s] (default 0.03 s: three 10 ms periods).
    max_latency : float or None
        Longest reply round trip [s] when the device reports one (``Reading.info["rtt"]``);
        None: no round-trip check (a lockstep device, whose time does not run while the host
        waits). Default 3 ms: 30 % of a period, above any healthy loopback or direct-Ethernet
        link; :func:`viscoarm.loop.realtime.run_on_device` replaces it by a limit from its
        pre-flight measurement of the link unless it is given limits.
    saturation_ticks : int
        Consecutive readings with ``STATUS_CURRENT_LIMIT`` that fault (default 10 = 0.1 s).
    freeze_ticks : int
        Consecutive readings with unchanged counts on a joint commanded at or above
        ``freeze_volts`` that fault (default 10 = 0.1 s; assumed, see docs/SAFETY.md).
    freeze_volts : float
        Command magnitude [V] above which a joint must move (default 1 V: five times the assumed
        0.2 V dead zone; on the paper preset, from rest, it accelerates joint 1 at 2.6 rad/s^2
        and joint 2 at 3.1 rad/s^2: 34 and 10 counts in 0.1 s).
    voltage_policy : {"fault", "clamp"}
        What a command beyond ``v_max`` does (non-finite commands always fault).
    """

    v_max: tuple = (10.0, 10.0)
    q_min: tuple = (-3.14159, -2.6)
    q_max: tuple = (3.14159, 2.6)
    qd_max: tuple = (10.0, 10.0)
    max_gap: float = 0.03
    max_latency: float = 0.003
    saturation_ticks: int = 10
    freeze_ticks: int = 10
    freeze_volts: float = 1.0
    voltage_policy: str = "fault"

    def __post_init__(self):
        object.__setattr__(self, "v_max", _pair(self.v_max, "v_max", "V", positive=True))
        object.__setattr__(self, "q_min", _pair(self.q_min, "q_min", "rad"))
        object.__setattr__(self, "q_max", _pair(self.q_max, "q_max", "rad"))
        object.__setattr__(self, "qd_max", _pair(self.qd_max, "qd_max", "rad/s", positive=True))
        for j in range(2):
            if self.q_min[j] >= self.q_max[j]:
                raise ParameterError(f"safety limit q_min[{j}]: expected < q_max[{j}] = "
                                     f"{self.q_max[j]}, got {self.q_min[j]}")
        for name in ("max_gap", "max_latency", "freeze_volts"):
            v = getattr(self, name)
            if v is None and name == "max_latency":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ParameterError(f"safety limit {name}: expected a positive number, got {v!r}")
        for name in ("saturation_ticks", "freeze_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"safety limit {name}: expected an integer >= 1, got {v!r}")
        if self.voltage_policy not in ("fault", "clamp"):
            raise ParameterError(f"safety limit voltage_policy: expected 'fault' or 'clamp', "
                                 f"got {self.voltage_policy!r}")

    @classmethod
    def from_params(cls, params, **overrides) -> "SafetyLimits":
        """Limits from a parameter set: DA range, joint and speed limits, gap of 3 periods."""
        a, eq = params.arm, params.equipment
        kw = dict(v_max=(eq.da_range, eq.da_range), q_min=a.q_min, q_max=a.q_max,
                  qd_max=a.qd_max, max_gap=3.0 * params.sample_time)
        kw.update(overrides)
        return cls(**kw)


@dataclass
class FaultRecord:
    """Why and when the supervisor latched.

    Attributes
    ----------
    kind : str
        One of the kinds of the module docstring.
    reason : str
        One-line human-readable cause with the values involved.
    tick : int
        Index of the reading during (or after) which it was detected (0 = the reset reading).
    t : float
        Device time of the last valid reading [s].
    host_time : float
        Host time since reset [s] at detection.
    phase : str
        Where it was detected: ``"reset"``, ``"read"`` (the reading of ``tick``), ``"write"``
        (the command of ``tick``), ``"wait"`` (after the command of ``tick``, while the device
        time advanced to the next tick) or ``"loop"`` (by the runner, e.g. a deadline).
    zero_sent : bool
        Whether the zero-voltage command reached the device (False if the link is dead; the
        device watchdog then zeroes the outputs).
    events : list
        Link events that came with it.
    """

    kind: str
    reason: str
    tick: int
    t: float
    host_time: float
    phase: str = "loop"
    zero_sent: bool = False
    events: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain dict (JSON serialisable)."""
        d = asdict(self)
        d["events"] = [list(e) for e in self.events]
        return d


class SafetySupervisor:
    """Wraps an Equipment and enforces :class:`SafetyLimits` (see module docstring).

    Parameters
    ----------
    equipment : Equipment
        The device (simulated, or :class:`~viscoarm.equipment.udp.UdpEquipment`).
    limits : SafetyLimits, optional
        Default ``SafetyLimits()`` (the paper preset's values).
    clock : callable
        Host clock [s] for the fault records.

    Attributes
    ----------
    fault : FaultRecord or None
        The latched fault.
    tick : int
        Readings since reset (0 after reset).
    last_command : ndarray (2,)
        Last voltage actually sent to the device [V].
    """

    def __init__(self, equipment, limits: SafetyLimits | None = None, *, clock=time.perf_counter):
        self.inner = equipment
        self.limits = limits if limits is not None else SafetyLimits()
        self.counts_per_rev = tuple(int(c) for c in equipment.counts_per_rev)
        self.clock = clock
        self.fault: FaultRecord | None = None
        self.tick = 0
        self._phase = "loop"
        self.last_command = np.zeros(2)
        self._clear_state()
        self._t_reset = clock()

    def _clear_state(self):
        self._last = None             # (t, q, counts) of the last accepted reading
        self._sat_run = 0
        self._freeze_run = np.zeros(2, dtype=int)

    # ---- latch ----
    @property
    def latched(self) -> bool:
        """True once a fault is latched."""
        return self.fault is not None

    def command_zero(self) -> bool:
        """Send zero volts to the device now (best effort); True if it was accepted."""
        try:
            self.inner.write(np.zeros(2))
            self.last_command = np.zeros(2)
            return True
        except Exception:   # noqa: BLE001  (the link may be dead: the device watchdog takes over)
            return False

    def trip(self, kind: str, reason: str, events=()) -> SafetyFault:
        """Latch a fault now: zero voltage, record, and return the :class:`SafetyFault` to raise.

        The first fault wins; later calls return the error of the latched one.
        """
        if self.fault is None:
            t = self._last[0] if self._last is not None else 0.0
            self.fault = FaultRecord(kind=kind, reason=reason, tick=self.tick, t=float(t),
                                     host_time=self.clock() - self._t_reset, phase=self._phase,
                                     events=list(events))
            self.fault.zero_sent = self.command_zero()
        else:
            self.command_zero()
        f = self.fault
        return SafetyFault(f"safety fault ({f.kind}) at tick {f.tick}, t = {f.t:.3f} s: {f.reason}")

    def acknowledge(self) -> None:
        """Clear the latched fault (an operator decision; the next run must ``reset``)."""
        self.fault = None

    def _link_events(self) -> None:
        pop = getattr(self.inner, "pop_link_events", None)
        events = pop() if callable(pop) else []
        bad = [e for e in events if e[0] in _LINK_FAULTS]
        if not bad:
            return
        first = min(bad, key=lambda e: _PRIORITY.index(e[0]))
        text = {"duplicate": "duplicated packet: reply to seq {1} received twice",
                "out_of_order": "out-of-order packet: reply to seq {1} arrived after a newer "
                                "request",
                "unexpected": "unexpected packet: reply to seq {1}, never sent",
                "malformed": "malformed packet: {2}",
                "old_version": "packet of another protocol version: {2}",
                "retransmit": "missing reply to seq {1} ({2}); retransmitted"}[first[0]]
        raise self.trip(_LINK_FAULTS[first[0]], text.format(*first), events)

    def _call(self, phase, fn, *args):
        self._phase = phase
        try:
            out = fn(*args)
        except LinkError as exc:
            raise self.trip("link", str(exc)) from None
        self._link_events()
        return out

    # ---- Equipment protocol ----
    def reset(self, *, q0=None, seed=None):
        """Reset the device and the checks; refused while a fault is latched."""
        if self.fault is not None:
            raise SafetyFault(f"safety supervisor: expected an acknowledged fault before reset, "
                              f"got a latched fault ({self.fault.kind}: {self.fault.reason})")
        self._clear_state()
        self.tick = 0
        self._t_reset = self.clock()
        reading = self._call("reset", lambda: self.inner.reset(q0=q0, seed=seed))
        self.last_command = np.zeros(2)
        self._check_reading(reading)
        self._phase = "loop"
        return reading

    def write(self, volts) -> None:
        """Check and forward a command; after a fault, send zero and raise."""
        if self.fault is not None:
            raise self.trip(self.fault.kind, self.fault.reason)
        self._phase = "write"
        lim = self.limits
        v = np.asarray(volts, dtype=float).reshape(-1)
        if v.shape != (2,):
            raise self.trip("command", f"command: expected 2 voltages, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise self.trip("command", f"command not finite: {v.tolist()}")
        vmax = np.asarray(lim.v_max)
        if np.any(np.abs(v) > vmax):
            if lim.voltage_policy == "clamp":
                v = np.clip(v, -vmax, vmax)
            else:
                j = int(np.argmax(np.abs(v) - vmax))
                raise self.trip("command", f"command of joint {j + 1} {v[j]:.4g} V beyond "
                                           f"+-{vmax[j]:.4g} V")
        self._call("write", self.inner.write, v)
        self.last_command = v.copy()
        self._phase = "loop"

    def wait_until(self, t: float) -> None:
        """Forward; link failures latch a fault."""
        self._call("wait", self.inner.wait_until, t)
        self._phase = "loop"

    def read(self):
        """Read from the device and check the reading; a violation latches and raises."""
        if self.fault is not None:
            raise self.trip(self.fault.kind, self.fault.reason)
        self.tick += 1
        reading = self._call("read", self.inner.read)
        self._check_reading(reading)
        self._phase = "loop"
        return reading

    def close(self) -> None:
        """Zero the outputs (best effort) and close the device."""
        self.command_zero()
        self.inner.close()

    # ---- checks ----
    def _check_reading(self, r) -> None:
        lim = self.limits
        t = float(r.t)
        counts = np.asarray(r.counts)
        if not math.isfinite(t) or counts.shape != (2,) \
                or not np.all(np.isfinite(counts.astype(float))):
            raise self.trip("reading", f"reading not finite: t = {r.t!r}, "
                                       f"counts = {counts.tolist()!r}")
        status = int(r.status)
        if status & STATUS_NOT_HOMED:
            raise self.trip("reading", "device reports it is not homed (no reset)")
        if status & STATUS_WATCHDOG:
            raise self.trip("device", "device watchdog tripped (no command within its timeout)")
        if status & STATUS_DEVICE_FAULT:
            raise self.trip("device", f"device reports a fault (status {status:#06x})")
        rtt = r.info.get("rtt") if isinstance(r.info, dict) else None
        if rtt is not None and lim.max_latency is not None and math.isfinite(rtt) \
                and rtt > lim.max_latency:
            raise self.trip("stale", f"stale reply: round trip {rtt * 1e3:.2f} ms > "
                                     f"{lim.max_latency * 1e3:.2f} ms")
        q = counts_to_angle(counts, self.counts_per_rev)
        for j in range(2):
            if not lim.q_min[j] <= q[j] <= lim.q_max[j]:
                raise self.trip("angle", f"angle of joint {j + 1} {q[j]:.4f} rad outside "
                                         f"[{lim.q_min[j]}, {lim.q_max[j]}] rad")
        if self._last is not None:
            t_prev, q_prev, c_prev = self._last
            dt = t - t_prev
            if dt < 0:
                raise self.trip("out_of_order", f"out-of-order reading: device time {t:.6f} s "
                                                f"before the previous {t_prev:.6f} s")
            if dt == 0:
                raise self.trip("stale", f"stale reading: device time did not advance from "
                                         f"{t_prev:.6f} s")
            if dt > lim.max_gap:
                raise self.trip("stale", f"readings {dt * 1e3:.1f} ms apart (limit "
                                         f"{lim.max_gap * 1e3:.1f} ms)")
            speed = np.abs(q - q_prev) / dt
            for j in range(2):
                if speed[j] > lim.qd_max[j]:
                    raise self.trip("speed", f"speed of joint {j + 1} {speed[j]:.3g} rad/s above "
                                             f"{lim.qd_max[j]:.3g} rad/s (counts "
                                             f"{int(c_prev[j])} -> {int(counts[j])} in "
                                             f"{dt * 1e3:.1f} ms)")
            same = counts == c_prev
            pushed = np.abs(self.last_command) >= lim.freeze_volts
            self._freeze_run = np.where(same & pushed, self._freeze_run + 1, 0)
            for j in range(2):
                if self._freeze_run[j] >= lim.freeze_ticks:
                    raise self.trip("freeze", f"sensor freeze suspected on joint {j + 1}: counts "
                                              f"unchanged at {int(counts[j])} for "
                                              f"{self._freeze_run[j]} readings while commanded "
                                              f"{self.last_command[j]:.3g} V")
        self._sat_run = self._sat_run + 1 if status & STATUS_CURRENT_LIMIT else 0
        if self._sat_run >= lim.saturation_ticks:
            raise self.trip("saturation", f"motor driver at its current limit for "
                                          f"{self._sat_run} readings in a row")
        self._last = (t, q, counts.copy())
