"""Benchmark 2: the rigid PD loop stepped by MuJoCo vs viscoarm's compiled path, with accuracy.

Run ``python benchmarks/bench_mujoco.py [--json] [--quick] [--repeats N]``; the measurement lives in
:mod:`viscoarm.bench` so that ``viscoarm bench --only mujoco`` runs the same code.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main("mujoco", __doc__))
