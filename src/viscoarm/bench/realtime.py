"""Benchmark 6: the real-time path on the wall clock, against ``viscoarm device-sim`` in a
separate process (as hardware would be driven).

What the tests do not (and must not) measure, because it depends on the machine: the
pre-flight's round trips and its decision (:func:`viscoarm.loop.preflight.preflight`), then a
paced run of the viscoelastic controller whose timing is recorded whatever it is (miss policy
"hold", no round-trip limit, readings up to 1 s apart, 100 ms reply timeout: it completes on a
loaded machine too): the start lateness and
busy time of each tick, deadline misses, and the READ/WRITE round trips. Nothing is asserted;
the report prints the numbers beside the machine's load.
"""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np

from .device import stop_process


class _Timed:
    """An Equipment wrapper that keeps the client's round trip of every READ and WRITE."""

    def __init__(self, dev):
        self.inner, self.counts_per_rev, self.rtts = dev, dev.counts_per_rev, []

    def reset(self, **kw):
        return self.inner.reset(**kw)

    def read(self):
        r = self.inner.read()
        self.rtts.append(self.inner.rtt)
        return r

    def write(self, v):
        self.inner.write(v)
        self.rtts.append(self.inner.rtt)

    def wait_until(self, t):
        self.inner.wait_until(t)

    def pop_link_events(self):
        return self.inner.pop_link_events()

    @property
    def t(self):
        return self.inner.t

    def close(self):
        pass


def _stats(a) -> dict:
    a = np.asarray(a, float)
    return {"p50_s": float(np.percentile(a, 50)), "p99_s": float(np.percentile(a, 99)),
            "max_s": float(np.max(a))}


def bench_realtime(duration: float = 2.0, *, rt_priority: int | None = None,
                   preset: str = "paper") -> dict:
    """Pre-flight and a paced run of ``duration`` seconds against a served simulated arm.

    Parameters
    ----------
    duration : float
        Length of the reach [s] (plus 0.2 s holds).
    rt_priority : int, optional
        SCHED_FIFO priority of both ends (root or CAP_SYS_NICE), None: the ordinary scheduler.
    preset : str
        Parameter preset of the device and the controller.

    Returns
    -------
    dict
        ``preflight`` (:meth:`LinkReport.to_dict`), ``run`` (:func:`timing_stats` of the loop,
        round-trip statistics ``rtt``, ``faults``), ``rt_priority``; or ``skipped`` with why.
    """
    from ..control.system import make_controller
    from ..equipment.supervisor import SafetyLimits, SafetySupervisor
    from ..equipment.udp import UdpEquipment
    from ..loop.preflight import preflight
    from ..loop.realtime import run_realtime, set_rt_priority
    from ..params import load_params
    from ..trajectories import Q_START, reach

    params = load_params(preset)
    traj = reach(params, Q_START, (0.04, 0.04), duration, t_hold_before=0.2, t_hold_after=0.2)
    rt = ["--rt-priority", str(rt_priority)] if rt_priority else []
    proc = subprocess.Popen([sys.executable, "-c", "from viscoarm.cli.main import main; main()",
                             "device-sim", "--port", "0", "--preset", preset, *rt],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        m = re.search(r"udp://[^ ]+:\d+", proc.stdout.readline())
        if m is None:
            return {"skipped": f"device-sim did not start ({proc.poll()})"}
        restore = set_rt_priority(rt_priority)
        dev = UdpEquipment(m.group(0), timeout=0.1, counts_per_rev=params.equipment.encoder_counts)
        try:
            link = preflight(dev, params.sample_time, q0=traj.q[0], seed=0)
            timed = _Timed(dev)
            relaxed = SafetyLimits.from_params(params, max_latency=None, max_gap=1.0)
            sup = SafetySupervisor(timed, relaxed)
            run = run_realtime(sup, make_controller(params, traj), traj, params=params,
                               miss_policy="hold", seed=0)
        finally:
            restore()
            dev.close()
    finally:
        stop_process(proc)
    return {"preflight": link.to_dict(), "rt_priority": rt_priority, "duration_s": duration,
            "run": {**run.meta["realtime"], "rtt": _stats(timed.rtts), "faults": run.faults,
                    "rmse_rad": run.rmse().tolist()}}


def format_bench(r: dict) -> str:
    """Lines of the report for :func:`bench_realtime`'s result."""
    if "skipped" in r:
        return f"real-time loop: skipped ({r['skipped']})"
    p, run = r["preflight"], r["run"]
    prio = f"SCHED_FIFO {r['rt_priority']}" if r["rt_priority"] else "ordinary scheduler"
    verdict = ("holds the period" if p["ok"] else
               f"would be refused (p99 > {1e3 * p['needed_p99_s']:.2f} ms)")
    rtt = run["rtt"]
    return "\n".join([
        f"real-time loop over UDP to device-sim (wall clock, {prio}), {r['duration_s']:.1f} s "
        f"reach, {run['n_ticks']} ticks of {1e3 * run['period_s']:.0f} ms",
        f"pre-flight: {p['n']} round trips p50 {1e3 * p['rtt_p50_s']:.2f} ms, p99 "
        f"{1e3 * p['rtt_p99_s']:.2f} ms, max {1e3 * p['rtt_max_s']:.2f} ms: {verdict}",
        f"run: lateness p50 {1e3 * run['lateness_p50_s']:.3f} / p99 "
        f"{1e3 * run['lateness_p99_s']:.3f} / max {1e3 * run['lateness_max_s']:.3f} ms, busy p99 "
        f"{1e3 * run['busy_p99_s']:.3f} ms, {run['misses']} deadline misses (at most "
        f"{run['max_consecutive_misses']} in a row), round trips p50 {1e3 * rtt['p50_s']:.2f} / "
        f"p99 {1e3 * rtt['p99_s']:.2f} / max {1e3 * rtt['max_s']:.2f} ms, faults "
        f"{[f['kind'] for f in run['faults']] or 'none'}"])
