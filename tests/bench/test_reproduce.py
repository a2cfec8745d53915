"""bench_reproduce's bookkeeping (the real measurement is benchmarks/bench_reproduce.py)."""
from __future__ import annotations

import pytest

import viscoarm.bench.reproduce as B
from viscoarm.bench.reproduce import bench_reproduce


def test_cold_then_warm_on_the_same_folder_in_workloads_and_aims(monkeypatch):
    calls = []
    walls = iter([14.0, 0.5, 24.0])        # cold, warm, cold on one job

    def fake(out, args, timeout):
        calls.append((out, list(args)))
        wall = next(walls)
        return {"wall_s": wall, "returncode": 0, "reported_wall_s": wall - 0.1,
                "stages": {"c_sweep": {"status": "computed", "wall_s": wall / 3},
                           "hand_path": {"status": "computed", "wall_s": 0.2}},
                "complete": True}

    workloads = iter([2.0, 4.6, 2.4])      # the second: the VM slowed for a moment
    monkeypatch.setattr(B, "_once", fake)
    monkeypatch.setattr(B, "reference_workload", lambda: next(workloads))
    res = bench_reproduce(quick=False, seed=3, n_jobs=2, compare_jobs=True)
    assert calls[0][0] == calls[1][0] != calls[2][0]       # warm = the same folder again
    assert calls[0][1] == ["--preset", "paper", "--seed", "3", "--jobs", "2"]
    assert calls[2][1][-2:] == ["--jobs", "1"]
    # each time over the faster workload around it: the slowed one does not shrink the ratios
    assert res["workload_s"] == 2.0 and res["workloads_s"] == [2.0, 4.6, 2.4]
    assert res["cold"]["workloads"] == pytest.approx(14.0 / 2.0)
    assert res["warm"]["workloads"] == pytest.approx(0.5 / 2.0)
    one = res["one_job"]
    assert one["workloads"] == pytest.approx(24.0 / 2.4)
    assert one["speedup"] == pytest.approx(24.0 / 14.0)          # the two runs' own times
    assert one["speedup_workloads"] == pytest.approx((24.0 / 2.4) / (14.0 / 2.0))
    assert one["stage_speedups"]["c_sweep"] == pytest.approx(8.0 / (14.0 / 3))
    assert res["aims"]["cold"] == {"aim_workloads": 7.5, "met": True}
    assert res["aims"]["warm"] == {"aim_workloads": 0.15, "met": False}
    assert set(res["aims"]["parallel"]["stage_speedups"]) == {"c_sweep"}
    text = B.format_bench([res])
    assert "cold: 14.00 s end to end = 7.000 workloads" in text and "NOT met" in text
    assert "reference workload 2.00 s" in text
    assert "1.71x whole study (1.43x in workloads" in text


def test_quick_study_has_no_aims(monkeypatch):
    calls = []
    monkeypatch.setattr(B, "_once", lambda out, args, timeout: calls.append(args) or
                        {"wall_s": 1.0, "returncode": 0})
    monkeypatch.setattr(B, "reference_workload", lambda: 2.0)
    q = bench_reproduce(quick=True)
    assert "--quick" in calls[0] and "aims" not in q and "one_job" not in q
    assert q["cold"]["workloads"] == 0.5
