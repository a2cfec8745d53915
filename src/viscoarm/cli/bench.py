"""``viscoarm bench``: the benchmarks, measured side by side in one run.

1 full-controller 6 s run (flexible paper arm); 2 MuJoCo vs the compiled path (rigid PD loop,
with the error of both against a tight reference); 3 SVR fast path vs ``SVR.predict``; 4 Monte
Carlo runs/s, the speed-up of two warm workers and of ``viscoarm montecarlo --workers 2`` from a
cold start; 5 ``viscoarm reproduce`` end to end, cold and warm (the full study; ``--quick``: the
quick one), and cold on one job; 6 the Gymnasium environments against ``Reacher-v5`` (single
and vector steps/s); 7 the real-time loop against ``viscoarm device-sim`` on the wall clock
(pre-flight, lateness, misses, round trips); 8 runs per second through a lockstep device
over UDP against the same runs in process; 9 EXP4's integration error over many closed-loop
runs (the study's controllers and trajectories) at its default tolerance and a tighter one.
Prints ratios (medians over interleaved
repetitions), every absolute time beside the reference workload measured in the same run
(:mod:`viscoarm.bench.workload`), and the performance aims, met or not.
"""
from __future__ import annotations

import json

import click

from .main import cli


@cli.command("bench")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@click.option("--quick", is_flag=True,
              help="Fewer repetitions, Monte Carlo at N = 10, 100 (parallel 200), no reference "
                   "path in benchmark 1, the quick reproduce study (the full one takes minutes).")
@click.option("--repeats", type=click.IntRange(1, None), default=None,
              help="Repetitions per benchmark (default 5, quick 2).")
@click.option("--only", default=None, metavar="LIST",
              help="Comma-separated subset of: full, mujoco, svr, montecarlo, reproduce, "
                   "environments, realtime, device, accuracy.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the JSON results to FILE (atomically).")
def bench(as_json, quick, repeats, only, out_path) -> int:
    """Benchmarks: compiled loop, MuJoCo, SVR fast path, Monte Carlo, reproduce, Gymnasium, real
    time, device runs, EXP4's accuracy over many runs."""
    from rich.console import Console

    from ..bench import format_report, run_benchmarks
    from ..fileio import atomic_write_json

    from ..errors import ParameterError
    from .common import check_out_file

    sel = None if only is None else [s.strip() for s in only.split(",") if s.strip()]
    if sel == []:          # "--only ''" selects nothing: say so instead of running nothing
        from ..bench.suite import BENCHMARKS
        raise ParameterError(f"--only: expected names from {', '.join(BENCHMARKS)}, got {only!r}")
    check_out_file(out_path)      # before benchmarking for minutes, not after
    err = Console(stderr=True)
    status = err.status("benchmarking", spinner="dots") if err.is_terminal else None
    if status:
        status.start()
    try:
        res = run_benchmarks(quick=quick, repeats=repeats, only=sel,
                             progress=(lambda n: status.update(f"benchmark: {n}")) if status
                             else None)
    finally:
        if status:
            status.stop()
    if out_path:
        atomic_write_json(out_path, res)
    click.echo(json.dumps(res, indent=1) if as_json else format_report(res))
    return 0
