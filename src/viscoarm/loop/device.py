"""Closed-loop runs on a device behind a URL: the one place that drives an arm over the bridge.

:func:`viscoarm.loop.engine.simulate` chooses how a run executes on the *simulated* arm; this
module is its counterpart for a device (``udp://HOST:PORT``, docs/PROTOCOL.md). Every run goes
through :class:`DeviceLink` and is always supervised
(:class:`~viscoarm.equipment.supervisor.SafetySupervisor`, then
:func:`~viscoarm.loop.realtime.run_realtime`):

* a **free-running** device (hardware, ``device-sim --clock wall``) is paced by the host's wall
  clock, after a pre-flight of the link (:mod:`.preflight`) that sets the stale-reply limit, or
  refuses a link that cannot hold the period;
* a **lockstep** device (``device-sim --clock lockstep``) runs in its simulated time, as fast as
  it answers (the loop's clock is a :class:`~viscoarm.loop.preflight.SimulatedClock`), under the
  same supervisor without a round-trip limit.

One link serves many runs: it connects once (HELLO: the counts per revolution must be the
preset's before anything is written), homes the counters once (the first RESET), and before
each run brings the arm to the run's start posture when the device's RESET leaves the arm where
it is (:class:`~viscoarm.loop.positioning.PositionedDevice`).

:class:`DeviceRunner` is what studies take as their ``runner`` (``RunSpec.runner``,
:func:`viscoarm.loop.runner.closed_loop`): it opens the link on first use, ends the study on a
safety fault (exit code 3) and keeps every completed run in its journal
(:mod:`.journal`) when one is set.
"""
from __future__ import annotations

import time

import numpy as np

from ..equipment.supervisor import SafetyLimits, SafetySupervisor
from ..equipment.udp import LinkError, UdpEquipment
from ..errors import ParameterError
from .positioning import MoveSettings, PositionedDevice
from .preflight import SimulatedClock, preflight
from .realtime import raise_if_faulted, run_realtime, set_rt_priority

#: Readings with unchanged counts under a command of 1 V or more before the supervisor suspects
#: a frozen encoder, in the runs of a link (assumed: 30 = 0.3 s. The default 10 is computed for
#: the paper preset from rest; at a slow velocity reversal the elbow's 4096-count encoder holds
#: one count for 0.1-0.2 s while the PD pushes 1-2 V against friction: with friction x2 a
#: training reach on a test arm faulted at 0.13 s with the default. The identification's
#: excitation uses 30 too; docs/SAFETY.md "Heuristics", limit (c)).
FREEZE_TICKS = 30


class DeviceLink:
    """One connection to a device, for any number of supervised runs (module docstring).

    Parameters
    ----------
    url : str
        ``udp://HOST:PORT``.
    params : Params
        The preset: the counts per revolution the device must report, the limits, the model of
        the moves between runs.
    key : bytes or path, optional
        Shared key of an authenticating device.
    timeout, retries : float [s], int
        Reply timeout and retransmissions of the client (a lockstep device: its slow timeout).
    rt_priority : int, optional
        SCHED_FIFO priority of the pre-flight and the loops.
    report : callable, optional
        Given the pre-flight's one-line summary.
    move : MoveSettings
        The moves to the start postures.

    Raises
    ------
    ParameterError
        Bad URL, no device answering HELLO there, counts per revolution other than the preset's
        (nothing written to the device).
    """

    def __init__(self, url: str, params, *, key=None, timeout: float = 0.004, retries: int = 1,
                 rt_priority: int | None = None, report=None,
                 move: MoveSettings = MoveSettings()):
        self.url, self.params, self.report = url, params, report
        self.rt_priority = rt_priority
        cpr = tuple(int(c) for c in params.equipment.encoder_counts)
        try:
            dev = UdpEquipment(url, timeout=timeout, retries=retries, counts_per_rev=cpr, key=key)
        except LinkError as exc:
            detail = str(exc).split(": ", 1)[-1]          # drop the repeated "device URL: "
            raise ParameterError(f"device {url}: expected a device answering HELLO, got: "
                                 f"{detail}") from None
        if dev.lockstep:             # nothing runs on the device while the host waits
            dev.timeout = max(dev.timeout, dev.slow_timeout)
        self.dev = dev
        self.move = move
        self.link = None             # the pre-flight's LinkReport (first run)
        self.positioned = None
        self.limits = None
        self.runs = 0

    @property
    def lockstep(self) -> bool:
        return self.dev.lockstep

    def describe(self) -> dict:
        """What the device said about itself and what the link measured (JSON)."""
        pos = self.positioned
        return {"url": self.url, "lockstep": self.dev.lockstep, "hold": self.dev.hold,
                "counts_per_rev": list(self.dev.counts_per_rev),
                "watchdog_s": self.dev.watchdog, "authenticated": self.dev.authenticated,
                "homed_at_connect": self.dev.homed,
                "homed_here": bool(pos.homed_here) if pos is not None else False,
                "runs": self.runs, "moves": len(pos.moves) if pos is not None else 0,
                "preflight": None if self.link is None else self.link.to_dict()}

    def equipment(self, q0, period: float | None = None) -> PositionedDevice:
        """The device as an Equipment for any supervised runner (e.g. the identification's
        excitation runs, which reset it at their own start postures): the pre-flight done (at
        ``q0`` [rad], ``period`` [s], default the preset's sample time), a
        :class:`~viscoarm.loop.positioning.PositionedDevice` whose ``reset(q0=...)`` brings the
        arm there first when the device holds it where it is."""
        if self.positioned is None:
            self._prepare(np.asarray(q0, float),
                          self.params.sample_time if period is None else float(period))
        return self.positioned

    def _prepare(self, q0, dt: float) -> None:
        """Pre-flight (once), limits from it, and the device that moves to each start."""
        restore = set_rt_priority(self.rt_priority)
        try:
            try:
                link = preflight(self.dev, dt, q0=q0, seed=None)
            except LinkError as exc:
                raise ParameterError(f"device {self.url}: expected answers to the pre-flight's "
                                     f"READ requests, got: {str(exc).split(': ', 1)[-1]}") \
                    from None
        finally:
            restore()
        if not link.ok:
            raise ParameterError(link.refusal())
        if self.report is not None:
            self.report(link.line())
        lim = SafetyLimits.from_params(self.params, freeze_ticks=FREEZE_TICKS,
                                       max_latency=link.stale_limit)
        if link.stale_limit is not None:          # a reply within the limit is not resent
            self.dev.timeout = max(self.dev.timeout, link.stale_limit)
        self.link, self.limits = link, lim
        # a device not homed at connection was homed by the pre-flight's RESET at the first
        # run's start, where the arm was placed: that run starts without a move
        self.positioned = PositionedDevice(self.dev, self.params, settings=self.move,
                                           limits=lim)

    def run(self, controller, traj, *, seed: int | None = 0, log_path=None, params=None,
            limits: SafetyLimits | None = None, miss_policy: str = "hold-then-fault",
            meta: dict | None = None, fsync="end", label: str | None = None,
            describe: bool = True):
        """One supervised run of ``controller`` along ``traj`` (the arm brought to ``traj.q[0]``
        first when the device holds it where it is).

        Parameters
        ----------
        controller, traj, seed, miss_policy, fsync, label, describe
            As :func:`~viscoarm.loop.realtime.run_realtime`.
        log_path : str or Path, optional
            Crash-safe tick log (a new file).
        params : Params, optional
            The controller's model, for kinematics and metadata (default
            ``controller.params``, else the link's preset).
        limits : SafetyLimits, optional
            The run's supervisor limits (default: the preset's with the pre-flight's stale-reply
            limit).
        meta : dict, optional
            Extra metadata.

        Returns
        -------
        Run
            With ``meta["device"]``, ``meta["device_url"]``, ``meta["preflight"]`` and, after a
            move, ``meta["move"]``; cut at a fault (``meta["exit_code"] = 3``; call
            :func:`~viscoarm.loop.realtime.raise_if_faulted`).

        Raises
        ------
        ParameterError
            A link that cannot hold the period (first run; nothing written).
        SafetyFault
            A fault before the first tick (the move to the start posture included).
        """
        if self.positioned is None:
            self._prepare(np.asarray(traj.q[0], float), float(traj.t[1] - traj.t[0]))
        params = params if params is not None else getattr(controller, "params", self.params)
        clock = SimulatedClock() if self.dev.lockstep else time.perf_counter
        sleep = clock.sleep if self.dev.lockstep else time.sleep
        n_moves = len(self.positioned.moves)
        sup = SafetySupervisor(self.positioned, limits or self.limits, clock=clock)
        m = {"device_url": self.url, "device_lockstep": self.dev.lockstep,
             "device_hold": self.dev.hold, "device_watchdog_s": self.dev.watchdog,
             "preflight": self.link.to_dict()}
        m.update(meta or {})
        self.runs += 1
        run = run_realtime(sup, controller, traj, log=log_path, miss_policy=miss_policy,
                           seed=seed, params=params, meta=m, fsync=fsync,
                           rt_priority=self.rt_priority, clock=clock, sleep=sleep,
                           spin=0.0 if self.dev.lockstep else 1e-3, label=label,
                           describe=describe)
        if len(self.positioned.moves) > n_moves:
            run.meta["move"] = self.positioned.moves[-1].to_dict()
        return run

    def close(self) -> None:
        """Outputs to zero, release the device, close the socket (idempotent)."""
        self.dev.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_on_device(url: str, controller, traj, *, log_path, params=None,
                  limits: SafetyLimits | None = None, period: float | None = None,
                  miss_policy: str = "hold-then-fault", seed: int | None = 0,
                  timeout: float = 0.004, retries: int = 1, fsync="end",
                  rt_priority: int | None = None, meta: dict | None = None, key=None,
                  report=None):
    """One supervised run on the device at ``url`` (``viscoarm run --device URL``): connect
    (:class:`DeviceLink`), run, always zero the outputs, release the device and close.

    Parameters and result as :meth:`DeviceLink.run` (``period`` must be the trajectory's
    sampling time; ``timeout``, ``retries``, ``key``, ``report``, ``rt_priority`` as
    :class:`DeviceLink`). Call :func:`~viscoarm.loop.realtime.raise_if_faulted` to turn a
    safety fault into exit code 3 after saving the run.
    """
    from .realtime import _tick_period
    params = params if params is not None else getattr(controller, "params", None)
    if params is None:
        raise ParameterError("run_on_device params: expected the preset (Params), got none")
    _tick_period(traj, period)
    with DeviceLink(url, params, key=key, timeout=timeout, retries=retries,
                    rt_priority=rt_priority, report=report) as link:
        return link.run(controller, traj, seed=seed, log_path=log_path, params=params,
                        limits=limits, miss_policy=miss_policy, meta=meta, fsync=fsync)


class DeviceRunner:
    """Where the closed-loop runs of a study execute: the device at ``url`` (the studies'
    ``runner``; module docstring).

    Parameters
    ----------
    url : str
    params : Params
        The preset (the counts per revolution checked at connection, limits, moves).
    key : bytes, optional
        Shared key of an authenticating device.
    report : callable, optional
        Given one-line notes (the pre-flight).

    Attributes
    ----------
    journal : RunJournal or None
        Set by the caller (the report, per stage): every run goes through it.
    measured, replayed : int
        Runs measured on the device / taken from the journal.
    """

    serial = True       # one device: runs one after another, in this process

    def __init__(self, url: str, params, *, key=None, report=None):
        self.url, self.params, self.key, self.report = url, params, key, report
        self.journal = None
        self.measured = 0
        self.replayed = 0
        self._link: DeviceLink | None = None

    def link(self) -> DeviceLink:
        """The open link (connected on first use)."""
        if self._link is None:
            self._link = DeviceLink(self.url, self.params, key=self.key, report=self.report)
        return self._link

    def describe(self) -> dict:
        """The device's description (connects if needed) and the run counts."""
        d = self.link().describe()
        d.update(measured=self.measured, replayed=self.replayed)
        return d

    def run(self, controller, traj, *, seed=0, label=None, meta=None, describe=False):
        """One run on the device (kept in the journal if one is set); a safety fault ends the
        study (:class:`~viscoarm.errors.SafetyFault`, exit code 3; the runs completed before
        it stay in the journal)."""
        from .journal import fingerprint

        def measure():
            run = self.link().run(controller, traj, seed=seed, label=label, meta=meta,
                                  describe=describe)
            raise_if_faulted(run)
            self.measured += 1
            return run

        if self.journal is None:
            return measure()
        before = self.journal.replayed
        run = self.journal.run(fingerprint(controller, traj, seed=seed, label=label), measure)
        self.replayed += self.journal.replayed - before
        return run

    def close(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None

    def __getstate__(self):
        raise TypeError("DeviceRunner: expected to run in the process that owns the device "
                        "(device runs are serial), got a request to send it to a worker")
