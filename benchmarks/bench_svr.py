"""Benchmark: SVR feedforward fast path vs per-sample scikit-learn ``SVR.predict``.

Run ``python benchmarks/bench_svr.py [--json] [--repeats N] [--n-train N]``. Prints the time
per control tick (both links) of the compiled fast path and of per-sample ``SVR.predict``,
measured side by side (medians over interleaved repetitions), their ratio and the largest
absolute difference between the two [V]. The measurement lives in
:func:`viscoarm.bench.svr.bench_svr` so that ``viscoarm bench`` can call it too.
"""
from __future__ import annotations

import argparse
import json
import sys

from viscoarm.bench.svr import bench_svr, format_bench

__all__ = ["bench_svr", "main"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repetitions (median)")
    ap.add_argument("--n-train", type=int, default=600, help="training samples (synthetic)")
    args = ap.parse_args(argv)
    result = bench_svr(repeats=args.repeats, n_train=args.n_train)
    print(json.dumps(result, indent=1) if args.json else format_bench(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
