"""Fault injection for the served device and its transport.

Seven kinds, each switched on at a device time ``at`` [s] (default 0.5 s):

=============  ==========  =====================================================================
kind           value       effect
=============  ==========  =====================================================================
``loss``       p = 1.0     each request is lost with probability p, for ``for`` seconds (default
                           forever) or the first ``n`` losses: the device never sees it, so no
                           reply either (a broken cable loses both directions)
``delay``      ms = 3.0    each reply leaves ``ms`` milliseconds late, for ``for`` seconds
``duplicate``  copies = 1  the next ``n`` replies (default 1) are sent 1 + copies times
``reorder``    -           the next ``n`` replies (default 1) are each held back and sent just
                           before the reply that follows them (in a request/reply link that is
                           what reordering looks like: an old reply arrives after a newer
                           request was sent)
``glitch``     counts=1000 the encoder of ``joint`` (1, 2 or 0 = both; default 1) jumps by
                           ``counts`` and keeps the offset (spurious or missed pulses)
``freeze``     -           the encoder reading of ``joint`` (default 0 = both) stops changing
``saturate``   volts = 0.3 the motor driver of ``joint`` (default 0 = both) clips at +-volts and
                           reports ``STATUS_CURRENT_LIMIT`` while it clips
=============  ==========  =====================================================================

The first four act on the transport (:class:`TransportFaults`, used by the device server); the
last three inside the device (:class:`FaultyEquipment`, wraps any Equipment, also in process).

Specification strings (``viscoarm device-sim --fault SPEC``): ``KIND[:VALUE][,key=value...]``
with keys ``at`` [s], ``for`` [s], ``n`` (loss, duplicate, reorder), ``joint`` and the main value's
name (``p``, ``ms``, ``copies``, ``counts``, ``volts``), e.g. ``loss``, ``loss:0.3,at=1``,
``delay:6``, ``glitch:800,joint=2``, ``saturate:0.3``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .protocol import STATUS_CURRENT_LIMIT, Reading

TRANSPORT_KINDS = ("loss", "delay", "duplicate", "reorder")
DEVICE_KINDS = ("glitch", "freeze", "saturate")
KINDS = TRANSPORT_KINDS + DEVICE_KINDS
# main value name and default of each kind (None: the kind takes no value)
_MAIN = {"loss": ("p", 1.0), "delay": ("ms", 3.0), "duplicate": ("copies", 1), "reorder": None,
         "glitch": ("counts", 1000), "freeze": None, "saturate": ("volts", 0.3)}


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    at : float
        Device time the fault starts [s].
    duration : float
        How long it lasts [s] (``inf``: to the end; loss and delay only).
    n : int or None
        Number of packets affected (loss, duplicate, reorder); None: unlimited for loss, 1 for
        duplicate and reorder.
    value : float
        Main value: loss probability [-], delay [ms], extra copies [-], glitch [counts],
        saturation voltage [V]; unused by reorder and freeze.
    joint : int
        1 or 2, or 0 for both (glitch, freeze, saturate).
    """

    kind: str
    at: float = 0.5
    duration: float = math.inf
    n: int | None = None
    value: float = 0.0
    joint: int = 0

    def active(self, t: float) -> bool:
        """True while device time ``t`` [s] is in ``[at, at + duration)``."""
        return self.at <= t < self.at + self.duration

    def joints(self) -> list[int]:
        """Joint indices (0-based) the fault acts on."""
        return [0, 1] if self.joint == 0 else [self.joint - 1]


def _number(spec: str, key: str, text: str, *, integer=False, lo=None, hi=None, lo_open=False):
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    ok = math.isfinite(v) and (not integer or v.is_integer())
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = ""
        if lo is not None:
            rng = f" in {'(' if lo_open else '['}{lo}, {hi if hi is not None else 'inf'}]"
        kind = "an integer" if integer else "a number"
        raise ParameterError(f"fault {spec!r} {key}: expected {kind}{rng}, got {text!r}")
    return int(v) if integer else v


def parse_fault(spec: str) -> FaultSpec:
    """Parse ``KIND[:VALUE][,key=value...]`` (see module docstring) into a :class:`FaultSpec`.

    Raises
    ------
    ParameterError
        Unknown kind or key, or a value out of range, with a one-line message.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError(f"fault: expected KIND[:VALUE][,key=value...] with KIND one of "
                             f"{', '.join(KINDS)}, got {spec!r}")
    head, _, rest = spec.strip().partition(":")
    kind = head.strip().lower()
    if kind not in KINDS:
        raise ParameterError(f"fault {spec!r}: expected a kind among {', '.join(KINDS)}, "
                             f"got {head!r}")
    main = _MAIN[kind]
    fields = {"at": 0.5, "for": math.inf, "n": None, "joint": 1 if kind == "glitch" else 0,
              "value": main[1] if main else 0.0}
    items = [s.strip() for s in rest.split(",")] if rest else []
    for i, item in enumerate(items):
        key, eq, val = item.partition("=")
        key = key.strip().lower()
        if not eq:
            if i != 0 or main is None:
                raise ParameterError(f"fault {spec!r}: expected key=value, got {item!r}")
            key, val = main[0], item
        if main and key == main[0]:
            if kind == "loss":
                fields["value"] = _number(spec, key, val, lo=0.0, hi=1.0, lo_open=True)
            elif kind == "duplicate":
                fields["value"] = _number(spec, key, val, integer=True, lo=1, hi=100)
            elif kind == "glitch":
                fields["value"] = _number(spec, key, val, integer=True)
                if fields["value"] == 0:
                    raise ParameterError(f"fault {spec!r} counts: expected a non-zero integer, "
                                         f"got {val!r}")
            else:   # delay [ms], saturate [V]
                fields["value"] = _number(spec, key, val, lo=0.0, hi=1e4, lo_open=kind == "delay")
        elif key == "at":
            fields["at"] = _number(spec, key, val, lo=0.0)
        elif key == "for":
            fields["for"] = _number(spec, key, val, lo=0.0, lo_open=True)
        elif key == "n" and kind in ("loss", "duplicate", "reorder"):
            fields["n"] = _number(spec, key, val, integer=True, lo=1)
        elif key == "joint" and kind in DEVICE_KINDS:
            fields["joint"] = _number(spec, key, val, integer=True, lo=0, hi=2)
        else:
            allowed = ["at"] + (["for"] if kind in ("loss", "delay") else []) + \
                      (["n"] if kind in ("loss", "duplicate", "reorder") else []) + \
                      (["joint"] if kind in DEVICE_KINDS else []) + ([main[0]] if main else [])
            raise ParameterError(f"fault {spec!r}: expected a key among {', '.join(allowed)}, "
                                 f"got {key!r}")
    return FaultSpec(kind=kind, at=fields["at"], duration=fields["for"], n=fields["n"],
                     value=float(fields["value"]), joint=int(fields["joint"]))


def split_faults(specs) -> tuple[list[FaultSpec], list[FaultSpec]]:
    """Split specs (strings or FaultSpec) into (transport faults, device faults)."""
    parsed = [s if isinstance(s, FaultSpec) else parse_fault(s) for s in specs]
    return ([f for f in parsed if f.kind in TRANSPORT_KINDS],
            [f for f in parsed if f.kind in DEVICE_KINDS])


class TransportFaults:
    """Decides the fate of each outgoing reply of the device server.

    Parameters
    ----------
    faults : list of FaultSpec
        Transport faults (loss, delay, duplicate, reorder).
    seed : int
        Seed of the loss draws (numpy Generator).

    Notes
    -----
    :meth:`lose` decides whether an incoming request is lost; :meth:`plan` returns a list of
    ``(delay [s], packet)`` to send for one reply: one, several (duplicated), none (held back by
    ``reorder``) or two (the held one released just before the next).
    """

    def __init__(self, faults, *, seed: int = 0):
        self.faults = [f for f in faults if f.kind in TRANSPORT_KINDS]
        self.rng = np.random.default_rng(seed)
        self._used = {id(f): 0 for f in self.faults}
        self._held: bytes | None = None
        self.counts = {k: 0 for k in TRANSPORT_KINDS}

    def lose(self, t: float) -> bool:
        """True if a request arriving at device time ``t`` [s] is lost."""
        for f in self.faults:
            if f.kind == "loss" and f.active(t) and (f.n is None or self._used[id(f)] < f.n) \
                    and self.rng.random() < f.value:
                self._used[id(f)] += 1
                self.counts["loss"] += 1
                return True
        return False

    def plan(self, packet: bytes, t: float) -> list[tuple[float, bytes]]:
        """What to send for ``packet``, a reply produced at device time ``t`` [s]."""
        delay, copies, hold = 0.0, 1, False
        for f in self.faults:
            if f.kind == "loss" or (f.kind == "delay" and not f.active(t)):
                continue
            if f.kind in ("duplicate", "reorder") and (t < f.at or self._used[id(f)] >= (f.n or 1)):
                continue
            if f.kind == "delay":
                delay += f.value * 1e-3
                self.counts["delay"] += 1
            elif f.kind == "duplicate":
                copies += int(f.value)
                self._used[id(f)] += 1
                self.counts["duplicate"] += 1
            elif f.kind == "reorder" and self._held is None:
                hold = True
                self._used[id(f)] += 1
                self.counts["reorder"] += 1
        if hold:
            self._held = packet
            return []
        return self._release([(delay, packet)] * copies, delay)

    def _release(self, out, delay=0.0):
        if self._held is not None:
            out = [(delay, self._held)] + out
            self._held = None
        return out


class FaultyEquipment:
    """Wraps an Equipment and injects device faults (glitch, freeze, saturate).

    Parameters
    ----------
    inner : Equipment
        The device (e.g. ``SimulatedArm``).
    faults : list of FaultSpec or str
        Device faults; transport kinds are refused (they need a transport).

    Attributes
    ----------
    applied : ndarray, shape (2,)
        Voltages the (possibly clipped) driver received last [V].
    """

    def __init__(self, inner, faults):
        parsed = [f if isinstance(f, FaultSpec) else parse_fault(f) for f in faults]
        for f in parsed:
            if f.kind not in DEVICE_KINDS:
                raise ParameterError(f"FaultyEquipment fault: expected one of "
                                     f"{', '.join(DEVICE_KINDS)} (transport faults need the UDP "
                                     f"server), got {f.kind!r}")
        self.inner, self.faults = inner, parsed
        self.counts_per_rev = inner.counts_per_rev
        self._t = 0.0
        self._frozen = {}          # joint -> frozen count
        self._clipping = False
        self.applied = np.zeros(2)

    def _filter(self, r: Reading) -> Reading:
        self._t = float(r.t)
        counts = np.array(r.counts, dtype=np.int64).copy()
        for f in self.faults:
            if r.t < f.at:
                continue
            for j in f.joints():
                if f.kind == "glitch":
                    counts[j] += int(f.value)
                elif f.kind == "freeze":
                    counts[j] = self._frozen.setdefault(j, int(counts[j]))
        status = r.status | (STATUS_CURRENT_LIMIT if self._clipping else 0)
        return Reading(t=r.t, counts=counts, status=status, info=dict(r.info))

    def reset(self, *, q0=None, seed=None) -> Reading:
        self._frozen.clear()
        self._clipping = False
        self.applied = np.zeros(2)
        return self._filter(self.inner.reset(q0=q0, seed=seed))

    def rearm(self, *, seed=None) -> Reading:
        """The inner device's :meth:`~viscoarm.equipment.simulated.SimulatedArm.rearm` (a reset
        that leaves the arm where it is), the injected faults starting over like ``reset``."""
        self._frozen.clear()
        self._clipping = False
        self.applied = np.zeros(2)
        return self._filter(self.inner.rearm(seed=seed))

    def read(self) -> Reading:
        return self._filter(self.inner.read())

    def write(self, volts) -> None:
        v = np.array(volts, dtype=float).reshape(2)
        self._clipping = False
        for f in self.faults:
            if f.kind == "saturate" and self._t >= f.at:
                for j in f.joints():
                    if abs(v[j]) > f.value:
                        v[j] = math.copysign(f.value, v[j])
                        self._clipping = True
        self.applied = v
        self.inner.write(v)

    def wait_until(self, t: float) -> None:
        self.inner.wait_until(t)
        self._t = max(self._t, float(t))

    @property
    def t(self) -> float:
        """Device time of the wrapped device [s] (NaN if it does not expose one)."""
        return float(getattr(self.inner, "t", math.nan))

    def close(self) -> None:
        self.inner.close()
