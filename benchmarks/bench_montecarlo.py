"""Benchmark 4: Monte Carlo runs per second at N = 10, 100, 1000 and the speed-up of two workers.

Run ``python benchmarks/bench_montecarlo.py [--json] [--quick] [--repeats N]``; the measurement lives in
:mod:`viscoarm.bench` so that ``viscoarm bench --only montecarlo`` runs the same code.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main("montecarlo", __doc__))
