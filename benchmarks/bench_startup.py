"""Start-up cost of viscoarm: ``import viscoarm`` and ``viscoarm --help`` in fresh processes.

    python benchmarks/bench_startup.py [--repeats N] [--src OTHER/src ...] [--json]

With ``--src`` the given source trees are measured beside the installed package, interleaved,
in one run (how the layout change was compared with the tree before it).
"""
from __future__ import annotations

import argparse
import json

from viscoarm.bench.startup import bench_startup, format_startup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--src", action="append", default=[])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    res = bench_startup(a.repeats, sources=(None, *a.src))
    print(json.dumps(res, indent=2) if a.json else format_startup(res))


if __name__ == "__main__":
    main()
