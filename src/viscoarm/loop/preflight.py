"""The real-time pre-flight: measure the link to a device before the first voltage is written,
refuse a link that cannot hold the period, and set the stale-reply limit from the measurement
(used by :func:`viscoarm.loop.realtime.run_on_device`; docs/SAFETY.md "Pre-flight").

:func:`preflight` resets the device (outputs zero) and times :data:`PREFLIGHT_EXCHANGES` READ
round trips paced as the loop paces them; :class:`LinkReport` holds what it measured and
decided. :class:`SimulatedClock` is the host clock of a loop in simulated time (a lockstep
device, tests): nothing here depends on the machine's speed when it is used.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..equipment.udp import LinkTimeout, pace_until

#: READ round trips timed by the pre-flight (assumed: a few hundred put about three samples
#: beyond the 99th percentile; paced every quarter period, 0.64 s at 100 Hz).
PREFLIGHT_EXCHANGES = 256
#: Share of the period the two exchanges of a tick (READ, WRITE) may take at the 99th percentile
#: of the pre-flight round trips (assumed: the rest is for the controller step and the pacing
#: jitter).
LINK_BUDGET = 0.5
#: Stale-reply limit = STALE_FACTOR x the worst pre-flight round trip (assumed: the worst of a
#: few hundred exchanges, with room for the rarer spikes of a longer run) ...
STALE_FACTOR = 3.0
#: ... kept within these fractions of the period (assumed: below 0.3 of a period the limit trips
#: on the scheduling spikes of an ordinary operating system that a few hundred exchanges do not
#: show (2.3 ms seen under SCHED_FIFO on a loaded 2-core host, 3.5-5 ms without it); a reply
#: later than 0.6 of a period leaves too little of the tick for the command).
STALE_BOUNDS = (0.3, 0.6)


class SimulatedClock:
    """A host clock for the real-time loop that advances only when the loop sleeps, plus
    ``resolution`` per reading (so a busy-wait ends): the loop's pacing, lateness and deadlines
    in simulated time, independent of the machine's speed. Used for lockstep devices by
    :func:`run_on_device`; ``run_realtime(..., clock=c, sleep=c.sleep, spin=0)``.

    Parameters
    ----------
    resolution : float
        Time one reading of the clock takes [s] (default 1 ns).
    """

    def __init__(self, resolution: float = 1e-9):
        self.now = 0.0
        self.resolution = float(resolution)

    def __call__(self) -> float:
        self.now += self.resolution
        return self.now

    def sleep(self, d: float) -> None:
        """Advance by ``d`` [s] (negative: nothing)."""
        self.now += max(float(d), 0.0)


@dataclass(frozen=True)
class LinkReport:
    """What the pre-flight measured and decided (:func:`preflight`).

    Attributes
    ----------
    url : str
    n : int
        Round trips timed.
    p50, p99, max : float
        Round-trip statistics [s].
    period : float
        Loop period [s].
    lockstep : bool
        The device runs in simulated time (no wall-clock requirement).
    ok : bool
        The link holds the period with margin (always True for a lockstep device).
    stale_limit : float or None
        Stale-reply limit set from the measurement [s] (None: none, a lockstep device).
    lost : int
        Exchanges without a reply within the client's timeout and retransmission.
    """

    url: str
    n: int
    p50: float
    p99: float
    max: float
    period: float
    lockstep: bool
    ok: bool
    stale_limit: float | None
    lost: int = 0

    @property
    def needed(self) -> float:
        """Largest p99 round trip the period allows [s]: ``LINK_BUDGET * period / 2``."""
        return LINK_BUDGET * self.period / 2.0

    def measured(self) -> str:
        lost = f" ({self.lost} without a reply)" if self.lost else ""
        return (f"{self.n} round trips p50 {self.p50 * 1e3:.2f} ms, p99 {self.p99 * 1e3:.2f} ms, "
                f"max {self.max * 1e3:.2f} ms{lost}")

    def line(self) -> str:
        """One line for the user (stdout)."""
        if self.lockstep:
            return (f"pre-flight {self.url}: {self.measured()}; lockstep device: the loop runs in "
                    f"the device's simulated time, no round-trip limit")
        lo, hi = (f * self.period * 1e3 for f in STALE_BOUNDS)
        return (f"pre-flight {self.url}: {self.measured()}; period {self.period * 1e3:.1f} ms "
                f"needs p99 <= {self.needed * 1e3:.2f} ms; stale-reply limit "
                f"{self.stale_limit * 1e3:.2f} ms ({STALE_FACTOR:g} x max, within "
                f"[{lo:.1f}, {hi:.1f}] ms)")

    def refusal(self) -> str:
        """The one-line error when the link cannot hold the period."""
        return (f"device {self.url}: expected a link and machine that hold the "
                f"{self.period * 1e3:.1f} ms period with margin (p99 round trip <= "
                f"{self.needed * 1e3:.2f} ms, {LINK_BUDGET:g} of the period for a tick's two "
                f"exchanges), got {self.measured()}; nothing was written to the device (a "
                f"loaded host: try --rt-priority on both ends, docs/SAFETY.md)")

    def to_dict(self) -> dict:
        return {"url": self.url, "n": self.n, "rtt_p50_s": self.p50, "rtt_p99_s": self.p99,
                "rtt_max_s": self.max, "period_s": self.period, "lockstep": self.lockstep,
                "ok": self.ok, "stale_limit_s": self.stale_limit,
                "needed_p99_s": self.needed, "lost": self.lost}


def stale_limit_from(rtt_max: float, period: float) -> float:
    """``STALE_FACTOR * rtt_max`` within ``STALE_BOUNDS`` of ``period`` [s]."""
    lo, hi = (f * period for f in STALE_BOUNDS)
    return float(min(max(STALE_FACTOR * rtt_max, lo), hi))


def preflight(dev, period: float, *, q0, seed=None, n: int = PREFLIGHT_EXCHANGES,
              clock=time.perf_counter, sleep=time.sleep, spin: float = 1e-3) -> LinkReport:
    """Measure the link to ``dev`` before a run: RESET at ``q0`` (outputs zero), then ``n`` READ
    round trips, each started a quarter period after the previous one (back to back for a
    lockstep device); nothing is written. An exchange without a reply counts with the time it
    took to give up; the measurement stops early once four exchanges exceeded the budget (the
    99th percentile of the full count would then exceed it too).

    Parameters
    ----------
    dev : UdpEquipment
        Connected (HELLO done); its ``rtt`` is the last round trip [s].
    period : float
        Loop period [s].
    q0 : array_like, shape (2,)
        Reset posture [rad] (the run's start).
    seed : int, optional
        Passed to the reset.
    n : int
        Round trips timed (>= 10).
    clock, sleep : callable
        Pacing of the exchanges (wall clock; tests give a :class:`SimulatedClock`).
    spin : float
        Busy-wait stretch of the pacing [s] (0 with a simulated clock).

    Returns
    -------
    LinkReport

    Raises
    ------
    LinkError
        The device did not answer (the caller turns it into a one-line error).
    """
    dev.reset(q0=q0, seed=seed)
    rtts = []
    lost = 0
    budget = LINK_BUDGET * period / 2.0
    gap = 0.0 if dev.lockstep else period / 4.0
    t_next = clock()
    for _ in range(n):
        if gap:
            pace_until(t_next, spin=spin, clock=clock, sleep=sleep)
            t_next = max(t_next + gap, clock())
        t_send = clock()
        try:
            dev.read()             # a retransmission counts with the time it cost
        except LinkTimeout:
            lost += 1              # measured as the time it took to give up
        rtts.append(clock() - t_send)
        if not dev.lockstep and sum(r > budget for r in rtts) >= 4:
            break                  # four exchanges beyond the budget: p99 of 256 is too
    dev.pop_link_events()          # the run starts with a clean slate of link events
    rtts = np.asarray(rtts)
    p50, p99, worst = (float(x) for x in (np.percentile(rtts, 50), np.percentile(rtts, 99),
                                          np.max(rtts)))
    if dev.lockstep:
        if lost:
            raise LinkTimeout(f"device {dev.url}: {lost} of {len(rtts)} pre-flight READs "
                              f"unanswered")
        return LinkReport(dev.url, len(rtts), p50, p99, worst, period, True, True, None, 0)
    ok = bool(p99 <= budget and lost == 0 and len(rtts) == n)
    return LinkReport(dev.url, len(rtts), p50, p99, worst, period, False, ok,
                      stale_limit_from(worst, period), lost)
