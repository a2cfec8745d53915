"""Benchmark 8: closed-loop runs per second through a lockstep device over UDP, against the
same runs in process.

The same runs (the proposed controller with the mechanical feedforward on the default 6 s
reach, rigid paper arm, fixed seeds) executed four ways, interleaved repetitions, medians:

* ``in process, fused``: :func:`viscoarm.simulate` (the fused compiled loop);

each run builds its controller (``make_controller``, the same work on every way) and records
no controller description;
* ``in process, runner``: :func:`viscoarm.loop.reference.run_closed_loop` driving a
  ``SimulatedArm`` through the I/O protocol (the same ticks as the device path, no transport);
* ``device, teleport``: :class:`viscoarm.loop.device.DeviceLink` to ``viscoarm device-sim
  --clock lockstep --reset teleport`` in its own process: UDP, the supervisor and the loop in the
  device's simulated time; bit-identical to the runner's runs (checked);
* ``device, hold``: the same to ``--reset hold``: before each run the supervised move to the
  start posture.

Absolute times go with the reference workload (:func:`viscoarm.bench.workload.reference_workload`)
measured in the same call. Nothing is asserted: a loaded machine gives other numbers.
"""
from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .timing import interleaved
from .workload import reference_workload


def _serve(preset_file: str, reset: str):
    proc = subprocess.Popen([sys.executable, "-c", "from viscoarm.cli.main import main; main()",
                             "device-sim", "--port", "0", "--clock", "lockstep", "--reset",
                             reset, "--preset", preset_file],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    m = re.search(r"udp://127\.0\.0\.1:\d+", line)
    if not m:
        proc.kill()
        raise RuntimeError(f"device-sim did not start: {line!r} {proc.communicate()[1][-300:]}")
    return proc, m.group(0)


def stop_process(proc) -> None:
    """Terminate ``proc`` (a helper process of a benchmark), killed if it does not exit in 5 s."""
    proc.terminate()
    try:
        proc.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


def bench_device(repeats: int = 3, *, runs: int = 4) -> dict:
    """Runs per second of each way (module docstring), ``runs`` runs per repetition.

    Returns
    -------
    dict
        ``variants`` (per way: ``median_s`` and ``min_s`` per batch of ``runs``,
        ``runs_per_s``), ``ratios`` (in process over device, teleport over hold),
        ``identical`` (max |q| difference between the runner's and the teleport device's
        runs [rad]), ``moves`` (per-move device time), ``reference_workload_s``, ``runs``.
    """
    from ..control.system import make_controller
    from ..equipment.simulated import SimulatedArm
    from ..loop.device import DeviceLink
    from ..loop.engine import simulate
    from ..loop.reference import run_closed_loop
    from ..params import load_params
    from ..trajectories import default_trajectory

    p = load_params("paper").replace(**{"arm.n_modes": 0})
    traj = default_trajectory(p)
    seeds = list(range(runs))

    def ctrl():
        return make_controller(p, traj, feedforward="mechanical", k=0.3)

    with tempfile.TemporaryDirectory() as tmp:
        preset = Path(tmp) / "rigid.toml"
        preset.write_text('base = "paper"\nname = "paper-rigid"\n[arm]\nn_modes = 0\n')
        served = [_serve(str(preset), reset) for reset in ("teleport", "hold")]
        try:
            links = {reset: DeviceLink(url, p) for (_, url), reset in
                     zip(served, ("teleport", "hold"))}
            last = {}

            def fused():
                last["fused"] = [simulate(p, ctrl(), traj, seed=s, describe=False)
                                 for s in seeds]

            def runner():
                last["runner"] = [run_closed_loop(SimulatedArm(p, seed=s), ctrl(), traj, seed=s,
                                                  describe=False) for s in seeds]

            def device(reset):
                def go():
                    last[reset] = [links[reset].run(ctrl(), traj, seed=s, describe=False)
                                   for s in seeds]
                return go

            fns = {"in process, fused": fused, "in process, runner": runner,
                   "device, teleport": device("teleport"), "device, hold": device("hold")}
            for f in fns.values():        # warm up: compile, connect, pre-flight, first homing
                f()
            t = interleaved(fns, repeats)
            moves = [m.to_dict() for m in links["hold"].positioned.moves]
            same = max(float(np.max(np.abs(a.q - b.q)))
                       for a, b in zip(last["runner"], last["teleport"]))
            faults = sum(len(r.faults) for k in ("teleport", "hold") for r in last[k])
            for link in links.values():
                link.close()
        finally:
            for proc, _ in served:
                stop_process(proc)
    ref = reference_workload()
    variants = {k: {**{kk: v[kk] for kk in ("median_s", "min_s")},
                    "runs_per_s": runs / v["median_s"]} for k, v in t.items()}
    ratio = {"fused / device teleport": variants["in process, fused"]["runs_per_s"]
             / variants["device, teleport"]["runs_per_s"],
             "runner / device teleport": variants["in process, runner"]["runs_per_s"]
             / variants["device, teleport"]["runs_per_s"],
             "device teleport / device hold": variants["device, teleport"]["runs_per_s"]
             / variants["device, hold"]["runs_per_s"]}
    return {"variants": variants, "ratios": ratio, "identical_max_abs_q_rad": same,
            "faults": faults, "runs": runs, "repeats": repeats,
            "run_s_simulated": float(traj.t[-1] + traj.dt),
            "move_device_s_median": float(np.median([m["settled_s"] for m in moves]))
            if moves else None, "reference_workload_s": ref}


def format_bench(r: dict) -> str:
    """Lines of the report for :func:`bench_device`'s result."""
    L = [f"runs through a lockstep device over UDP vs in process ({r['runs']} runs of "
         f"{r['run_s_simulated']:.0f} s per batch, rigid paper arm, {r['repeats']} repetitions; "
         f"reference workload {r['reference_workload_s']:.2f} s in the same run)"]
    for k, v in r["variants"].items():
        L.append(f"   {k:<20s} {v['runs_per_s']:8.2f} runs/s  (median {v['median_s']:.3f} s, "
                 f"min {v['min_s']:.3f} s per batch)")
    L.append("   ratios: " + ", ".join(f"{k} {v:.1f}x" for k, v in r["ratios"].items()))
    L.append(f"   teleport device vs in-process runner: max |dq| "
             f"{r['identical_max_abs_q_rad']:.1e} rad; faults {r['faults']}; a move to the "
             f"start takes {r['move_device_s_median'] or 0:.2f} s of device time (median)")
    return "\n".join(L)
