"""Real-time loop over loopback UDP: period, jitter, misses, and tracking vs simulated time.

Starts ``viscoarm device-sim`` (wall clock, like hardware) in a separate process, drives it with
the paper's controller (viscoelastic feedback + mechanical feedforward, ``make_controller``) for
``--duration`` seconds of out-and-back reaches, and prints:

* timing: start lateness and busy time (read + step + write) p50 / p99 / max, deadline misses,
  reply round trips (from the crash-safe log);
* tracking: RMSE per link of the real-time run and of ``--seeds`` simulated-time runs of the same
  controller and trajectory (mean +- std), and of a simulated-time replay at the measured
  instants (which must reproduce the real-time run: see ``replay_timing``).

Usage::

    python benchmarks/bench_realtime.py                 # 60 s, default safety limits
    python benchmarks/bench_realtime.py --duration 10 --json out.json
    python benchmarks/bench_realtime.py --rt-priority 50    # SCHED_FIFO (Linux, root)
    python benchmarks/bench_realtime.py --relaxed          # whole distribution, loaded host

Aim: p99 lateness < 1 ms and no misses on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from viscoarm.control.system import make_controller
from viscoarm.dynamics.rigid import forward_kinematics
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.supervisor import SafetyLimits
from viscoarm.loop.reference import run_closed_loop
from viscoarm.loop.realtime import replay_timing, run_on_device
from viscoarm.loop.ticklog import read_ticklog
from viscoarm.trajectories import Q_START, Trajectory, reach
from viscoarm.params import load_params


def out_and_back(params, duration: float) -> Trajectory:
    """Cycles of 6 s: 1 s hold, 1.5 s reach (+6 cm, +6 cm), 1 s hold, 1.5 s back, 1 s hold."""
    fwd = reach(params, Q_START, (0.06, 0.06), 1.5, t_hold_before=1.0, t_hold_after=1.0)
    back = reach(params, fwd.q[-1], (-0.06, -0.06), 1.5, t_hold_after=1.0)
    q = np.concatenate([fwd.q, back.q[1:]])
    qd = np.concatenate([fwd.qd, back.qd[1:]])
    qdd = np.concatenate([fwd.qdd, back.qdd[1:]])
    if not np.allclose(q[-1], q[0], atol=1e-9):
        raise RuntimeError("out-and-back cycle does not close")
    n_cycle = len(q) - 1                                     # drop the repeated end sample
    n = int(round(duration / params.sample_time)) + 1
    idx = np.arange(n) % n_cycle
    q, qd, qdd = q[:-1][idx], qd[:-1][idx], qdd[:-1][idx]
    t = np.arange(n) * params.sample_time
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, hand=forward_kinematics(q, params),
                      name=f"out-and-back-{duration:g}s")


def pct(a, p):
    return float(np.percentile(np.asarray(a, float), p))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s]")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--feedforward", default="mechanical", choices=["none", "mechanical"])
    ap.add_argument("--seeds", type=int, default=3, help="simulated-time runs for the spread")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers here")
    ap.add_argument("--relaxed", action="store_true",
                    help="timing limits off (reply timeout 50 ms, round trip 50 ms, gap 0.5 s, "
                         "misses only hold) to record the whole distribution on a loaded host")
    ap.add_argument("--rt-priority", type=int, default=None,
                    help="SCHED_FIFO priority for the loop and the device process (Linux, root)")
    args = ap.parse_args(argv)

    params = load_params(args.preset)
    traj = out_and_back(params, args.duration)
    mk = lambda: make_controller(params, traj, feedforward=args.feedforward)  # noqa: E731

    t0 = time.perf_counter()
    sims = [run_closed_loop(SimulatedArm(params, seed=s), mk(), traj, seed=s)
            for s in range(args.seeds)]
    sim_rmse = np.array([r.rmse() for r in sims])
    t_sim = time.perf_counter() - t0

    proc = subprocess.Popen([sys.executable, "-c", "from viscoarm.cli.main import main; main()",
                             "device-sim", "--port", "0", "--preset", args.preset, "--seed", "1"]
                            + (["--rt-priority", str(args.rt_priority)]
                               if args.rt_priority else []),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"udp://\S+", line)
        if not m:
            raise RuntimeError(f"device-sim did not start: {line!r} {proc.stderr.read()}")
        url = m.group(0)
        with tempfile.TemporaryDirectory() as tmp:
            log_path = Path(tmp) / "bench.jsonl"
            kw = {}
            if args.relaxed:
                kw = dict(limits=SafetyLimits.from_params(params, max_latency=0.05, max_gap=0.5),
                          timeout=0.05, miss_policy="hold")
            run = run_on_device(url, mk(), traj, log_path=log_path, params=params, seed=1,
                                rt_priority=args.rt_priority, **kw)
            log = read_ticklog(log_path)
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()

    st = run.meta["realtime"]
    rtt = np.array([t["rtt"] for t in log.ticks if t.get("rtt") is not None])
    q_rep, _ = replay_timing(run, SimulatedArm(params, seed=1), mk(), traj, seed=1)
    lsb = 2 * np.pi / np.asarray(params.equipment.encoder_counts, float)
    same = float(np.mean(np.all(q_rep == run.q, axis=1)))
    m_ = len(run.t)
    sim_part = np.array([np.sqrt(np.mean((r.ref[:m_] - r.q[:m_]) ** 2, axis=0)) for r in sims])
    rep_rmse = np.sqrt(np.mean((run.ref - q_rep) ** 2, axis=0))
    out = {
        "duration_s": args.duration, "rt_priority": args.rt_priority, "relaxed": args.relaxed,
        "n_ticks": st["n_ticks"],
        "fault": run.faults[0] if run.faults else None,
        "lateness_ms": {k: st[f"lateness_{k}_s"] * 1e3 for k in ("p50", "p99", "max")},
        "busy_ms": {k: st[f"busy_{k}_s"] * 1e3 for k in ("p50", "p99", "max")},
        "rtt_ms": {"p50": pct(rtt, 50) * 1e3, "p99": pct(rtt, 99) * 1e3,
                   "max": float(rtt.max()) * 1e3},
        "misses": st["misses"], "max_consecutive_misses": st["max_consecutive_misses"],
        "rmse_realtime_rad": run.rmse().tolist(),
        "rmse_sim_mean_rad": sim_part.mean(axis=0).tolist(),
        "rmse_sim_std_rad": sim_part.std(axis=0, ddof=1).tolist() if args.seeds > 1 else None,
        "rmse_replay_rad": rep_rmse.tolist(),
        "replay_identical_fraction": same,
        "replay_max_diff_counts": (np.max(np.abs(q_rep - run.q), axis=0) / lsb).tolist(),
        "sim_time_s": t_sim,
    }
    print(f"real-time run over {url}: {args.duration:g} s, {st['n_ticks']} ticks of "
          f"{st['period_s'] * 1e3:g} ms, controller {run.meta.get('label')}, "
          f"{'SCHED_FIFO ' + str(args.rt_priority) if args.rt_priority else 'default scheduling'}"
          f"{', relaxed timing limits' if args.relaxed else ', default safety limits'}")
    if run.faults:
        f = run.faults[0]
        print(f"  ENDED ON A SAFETY FAULT: {f['kind']} at tick {f['tick']}: {f['reason']}")
    for name in ("lateness_ms", "busy_ms", "rtt_ms"):
        d = out[name]
        print(f"  {name[:-3]:9s} p50 {d['p50']:8.4f} ms   p99 {d['p99']:8.4f} ms   "
              f"max {d['max']:8.4f} ms")
    print(f"  deadline misses {st['misses']} (max consecutive {st['max_consecutive_misses']})")
    s_m, s_s = out["rmse_sim_mean_rad"], out["rmse_sim_std_rad"] or [float("nan")] * 2
    r_rt = out["rmse_realtime_rad"]
    print(f"  RMSE real time  {r_rt[0]:.6f} {r_rt[1]:.6f} rad")
    print(f"  RMSE sim time   {s_m[0]:.6f} {s_m[1]:.6f} rad (+- {s_s[0]:.1e} {s_s[1]:.1e}, "
          f"{args.seeds} seeds, same ticks)")
    print(f"  RMSE replay     {rep_rmse[0]:.6f} {rep_rmse[1]:.6f} rad (sim time at the measured "
          f"instants; identical samples {same * 100:.2f} %)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
