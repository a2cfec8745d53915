"""The benchmarks (``viscoarm bench``; ``benchmarks/bench_*.py`` are thin wrappers).

Modules: :mod:`.closedloop` (1 full-controller run, 2 MuJoCo vs the compiled path),
:mod:`.montecarlo` (4 Monte Carlo throughput), :mod:`.reproduce` (5 end to end),
:mod:`.environments` (6 Gymnasium environments vs Reacher-v5), :mod:`.realtime` (7 the
real-time loop on the wall clock against ``device-sim``), :mod:`.suite` (all of them,
aims, report); benchmark 3 is :func:`viscoarm.bench.svr.bench_svr`.
"""
from .suite import AIMS, BENCHMARKS, aims, format_report, run_benchmarks

__all__ = ["AIMS", "BENCHMARKS", "aims", "format_report", "run_benchmarks"]
