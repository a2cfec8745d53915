"""Benchmark 5 of issue 7: ``viscoarm reproduce --quick`` end to end, in a subprocess.

For the default command the measurement of the report layer is used when it exists
(:func:`viscoarm.bench.report_stages.bench_reproduce`: a cold run into a fresh folder, then a warm run
from its cache, each in a fresh process); otherwise, and for any other arguments, the command is
timed once here in a temporary working directory. Skipped (with a note) when the ``reproduce``
command is not registered in this installation.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time

_CLI = "import sys; from viscoarm.cli.main import main; sys.exit(main())"


def reproduce_available() -> bool:
    """True if ``viscoarm reproduce`` exists in this installation."""
    from ..cli.main import _register, cli
    _register()
    return "reproduce" in cli.commands


def bench_reproduce(args=("reproduce", "--quick"), *, timeout: float = 1800.0,
                    check_command: bool = True) -> dict:
    """Time ``viscoarm ARGS`` end to end (process start included).

    Returns
    -------
    dict
        ``{"command", "wall_s", "returncode", "stderr_tail"}``; for the default command with the
        report layer's measurement also ``"warm_wall_s"``, ``"warm_returncode"`` and its full
        result under ``"report_bench"``; or ``{"command", "skipped": reason}``.
    """
    args = tuple(args)
    if check_command and args and args[0] == "reproduce" and not reproduce_available():
        return {"command": "viscoarm " + " ".join(args),
                "skipped": "the 'reproduce' command is not registered in this installation"}
    if args == ("reproduce", "--quick"):
        try:
            from .report_stages import bench_reproduce as report_bench
        except ImportError:
            report_bench = None
        if report_bench is not None:
            r = report_bench(quick=True, timeout=timeout)
            return {"command": r["command"], "wall_s": r["cold"]["wall_s"],
                    "returncode": r["cold"]["returncode"], "warm_wall_s": r["warm"]["wall_s"],
                    "warm_returncode": r["warm"]["returncode"], "report_bench": r}
    cmd = [sys.executable, "-c", _CLI, *args]
    with tempfile.TemporaryDirectory(prefix="viscoarm-bench-") as tmp:
        t0 = time.perf_counter()
        try:
            p = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"command": "viscoarm " + " ".join(args), "wall_s": time.perf_counter() - t0,
                    "returncode": None, "skipped": f"timed out after {timeout:g} s"}
        wall = time.perf_counter() - t0
    return {"command": "viscoarm " + " ".join(args), "wall_s": wall, "returncode": p.returncode,
            "stderr_tail": p.stderr.strip().splitlines()[-3:]}
