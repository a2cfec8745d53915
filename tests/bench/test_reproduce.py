"""bench_reproduce's bookkeeping (the real measurement is benchmarks/bench_reproduce.py)."""
from __future__ import annotations

import viscoarm.bench.reproduce as B
from viscoarm.bench.reproduce import bench_reproduce


def test_cold_then_warm_on_the_same_folder_and_aims(monkeypatch):
    calls = []

    def fake(out, args, timeout):
        calls.append((out, list(args)))
        wall = 50.0 if len(calls) == 1 else 31.0
        return {"wall_s": wall, "returncode": 0, "reported_wall_s": wall - 2,
                "stages": {"c_sweep": {"status": "computed", "wall_s": 5.0}}, "complete": True}

    monkeypatch.setattr(B, "_once", fake)
    res = bench_reproduce(quick=False, seed=3, n_jobs=2)
    assert calls[0][0] == calls[1][0]                      # warm = the same folder again
    assert calls[0][1] == ["--preset", "paper", "--seed", "3", "--jobs", "2"]
    assert res["aims"] == {"cold": {"aim_s": 60.0, "met": True},
                           "warm": {"aim_s": 30.0, "met": False}}
    text = B.format_bench([res])
    assert "cold: 50.0 s end to end" in text and "NOT met" in text
    calls.clear()
    q = bench_reproduce(quick=True)
    assert "--quick" in calls[0][1] and "aims" not in q
