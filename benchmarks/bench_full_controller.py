"""Benchmark 1: one 6 s closed-loop run of the full controller on the flexible paper arm.

Run ``python benchmarks/bench_full_controller.py [--json] [--quick] [--repeats N]``; the measurement lives in
:mod:`viscoarm.bench` so that ``viscoarm bench --only full`` runs the same code.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main("full", __doc__))
