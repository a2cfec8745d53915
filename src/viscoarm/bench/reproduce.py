"""Benchmark 5: the wall time of ``viscoarm reproduce``, cold (a fresh output folder) and warm
(the same folder again, every stage from the cache), each in a fresh Python process so that
imports and the loading of the compiled kernels count as a user would see them.

Aims of the full study: under 60 s cold and under 30 s warm on the project's 2-core machine.
Used by ``viscoarm bench`` and ``benchmarks/bench_reproduce.py``.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

AIM_COLD_S = 60.0
AIM_WARM_S = 30.0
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


def bench_reproduce(quick: bool = True, *, preset: str = "paper", seed: int = 0,
                    n_jobs: int | None = None, timeout: float = 1800.0) -> dict:
    """Time the reproduce study cold, then warm, in a temporary folder.

    Parameters
    ----------
    quick : bool
        The reduced study (``--quick``) or the full one.
    preset, seed, n_jobs
        Passed to ``viscoarm reproduce``.
    timeout : float
        Per run [s].

    Returns
    -------
    dict
        ``{"command", "quick", "cold": {"wall_s" (process start to exit), "reported_wall_s"
        (recorded in results.json), "stages": {id: {"status", "wall_s"}}, "returncode",
        "complete"}, "warm": {...}, "aims": {"cold": {"aim_s", "met"}, "warm": {...}}}``.
    """
    args = ["--preset", preset, "--seed", str(seed)] + (["--quick"] if quick else [])
    if n_jobs is not None:
        args += ["--jobs", str(n_jobs)]
    with tempfile.TemporaryDirectory(prefix="viscoarm-bench-reproduce-") as tmp:
        out = Path(tmp) / "out"
        cold = _once(out, args, timeout)
        warm = _once(out, args, timeout)
    res = {"command": "viscoarm reproduce " + " ".join(args), "quick": quick, "cold": cold,
           "warm": warm}
    if not quick:
        res["aims"] = {"cold": {"aim_s": AIM_COLD_S, "met": cold["wall_s"] <= AIM_COLD_S},
                       "warm": {"aim_s": AIM_WARM_S, "met": warm["wall_s"] <= AIM_WARM_S}}
    return res


def format_bench(results: list) -> str:
    """Plain-text lines for a list of :func:`bench_reproduce` results."""
    lines = []
    for r in results:
        lines.append(r["command"])
        for phase in ("cold", "warm"):
            x = r[phase]
            line = (f"  {phase}: {x['wall_s']:.1f} s end to end"
                    + (f", {x['reported_wall_s']:.1f} s in reproduce" if "reported_wall_s" in x
                       else "") + f", exit code {x['returncode']}")
            if "aims" in r:
                a = r["aims"][phase]
                line += f" (aim < {a['aim_s']:g} s: {'met' if a['met'] else 'NOT met'})"
            lines.append(line)
            if "stages" in x:
                lines.append("    " + ", ".join(f"{k} {v['wall_s']:.1f}" for k, v in
                                                x["stages"].items()))
    return "\n".join(lines)
