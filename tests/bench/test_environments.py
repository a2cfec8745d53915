"""Benchmark 6 runs (tiny sizes) and measures both sides; no speed is asserted."""
import json

import pytest

pytest.importorskip("gymnasium")

from viscoarm.bench.environments import bench_environments, format_bench
from viscoarm.bench.suite import aims


def test_environment_benchmark_measures_both_sides():
    r = bench_environments(1, n_single=60, n_vector=8, vector_steps=5, reacher_vector=2,
                           reacher_vector_steps=5)
    if "skipped" in r:
        pytest.skip(r["skipped"])
    sps = r["steps_per_s"]
    assert set(sps) == {"viscoarm_single", "reacher_single", "viscoarm_vector",
                        "reacher_vector_sync"}
    assert all(v > 0 for v in sps.values())
    assert r["work_steps"]["viscoarm_vector"] == 8 * 5
    assert r["ratio_single"] == pytest.approx(sps["viscoarm_single"] / sps["reacher_single"])
    a = aims({"environments": r})
    assert len(a) == 2 and all(isinstance(v["met"], bool) for v in a.values())
    assert "Reacher-v5" in format_bench(r)
    json.dumps(r)
