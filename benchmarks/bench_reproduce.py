"""Benchmark: ``viscoarm reproduce`` end to end, cold (fresh output folder) and warm (cached).

Run ``python benchmarks/bench_reproduce.py [--json] [--quick | --full] [--jobs N]
[--compare-jobs]``. Each measurement is a fresh Python process (imports and loading the
compiled kernels included), in a temporary folder: first cold, then again on the same folder
(every stage from the cache); ``--compare-jobs`` adds a cold run on one job and gives each
stage's parallel speed-up. Prints the wall time end to end, in reference workloads (21 SVR
fits, :mod:`viscoarm.bench.workload`, measured in the same run), the time recorded in
results.json and each stage's time. Aims of the full study: at most 7.5 workloads cold and
0.15 warm. The measurement lives in :func:`viscoarm.bench.reproduce.bench_reproduce` so that
``viscoarm bench`` can call it too.
"""
from __future__ import annotations

import argparse
import json
import sys

from viscoarm.bench.reproduce import bench_reproduce, format_bench

__all__ = ["bench_reproduce", "main"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--quick", action="store_true", help="the quick study only")
    which.add_argument("--full", action="store_true", help="the full study only")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: the "
                                                            "command's default)")
    ap.add_argument("--compare-jobs", action="store_true",
                    help="also run the cold study on one job (per-stage parallel speed-up)")
    args = ap.parse_args(argv)
    modes = [True] if args.quick else [False] if args.full else [True, False]
    results = [bench_reproduce(quick=q, n_jobs=args.jobs, compare_jobs=args.compare_jobs)
               for q in modes]
    print(json.dumps(results, indent=1) if args.json else format_bench(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
