"""Paced real-time loop: the same controllers, stepped by the wall clock.

Tick k is scheduled at ``s_k = t_0 + k T`` on the host's monotonic clock (``T`` = period, the
controller's sampling time; ``t_0`` is taken right after the device reset). Each tick::

    pace until s_k (sleep, then spin the last ``spin`` seconds)     -> lateness = start - s_k
    reading = device.read()                                          (supervised)
    volts, parts = controller.step(k, angles)
    if now > s_k + T:  deadline missed -> miss policy (below)
    else:              device.write(volts)                           (supervised)
    append the tick to the crash-safe log
    device.wait_until((k + 1) T)   # lockstep/in-process simulation integrates; hardware: no-op
                                   # or a sleep to the same instant (UdpEquipment)

Deadline: the command of tick k must be on its way before the next sample instant s_k + T.
Miss policy (``miss_policy``):

* ``"hold-then-fault"`` (default): a missed tick writes nothing, so the device holds the previous
  command one period longer (what its zero-order hold does anyway); the controller has still been
  stepped, so its filters stay in step with k. A second consecutive miss latches a ``deadline``
  safety fault (zero voltage, exit code 3).
* ``"fault"``: the first miss faults.
* ``"hold"``: never fault on misses (benchmarking only).

Before a run on a device (:func:`run_on_device`) a **pre-flight** (:mod:`.preflight`) measures
the link: it resets the device (outputs zero), then times 256 READ round trips paced as the loop
paces them, and refuses to start (one line: what was measured, what the period needs) when the
99th percentile of a tick's two exchanges exceeds half the period. The stale-reply limit of the
supervisor is then set from the measurement: three times the worst round trip seen, kept within
0.3 to 0.6 of the period (3 to 6 ms at 100 Hz), instead of a fixed number that the scheduling jitter of an
ordinary operating system exceeds at random ticks; the client's reply timeout follows it (a
reply within the limit is not retransmitted). A lockstep device (simulated time) is driven
in its own time: the loop's clock is a :class:`SimulatedClock` (pacing, lateness and deadlines
do not depend on the machine's speed), replies are waited for as long as the slow requests'
timeout (nothing runs on the device meanwhile) and no round-trip limit applies.

The loop always runs through a :class:`~viscoarm.equipment.supervisor.SafetySupervisor` (the
device given is wrapped unless it already is one): the controller never sees the device.
Garbage collection is paused during the loop (a full collection can take milliseconds). With
``rt_priority`` the loop thread runs under ``SCHED_FIFO`` at that priority (Linux; needs root or
CAP_SYS_NICE) and goes back to its previous policy afterwards.
"""
from __future__ import annotations

import gc
import math
import time

import numpy as np

from ..equipment.protocol import counts_to_angle
from ..equipment.supervisor import SafetyLimits, SafetySupervisor
from ..equipment.udp import pace_until
from ..errors import ParameterError, SafetyFault
from .preflight import SimulatedClock, preflight  # noqa: F401 (the loop's names, re-exported)
from .recorder import Recorder, run_meta
from .run import Run
from .ticklog import TickLog

MISS_POLICIES = ("hold-then-fault", "fault", "hold")
def set_rt_priority(priority: int | None):
    """Run the calling thread under SCHED_FIFO at ``priority`` (1-99); returns a function that
    restores the previous policy. ``None`` does nothing.

    Raises
    ------
    ParameterError
        Priority out of range, or the OS refuses (no permission, not Linux).
    """
    if priority is None:
        return lambda: None
    import os
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= 99:
        raise ParameterError(f"real-time priority: expected an integer in 1..99, got {priority!r}")
    try:
        old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        raise ParameterError(f"real-time priority: expected permission to use SCHED_FIFO (root or "
                             f"CAP_SYS_NICE on Linux), got {exc.__class__.__name__}: {exc}")

    def restore():
        try:
            os.sched_setscheduler(0, old_policy, old_param)
        except OSError:
            pass
    return restore


def timing_stats(lateness, busy, miss, period: float) -> dict:
    """Summary of per-tick timing [s]: p50/p99/max of lateness and busy time, deadline misses.

    Parameters
    ----------
    lateness, busy : array_like, shape (n,)
        Start lateness and busy time (read + step + write) of each tick [s].
    miss : array_like of bool, shape (n,)
        Deadline missed.
    period : float
        Loop period [s].
    """
    lat, busy, miss = (np.asarray(a, float) for a in (lateness, busy, miss))
    out = {"period_s": period, "n_ticks": int(lat.size), "misses": int(np.sum(miss))}
    run = best = 0
    for m in miss:
        run = run + 1 if m else 0
        best = max(best, run)
    out["max_consecutive_misses"] = best
    for name, a in (("lateness", lat), ("busy", busy)):
        if a.size:
            out[f"{name}_p50_s"] = float(np.percentile(a, 50))
            out[f"{name}_p99_s"] = float(np.percentile(a, 99))
            out[f"{name}_max_s"] = float(np.max(a))
            out[f"{name}_mean_s"] = float(np.mean(a))
        else:
            out[f"{name}_p50_s"] = out[f"{name}_p99_s"] = out[f"{name}_max_s"] = \
                out[f"{name}_mean_s"] = math.nan
    return out


def _tick_period(traj, period) -> float:
    dt = float(traj.t[1] - traj.t[0])
    if period is None:
        return dt
    if isinstance(period, bool) or not isinstance(period, (int, float)) \
            or not math.isfinite(period) or period <= 0:
        raise ParameterError(f"real-time period: expected a positive number [s], got {period!r}")
    if abs(period - dt) > 1e-9 * max(1.0, dt):
        raise ParameterError(f"real-time period: expected the trajectory's sampling time {dt} s "
                             f"(controllers are designed for it), got {period}")
    return float(period)


def run_realtime(equipment, controller, traj, *, period: float | None = None, log=None,
                 miss_policy: str = "hold-then-fault", seed: int | None = 0,
                 limits: SafetyLimits | None = None, params=None, spin: float = 1e-3,
                 meta: dict | None = None, fsync="end", rt_priority: int | None = None,
                 clock=time.perf_counter, sleep=time.sleep, label: str | None = None,
                 describe: bool = True) -> Run:
    """Run ``controller`` on ``equipment`` along ``traj``, paced by the wall clock.

    Parameters
    ----------
    equipment : Equipment
        The device; wrapped in a :class:`SafetySupervisor` with ``limits`` unless it is one.
    controller : object
        ``reset(q0)`` and ``step(k, q_meas) -> (volts (2,) [V], parts dict)``.
    traj : Trajectory
        Reference on the controller grid; ``traj.q[0]`` is the start posture [rad].
    period : float, optional
        Loop period [s]; must equal the trajectory's sampling time (default: that).
    log : str, Path or TickLog, optional
        Crash-safe tick log (:mod:`.ticklog`); a path is opened (and closed) here.
    miss_policy : {"hold-then-fault", "fault", "hold"}
        See module docstring.
    seed : int or None
        Passed to ``equipment.reset``.
    limits : SafetyLimits, optional
        Supervisor limits when ``equipment`` is not supervised yet (default: from ``params``,
        else ``SafetyLimits()``).
    params : Params, optional
        For kinematics, limits and metadata (default ``controller.params`` if present).
    spin : float
        Busy-wait stretch before each tick [s].
    meta : dict, optional
        Extra metadata for the log header and the run.
    fsync : {"end", "every"} or int
        Tick log fsync policy.
    rt_priority : int, optional
        SCHED_FIFO priority of the loop thread (:func:`set_rt_priority`); default: unchanged.
    clock, sleep : callable
        Monotonic host clock [s] and sleep function (tests replace both by a virtual clock).
    label : str, optional
        The run's label (default ``controller.label``).
    describe : bool
        Record ``controller.describe()`` in the metadata.

    Returns
    -------
    Run
        The :class:`~viscoarm.loop.run.Run`, cut at the last tick executed if a
        fault ended the run. ``meta["realtime"]`` holds :func:`timing_stats`, ``meta["timing"]``
        the per-tick ``lateness``, ``busy`` and ``miss`` lists, ``faults`` the fault record and
        ``meta["exit_code"]`` is 3 after a safety fault, else 0.

    Raises
    ------
    ParameterError
        Bad period or policy.
    SafetyFault
        If a fault latched before the first tick completed (e.g. at reset): no run to return.
    Exception
        A controller exception is re-raised after the outputs were zeroed and the fault logged.
    """
    if miss_policy not in MISS_POLICIES:
        raise ParameterError(f"miss policy: expected one of {', '.join(MISS_POLICIES)}, "
                             f"got {miss_policy!r}")
    dt = _tick_period(traj, period)
    params = params if params is not None else getattr(controller, "params", None)
    if isinstance(equipment, SafetySupervisor):
        sup = equipment
    else:
        lim = limits or (SafetyLimits.from_params(params) if params is not None else SafetyLimits())
        sup = SafetySupervisor(equipment, lim, clock=clock)
    n = len(traj.t)
    cpr = sup.counts_per_rev
    header = run_meta(traj, params=params, controller=controller, seed=seed, dt=dt,
                      counts_per_rev=cpr, label=label or getattr(controller, "label", "realtime"),
                      device=_describe(sup.inner), describe=describe)
    header.update(kind="realtime", period_s=dt, miss_policy=miss_policy,
                  limits={k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in sup.limits.__dict__.items()})
    if meta:
        header.update(meta)
    own_log = log is not None and not isinstance(log, TickLog)
    tlog = TickLog(log, header, fsync=fsync) if own_log else log

    rec = Recorder(traj)
    lateness, busy, miss = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
    t_applied = np.full(n, np.nan)     # device time at which each command was applied [s]
    t_read_dev = np.full(n, np.nan)    # device time of each reading [s]
    done = 0
    fault_exc: SafetyFault | None = None
    error: BaseException | None = None
    held = np.zeros(2)
    consecutive = 0
    t0 = t_stop = clock()
    restore_priority = set_rt_priority(rt_priority)
    gc_was = gc.isenabled()
    gc.disable()
    try:
        q0 = np.asarray(traj.q[0], float)
        controller.reset(q0)             # first: a free-running device's clock starts at reset
        reading = sup.reset(q0=q0, seed=seed)
        t0 = clock()
        for k in range(n):
            sched = t0 + k * dt
            start = pace_until(sched, spin=spin, clock=clock, sleep=sleep)
            lateness[k] = start - sched
            if k > 0:
                reading = sup.read()
            t_read = clock()
            qk = counts_to_angle(reading.counts, cpr)
            rec.reading(k, qk, reading)
            t_read_dev[k] = reading.t
            info = reading.info if isinstance(reading.info, dict) else {}
            u, p = controller.step(k, qk)
            u = np.asarray(u, float)
            t_step = clock()
            late_fault = None
            if t_step > sched + dt:
                miss[k] = True
                consecutive += 1
                if miss_policy == "fault" or (miss_policy == "hold-then-fault" and consecutive > 1):
                    late_fault = sup.trip("deadline", f"deadline missed on {consecutive} "
                                                      f"consecutive tick(s): tick {k} computed "
                                                      f"{(t_step - sched) * 1e3:.2f} ms after its "
                                                      f"start (period {dt * 1e3:.1f} ms)")
                    held = np.zeros(2)     # the supervisor has just commanded zero
                # otherwise nothing written: the device holds the last command
            else:
                consecutive = 0
                sup.write(u)
                held = sup.last_command.copy()
                t_applied[k] = getattr(sup.inner, "t", math.nan)
            rec.step(k, held, p)
            t_end = clock()
            busy[k] = t_end - start
            done = k + 1
            if tlog is not None:
                tlog.tick({"k": k, "t": k * dt, "start": start - t0, "lateness": lateness[k],
                           "read_s": t_read - start, "step_s": t_step - t_read,
                           "write_s": t_end - t_step, "busy": busy[k], "miss": bool(miss[k]),
                           "device_t": float(reading.t), "device_t_write": t_applied[k],
                           "counts": [int(c) for c in reading.counts],
                           "q": qk, "ref": traj.q[k], "u": u, "volts": held,
                           "status": int(reading.status), "rtt": info.get("rtt"),
                           "parts": {kk: vv for kk, vv in p.items()}})
            if late_fault is not None:
                raise late_fault
            sup.wait_until((k + 1) * dt)
        try:
            rec.last_reading(sup.read())
        except SafetyFault as exc:
            fault_exc = exc
    except SafetyFault as exc:
        fault_exc = exc
    except BaseException as exc:    # controller bug, Ctrl-C: zero the outputs first, log, re-raise
        error = exc
        sup.trip("controller" if isinstance(exc, Exception) else "interrupted",
                 f"{exc.__class__.__name__}: {exc}")
    finally:
        t_stop = clock()
        restore_priority()
        if gc_was:
            gc.enable()
        sup.command_zero()               # the run is over: nothing stays driven
    stats = timing_stats(lateness[:done], busy[:done], miss[:done], dt)
    record = sup.fault.to_dict() if sup.fault is not None else None
    if tlog is not None:
        if record is not None:
            tlog.event("fault", record)
        if own_log:
            tlog.close("fault" if record is not None else "ok", timing=stats)
    if error is not None:
        raise error
    if fault_exc is not None and done == 0:
        raise fault_exc                  # not a single tick ran: there is no run to return
    m = {k: v for k, v in header.items() if k != "limits"}
    m.update(dt=dt, wall_time_s=t_stop - t0, realtime=stats,
             timing={"lateness": lateness[:done].tolist(), "busy": busy[:done].tolist(),
                     "miss": miss[:done].tolist(), "device_t_read": t_read_dev[:done].tolist(),
                     "device_t_write": t_applied[:done].tolist()},
             exit_code=fault_exc.exit_code if fault_exc is not None else 0,
             device=_describe(sup.inner))
    if tlog is not None:
        m["log"] = str(tlog.path)
    rec.done = done
    return rec.finish(params=params, meta=m, faults=[record] if record else [], cut=True)


def replay_timing(run: Run, equipment, controller, traj, *, seed: int | None = 0):
    """Re-run ``controller`` on a simulated ``equipment`` in simulated time at the instants a
    real-time run measured: each reading at its device time, each command applied at the device
    time it was applied (missed ticks write nothing).

    With the same seed, a real-time run on the simulated device (``viscoarm device-sim``) must
    be reproduced to within integration round-off; what remains between a real-time run and the
    plain simulated-time run is then explained by the measured timing alone.

    Parameters
    ----------
    run : Run
        A :func:`run_realtime` result (uses ``meta["timing"]``).
    equipment : Equipment
        A fresh simulated device (e.g. ``SimulatedArm(params, seed=...)``).
    controller, traj, seed
        As for the real-time run.

    Returns
    -------
    q : ndarray, shape (m, 2)
        Measured angles [rad] of the replay, m = ticks of ``run``.
    volts : ndarray, shape (m, 2)
        Commands [V] (NaN where the real-time run wrote nothing).
    """
    tm = run.meta["timing"]
    t_read, t_write, miss = (np.asarray(tm[k], float)
                             for k in ("device_t_read", "device_t_write", "miss"))
    m = len(t_read)
    cpr = equipment.counts_per_rev
    q0 = np.asarray(traj.q[0], float)
    controller.reset(q0)
    reading = equipment.reset(q0=q0, seed=seed)
    q, volts = np.zeros((m, 2)), np.full((m, 2), np.nan)
    for k in range(m):
        if k > 0:
            equipment.wait_until(t_read[k])
            reading = equipment.read()
        q[k] = counts_to_angle(reading.counts, cpr)
        u, _ = controller.step(k, q[k])
        if not miss[k]:
            equipment.wait_until(t_write[k])
            equipment.write(u)
            volts[k] = u
    return q, volts


def _describe(dev) -> str:
    url = getattr(dev, "url", None)
    return f"{type(dev).__name__}({url})" if url else type(dev).__name__


def raise_if_faulted(run: Run) -> Run:
    """Raise :class:`SafetyFault` (exit code 3) if the run ended on a safety fault; else
    return the run."""
    if run.faults:
        f = run.faults[0]
        raise SafetyFault(f"safety fault ({f['kind']}) at tick {f['tick']}, t = {f['t']:.3f} s: "
                          f"{f['reason']}")
    return run


def run_on_device(url: str, controller, traj, *, log_path, params=None,
                  limits: SafetyLimits | None = None, period: float | None = None,
                  miss_policy: str = "hold-then-fault", seed: int | None = 0,
                  timeout: float = 0.004, retries: int = 1, fsync="end",
                  rt_priority: int | None = None, meta: dict | None = None, key=None,
                  report=None) -> Run:
    """Drive the device at ``url`` with ``controller`` (``viscoarm run --device URL``):
    :func:`viscoarm.loop.device.run_on_device` (connect with the counts per revolution checked
    against ``params``, pre-flight, the move to the start posture on a device that holds the
    arm, the supervised loop in real time or in a lockstep device's simulated time, then zero,
    release and close). Call :func:`raise_if_faulted` to turn a safety fault into exit code 3
    after saving the run.

    Raises
    ------
    ParameterError
        Bad URL, no device answering there, other counts per revolution, or a link that cannot
        hold the period (exit code 2; nothing was written to the device).
    SafetyFault
        A fault before the first tick completed (exit code 3).
    """
    from .device import run_on_device as on_device
    return on_device(url, controller, traj, log_path=log_path, params=params, limits=limits,
                     period=period, miss_policy=miss_policy, seed=seed, timeout=timeout,
                     retries=retries, fsync=fsync, rt_priority=rt_priority, meta=meta, key=key,
                     report=report)
