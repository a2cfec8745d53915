"""Benchmark 5: the wall time of ``viscoarm reproduce``, cold (a fresh output folder) and warm
(the same folder again, every stage from the cache), each in a fresh Python process so that
imports and the loading of the compiled kernels count as a user would see them, and each in
reference workloads (:mod:`viscoarm.bench.workload`) measured in the same run.

Aims of the full study: at most 7.5 reference workloads cold and 0.15 warm. With
``compare_jobs`` the cold study also runs with ``--jobs 1`` (another fresh folder, a workload
after the default one): its wall time over the default's is the study's parallel speed-up (aim:
at least 1.6; also given with each run divided by its own workloads), and each stage's the
same ratio of its own times.
Used by ``viscoarm bench`` and ``benchmarks/bench_reproduce.py``.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .workload import reference_workload

AIM_COLD_WORKLOADS = 7.5
AIM_WARM_WORKLOADS = 0.15
AIM_PARALLEL_SPEEDUP = 1.6
#: Stages whose work is tasks run in parallel (the others are a few figures or nothing).
PARALLEL_STAGES = ("training", "c_sweep", "feedforward", "operator", "generalisation",
                   "autotune")
_CLI = "import sys; from viscoarm.cli.main import main; sys.exit(main())"


def _once(out: Path, args: list, timeout: float) -> dict:
    cmd = [sys.executable, "-c", _CLI, "reproduce", "--out", str(out), *args]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    rec = {"wall_s": wall, "returncode": p.returncode}
    res_path = out / "results.json"
    if res_path.is_file():
        res = json.loads(res_path.read_text())
        rec["reported_wall_s"] = res["wall_time_s"]
        rec["stages"] = {s["id"]: {"status": s["status"], "wall_s": s["wall_s"]}
                         for s in res["stages"]}
        rec["complete"] = res["complete"]
    else:
        rec["stderr_tail"] = p.stderr.strip().splitlines()[-3:]
    return rec


def bench_reproduce(quick: bool = False, *, preset: str = "paper", seed: int = 0,
                    n_jobs: int | None = None, compare_jobs: bool = False,
                    timeout: float = 1800.0) -> dict:
    """Time the reproduce study cold, then warm, in a temporary folder, in reference workloads.

    Parameters
    ----------
    quick : bool
        The reduced study (``--quick``) or the full one (the aims are the full study's).
    preset, seed, n_jobs
        Passed to ``viscoarm reproduce`` (``n_jobs`` None: the command's default).
    compare_jobs : bool
        Also run the cold study with ``--jobs 1`` and give each stage's parallel speed-up.
    timeout : float
        Per run [s].

    Returns
    -------
    dict
        ``{"command", "quick", "workload_s" (the smaller of the reference workloads measured
        before and after: the machine's speed in this run, not a moment when it was slowed),
        "workloads_s" (each), "cold": {"wall_s" (process start to exit),
        "workloads" (wall_s / workload_s), "reported_wall_s" (recorded in results.json),
        "stages": {id: {"status", "wall_s"}}, "returncode", "complete"}, "warm": {...},
        "one_job": {... cold with --jobs 1, "speedup" (its wall time over the default's),
        "speedup_workloads" (the same in workloads), "stage_speedups"} (compare_jobs),
        "aims": {"cold": {"aim_workloads", "met"}, "warm": {...}, "parallel": {...}}}``.
    """
    args = ["--preset", preset, "--seed", str(seed)] + (["--quick"] if quick else [])
    if n_jobs is not None:
        args += ["--jobs", str(n_jobs)]
    wl = [reference_workload()]
    with tempfile.TemporaryDirectory(prefix="viscoarm-bench-reproduce-") as tmp:
        cold = _once(Path(tmp) / "out", args, timeout)
        warm = _once(Path(tmp) / "out", args, timeout)
        wl.append(reference_workload())
        one = None
        if compare_jobs:
            one = _once(Path(tmp) / "one-job", [a for a in args] + ["--jobs", "1"], timeout)
            wl.append(reference_workload())
    # the faster of the workloads measured around the runs: a workload slowed by the VM for a
    # moment (measured: 2.44, 4.59 and 2.46 s in one run) must not make the study look fast
    w = min(wl[:2])
    for rec in (cold, warm):
        rec["workloads"] = rec["wall_s"] / w
    res = {"command": "viscoarm reproduce " + " ".join(args), "quick": quick, "cold": cold,
           "warm": warm, "workload_s": w, "workloads_s": wl}
    if one is not None:
        w1 = min(wl[1:])
        one["workloads"] = one["wall_s"] / w1
        # the two runs' own times, as the stages' speed-ups below: a ratio of two runs made
        # side by side (a workload apart), where dividing each by its own workloads, 2.5 s
        # measured when the VM's speed moved by 30 % within a minute, added that noise to it
        # (measured: 1.48x in seconds, 1.10x in workloads, in one run)
        one["speedup"] = one["wall_s"] / cold["wall_s"]
        one["speedup_workloads"] = one["workloads"] / cold["workloads"]
        one["stage_speedups"] = {
            sid: one["stages"][sid]["wall_s"] / max(cold["stages"][sid]["wall_s"], 1e-9)
            for sid in cold.get("stages", {}) if sid in one.get("stages", {})}
        res["one_job"] = one
    if not quick:
        res["aims"] = {
            "cold": {"aim_workloads": AIM_COLD_WORKLOADS,
                     "met": cold["workloads"] <= AIM_COLD_WORKLOADS},
            "warm": {"aim_workloads": AIM_WARM_WORKLOADS,
                     "met": warm["workloads"] <= AIM_WARM_WORKLOADS}}
        if one is not None:
            sp = {s: v for s, v in one["stage_speedups"].items() if s in PARALLEL_STAGES}
            res["aims"]["parallel"] = {"aim_speedup": AIM_PARALLEL_SPEEDUP,
                                       "speedup": one["speedup"], "stage_speedups": sp,
                                       "met": one["speedup"] >= AIM_PARALLEL_SPEEDUP}
    return res


def format_bench(results: list) -> str:
    """Plain-text lines for a list of :func:`bench_reproduce` results."""
    lines = []
    for r in results:
        w = r["workload_s"]
        lines.append(f"{r['command']} (reference workload {w:.2f} s in this run: "
                     + ", ".join(f"{x:.2f}" for x in r["workloads_s"]) + " s)")
        for phase in ("cold", "warm", "one_job"):
            if phase not in r:
                continue
            x = r[phase]
            name = {"one_job": "cold, --jobs 1"}.get(phase, phase)
            line = (f"  {name}: {x['wall_s']:.2f} s end to end = {x['workloads']:.3f} workloads"
                    + (f" ({x['reported_wall_s']:.2f} s in reproduce)" if "reported_wall_s" in x
                       else "") + f", exit code {x['returncode']}")
            a = r.get("aims", {}).get(phase)
            if a:
                line += (f" (aim <= {a['aim_workloads']:g} workloads: "
                         f"{'met' if a['met'] else 'NOT met'})")
            lines.append(line)
            if "stages" in x:
                lines.append("    " + ", ".join(f"{k} {v['wall_s']:.2f}" for k, v in
                                                x["stages"].items()) + " s")
        if "one_job" in r:
            o = r["one_job"]
            lines.append(f"  one job / default jobs: {o['speedup']:.2f}x whole study "
                         f"({o['speedup_workloads']:.2f}x in workloads, each run over the "
                         f"workloads around it); per stage "
                         + ", ".join(f"{k} {v:.2f}x" for k, v in o["stage_speedups"].items()))
            a = r.get("aims", {}).get("parallel")
            if a:
                lines.append(f"  (aim >= {a['aim_speedup']:g}x: "
                             f"{'met' if a['met'] else 'NOT met'} for the whole study)")
    return "\n".join(lines)
