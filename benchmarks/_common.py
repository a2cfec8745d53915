"""Shared command line of the thin benchmark wrappers (the logic lives in viscoarm.bench)."""
from __future__ import annotations

import argparse
import json
import sys


def main(name: str, doc: str, argv=None) -> int:
    from viscoarm.bench import format_report, run_benchmarks

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, smaller sizes")
    ap.add_argument("--repeats", type=int, default=None, help="interleaved repetitions (median)")
    args = ap.parse_args(argv)
    res = run_benchmarks(quick=args.quick, repeats=args.repeats, only=[name])
    print(json.dumps(res, indent=1) if args.json else format_report(res))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], "benchmark"))
