"""Benchmark 9: EXP4's integration error over many closed-loop runs, at two tolerances.

Run ``python benchmarks/bench_accuracy.py [--json] [--quick]``; the measurement lives in
:mod:`viscoarm.bench.accuracy` so that ``viscoarm bench --only accuracy`` runs the same code.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main("accuracy", __doc__))
