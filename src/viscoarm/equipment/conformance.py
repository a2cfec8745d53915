"""A conformance check of the I/O protocol, in the spirit of Gymnasium's ``check_env``:
:func:`check_equipment` drives any device through the semantics every viscoarm loop relies on.

What it checks (each a named :class:`Check` in the report, in this order):

``counts_per_rev``      two positive integer counts per revolution
``reset``               ``reset(q0=, seed=)`` returns a :class:`Reading` at device time 0 with
                        two integer counts within a few counts of ``q0`` and no fault bit
``reset-refuses-q0``    a q0 that is not two finite angles raises, and nothing moves
``hold-at-rest``        zero volts for 0.1 s from rest: the counts stay within a few counts
``time``                ``wait_until`` advances device time to the instants asked (monotonic)
``responds``            a few volts for 0.1 s move the joints (the outputs reach the plant)
``write-shape``         a command that is not two voltages raises
``saturation``          a command beyond the DA range raises or sets ``STATUS_DA_SATURATED``
``determinism``         the same seed and commands give the same counts (simulated devices)
``refuses-nan``         a NaN command raises, or is applied as 0 V with ``STATUS_DA_SATURATED``
``close``               ``close()`` leaves the outputs at zero and can be called twice

A third-party device implementer runs it on their own class::

    from viscoarm.equipment.conformance import check_equipment
    report = check_equipment(MyArm(), deterministic=False)   # raises on any failure
    print(report)

The outputs after ``close`` are judged from ``output()`` when given (the voltages or torques
the plant sees, e.g. the far side of a bridge), else from a ``read()`` after close when the
device still answers one with ``info["v_da"]`` or ``info["tau"]``; otherwise that part is
reported as not checked.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import ViscoarmError
from .protocol import (STATUS_DA_SATURATED, STATUS_DEVICE_FAULT, STATUS_NOT_HOMED,
                       STATUS_WATCHDOG, Reading, angle_to_counts)

#: fault bits that must be clear after a reset
_FAULT_BITS = STATUS_DEVICE_FAULT | STATUS_WATCHDOG | STATUS_NOT_HOMED


class EquipmentNonConformance(ViscoarmError):
    """A device failed :func:`check_equipment` (the message lists every failed check)."""


@dataclass
class Check:
    """One check: its name, ``"pass"``, ``"fail"`` or ``"not checked"``, and what was seen."""

    name: str
    outcome: str
    detail: str = ""


@dataclass
class ConformanceReport:
    """The checks of one device, in order."""

    device: str
    checks: list = field(default_factory=list)

    @property
    def failures(self) -> list:
        return [c for c in self.checks if c.outcome == "fail"]

    @property
    def ok(self) -> bool:
        return not self.failures

    def __str__(self) -> str:
        lines = [f"check_equipment({self.device}): "
                 f"{'conforms' if self.ok else f'{len(self.failures)} failed'}"]
        lines += [f"  {c.outcome:11s} {c.name}: {c.detail}" for c in self.checks]
        return "\n".join(lines)


def _is_reading(r) -> bool:
    return isinstance(r, Reading) or all(hasattr(r, a) for a in ("t", "counts", "status"))


def _counts(r) -> np.ndarray:
    c = np.asarray(r.counts)
    if c.shape != (2,) or not np.issubdtype(c.dtype, np.integer):
        raise AssertionError(f"counts: expected 2 integers, got {c!r} (dtype {c.dtype})")
    return c.astype(np.int64)


def check_equipment(dev, *, q0=(0.5236, 1.5708), seed: int = 0, period: float = 0.01,
                    volts: float = 3.0, tolerance_counts: int = 3, deterministic: bool = True,
                    time_tolerance: float | None = None, output: Callable | None = None,
                    strict: bool = True) -> ConformanceReport:
    """Check that ``dev`` implements the I/O protocol (:mod:`viscoarm.equipment.protocol`).

    Parameters
    ----------
    dev : Equipment
        The device. It is reset, driven for about 1 s of device time, and closed.
    q0 : (2,) [rad]
        Posture of the resets (the default reach's start, inside every arm's joint limits).
    seed : int
        Seed of the resets.
    period : float
        Step of the waits [s].
    volts : float
        Command of the ``responds`` check [V] (above the dead zone, far below the DA range).
    tolerance_counts : int
        Counts a reading may differ from the expected posture (encoder noise).
    deterministic : bool
        Run the ``determinism`` check (False for hardware and wall-clock devices).
    time_tolerance : float, optional
        How far device time may be from the instant asked [s] (default 1e-9 s for a
        deterministic device, one period for a free-running one).
    output : callable, optional
        ``output() -> (2,)``: what the plant receives now (volts or torques); used by the
        ``close`` check.
    strict : bool
        Raise :class:`EquipmentNonConformance` if a check fails (else only report it).

    Returns
    -------
    ConformanceReport
    """
    rep = ConformanceReport(device=type(dev).__name__)
    tol_t = time_tolerance if time_tolerance is not None else (1e-9 if deterministic else period)
    q0 = np.asarray(q0, float)

    def run(name, fn):
        try:
            detail = fn()
        except _NotChecked as exc:
            rep.checks.append(Check(name, "not checked", str(exc)))
            return False
        except Exception as exc:      # noqa: BLE001 - any exception is a finding
            rep.checks.append(Check(name, "fail", f"{exc.__class__.__name__}: {exc}"))
            return False
        rep.checks.append(Check(name, "pass", detail or ""))
        return True

    def c_cpr():
        cpr = getattr(dev, "counts_per_rev", None)
        ok = (isinstance(cpr, tuple) and len(cpr) == 2
              and all(isinstance(c, (int, np.integer)) and c > 0 for c in cpr))
        if not ok:
            raise AssertionError(f"expected a tuple of 2 positive ints, got {cpr!r}")
        return f"{cpr}"

    cpr = getattr(dev, "counts_per_rev", (1, 1))
    expected = angle_to_counts(q0, cpr)

    def reset():
        r = dev.reset(q0=q0, seed=seed)
        if not _is_reading(r):
            raise AssertionError(f"reset: expected a Reading, got {type(r).__name__}")
        return r

    def near(r, what):
        c = _counts(r)
        if np.any(np.abs(c - expected) > tolerance_counts):
            raise AssertionError(f"{what}: counts {c.tolist()} more than {tolerance_counts} "
                                 f"from {expected.tolist()}")
        return c

    def c_reset():
        r = reset()
        if not (isinstance(r.t, (float, int, np.floating)) and math.isfinite(r.t)
                and abs(r.t) <= tol_t):
            raise AssertionError(f"reading.t after reset: expected 0 s, got {r.t!r}")
        if int(r.status) & _FAULT_BITS:
            raise AssertionError(f"status after reset: expected no fault bit, got {int(r.status):#x}")
        if not isinstance(getattr(r, "info", {}), dict):
            raise AssertionError("reading.info: expected a dict")
        c = near(r, "after reset")
        return f"counts {c.tolist()} at q0 {q0.round(4).tolist()} rad"

    def c_bad_q0():
        for bad in ((math.nan, 0.0), (0.0, 0.0, 0.0)):
            try:
                dev.reset(q0=bad, seed=seed)
            except Exception:       # noqa: BLE001 - refused, as it should be
                continue
            raise AssertionError(f"reset(q0={bad}): expected an error, got a reading")
        return "NaN and 3 angles refused"

    def ticks(n, command):
        """``n`` ticks as a loop runs them: write, wait one period, read; the last reading."""
        r = None
        for k in range(n):
            dev.write(command(k))
            dev.wait_until((k + 1) * period)
            r = dev.read()
        return r

    def c_hold():
        reset()
        r = ticks(10, lambda k: np.zeros(2))
        c = near(r, "after 0.1 s at 0 V")
        return f"counts {c.tolist()} after {10 * period:g} s"

    def c_time():
        reset()
        dev.write(np.zeros(2))
        last = 0.0
        for k in range(5):
            t = (k + 1) * period
            dev.wait_until(t)
            r = dev.read()
            if not (r.t >= last - 1e-12 and abs(r.t - t) <= tol_t):
                raise AssertionError(f"after wait_until({t:g}): device time {r.t!r}")
            last = r.t
        return f"t = {last:.6g} s after 5 waits"

    def c_responds():
        c0 = _counts(reset())
        c = _counts(ticks(10, lambda k: np.full(2, float(volts))))
        dev.write(np.zeros(2))
        moved = np.abs(c - c0)
        if np.any(moved <= tolerance_counts):
            raise AssertionError(f"{volts:g} V for {10 * period:g} s moved the joints by "
                                 f"{moved.tolist()} counts only")
        return f"moved {moved.tolist()} counts"

    def c_shape():
        reset()
        for bad in (np.zeros(3), np.zeros(1)):
            try:
                dev.write(bad)
            except Exception:       # noqa: BLE001
                continue
            raise AssertionError(f"write of shape {bad.shape}: expected an error")
        return "shapes (3,) and (1,) refused"

    def c_saturation():
        reset()
        try:
            dev.write(np.array([1e3, -1e3]))
        except Exception as exc:    # noqa: BLE001 - refused outright
            return f"refused ({exc.__class__.__name__})"
        dev.wait_until(period)
        r = dev.read()
        dev.write(np.zeros(2))
        if not int(r.status) & STATUS_DA_SATURATED:
            raise AssertionError(f"1000 V: expected STATUS_DA_SATURATED, got status "
                                 f"{int(r.status):#x}")
        return "STATUS_DA_SATURATED set"

    def c_determinism():
        if not deterministic:
            raise _NotChecked("deterministic=False")
        seqs = []
        for _ in range(2):
            reset()
            out = []
            for k in range(20):
                dev.write(np.array([volts * math.sin(k / 3), -volts * math.cos(k / 4)]))
                dev.wait_until((k + 1) * period)
                out.append(_counts(dev.read()).tolist())
            seqs.append(out)
            dev.write(np.zeros(2))
        if seqs[0] != seqs[1]:
            k = next(i for i, (a, b) in enumerate(zip(*seqs)) if a != b)
            raise AssertionError(f"same seed, same commands: counts differ at tick {k} "
                                 f"({seqs[0][k]} vs {seqs[1][k]})")
        return "20 ticks equal"

    def c_nan():
        reset()
        try:
            dev.write(np.array([math.nan, 0.0]))
        except Exception as exc:    # noqa: BLE001
            return f"refused ({exc.__class__.__name__})"
        dev.wait_until(period)
        r = dev.read()
        info = getattr(r, "info", {}) or {}
        applied = info.get("v_da", info.get("tau"))
        if not int(r.status) & STATUS_DA_SATURATED:
            raise AssertionError(f"NaN command accepted without STATUS_DA_SATURATED (status "
                                 f"{int(r.status):#x})")
        if applied is not None and not np.all(np.asarray(applied, float) == 0.0):
            raise AssertionError(f"NaN command applied as {np.asarray(applied).tolist()}")
        return "applied as 0 V with STATUS_DA_SATURATED"

    def c_close():
        try:
            reset()
            dev.write(np.full(2, float(volts)))
            dev.wait_until(period)
        except Exception:       # noqa: BLE001 - a device that latched a fault may refuse
            pass
        dev.close()
        dev.close()              # a second close must not raise
        if output is not None:
            seen = np.asarray(output(), float)
            how = "output()"
        else:
            try:
                info = dev.read().info or {}
            except Exception:   # noqa: BLE001 - closed devices need not answer
                raise _NotChecked("closed twice; no output() and no read after close")
            seen = info.get("v_da", info.get("tau"))
            if seen is None:
                raise _NotChecked("closed twice; the reading after close has no v_da or tau")
            seen = np.asarray(seen, float)
            how = "read() after close"
        if not np.all(seen == 0.0):
            raise AssertionError(f"outputs after close ({how}): {seen.tolist()}")
        return f"outputs zero ({how}); closed twice"

    run("counts_per_rev", c_cpr)
    order = (("reset", c_reset), ("reset-refuses-q0", c_bad_q0), ("hold-at-rest", c_hold),
             ("time", c_time), ("responds", c_responds), ("write-shape", c_shape),
             ("saturation", c_saturation), ("determinism", c_determinism),
             ("refuses-nan", c_nan))
    for name, fn in order:
        run(name, fn)
        _acknowledge(dev)
    run("close", c_close)
    if strict and not rep.ok:
        raise EquipmentNonConformance(
            f"{rep.device}: expected a device that conforms to the I/O protocol, got "
            + "; ".join(f"{c.name}: {c.detail}" for c in rep.failures))
    return rep


class _NotChecked(Exception):
    """A check that does not apply to this device."""


def _acknowledge(dev) -> None:
    """Clear a latched supervisor fault between checks (a refusal may latch one)."""
    ack = getattr(dev, "acknowledge", None)
    if callable(ack) and getattr(dev, "fault", None) is not None:
        ack()
