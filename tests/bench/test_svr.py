"""The benchmark runs on tiny sizes and reports consistent fields (no timing assertions)."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from viscoarm.bench.svr import bench_svr, format_bench

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_svr.py"


def test_bench_svr_tiny():
    r = bench_svr(repeats=2, n_train=30, n_calls=20, n_sklearn_calls=3)
    assert r["n_train"] == 30 and set(r["results"]) == {"paper", "extended"}
    for res in r["results"].values():
        for key in ("fast_us", "svr_predict_us", "model_predict_us"):
            assert res[key] > 0
        assert res["speedup_vs_svr_predict"] == res["svr_predict_us"] / res["fast_us"]
        assert res["max_abs_diff_V"] < 1e-9
        assert len(res["n_support"]) == 2
    assert "speed-up" in format_bench(r)


def test_benchmark_script_json(capsys):
    spec = importlib.util.spec_from_file_location("bench_svr_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--json", "--repeats", "1", "--n-train", "20"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["repeats"] == 1 and "paper" in out["results"]
