"""Benchmark 8 (runs through a lockstep device over UDP vs in process): it runs, the device path
gives the in-process runner's numbers bit for bit, and the report prints every way."""
from viscoarm.bench.device import bench_device, format_bench


def test_bench_device_runs_and_the_teleport_device_is_the_runner(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")
    r = bench_device(1, runs=1)
    assert set(r["variants"]) == {"in process, fused", "in process, runner", "device, teleport",
                                  "device, hold"}
    assert all(v["runs_per_s"] > 0 for v in r["variants"].values())
    assert r["identical_max_abs_q_rad"] == 0.0 and r["faults"] == 0
    assert r["move_device_s_median"] > 0 and r["reference_workload_s"] > 0
    text = format_bench(r)
    assert "runs/s" in text and "reference workload" in text
