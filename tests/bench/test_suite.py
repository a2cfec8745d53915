"""The benchmarks run (tiny sizes) and compare like with like; timings are not asserted."""
from __future__ import annotations

import json

import numpy as np
import pytest

from viscoarm.bench import BENCHMARKS, aims, format_report, run_benchmarks
from viscoarm.bench.reference import refined_replay, tight_reference
from viscoarm.cli.main import main
from viscoarm.control.system import make_controller
from viscoarm.errors import ParameterError
from viscoarm.loop.fused import fast_run
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def short(params):
    return default_trajectory(params, t_hold_before=0.1, t_move=0.3, t_hold_after=0.1)


@pytest.fixture(scope="module")
def results(short):
    import viscoarm.bench.reproduce as R
    import viscoarm.bench.suite as S
    import viscoarm.bench.workload as W
    real = R._once, R.reference_workload, W.reference_workload

    def once(out, args, timeout):        # the study itself is benchmarks/bench_reproduce.py
        return {"wall_s": 1.0, "returncode": 0}
    R._once = once
    R.reference_workload = W.reference_workload = lambda: 2.0   # measured: test_workload
    try:
        return run_benchmarks(quick=True, repeats=1, traj=short, mc_sizes=(3, 6),
                              mc_parallel_n=6, mc_cold_n=4,
                              svr_kwargs={"n_train": 100, "n_calls": 20,
                                          "n_sklearn_calls": 5, "features": ("paper",)})
    finally:
        R._once, R.reference_workload, W.reference_workload = real
        assert S.Workloads is W.Workloads


def test_all_benchmarks_run(results):
    assert set(results["results"]) == set(BENCHMARKS)
    full = results["results"]["full"]["variants"]
    assert {"fastloop rk4 (flexible)", "fastloop ros2 1 ms (flexible)",
            "fastloop rk4 (rigid)"} <= set(full)
    for v in full.values():
        assert v["median_s"] > 0 and v["kernel_s"] > 0 and np.all(np.isfinite(v["rmse_rad"]))
    assert full["fastloop rk4 (flexible)"]["max_dq_true_rad"] == 0.0
    mc = results["results"]["montecarlo"]
    assert set(mc["one_worker"]) == {"3", "6"} and mc["parallel"]["workers"] == 2
    svr = results["results"]["svr"]["results"]["paper"]
    assert svr["max_abs_diff_V"] <= 1e-9
    rep = results["results"]["reproduce"]
    assert rep["quick"] and rep["cold"]["returncode"] == 0 and rep["warm"]["wall_s"] > 0
    rt = results["results"]["realtime"]           # numbers of the machine: the shape only
    assert rt["preflight"]["n"] >= 4 and 1 <= rt["run"]["n_ticks"] <= 91   # 0.9 s at 100 Hz
    assert isinstance(rt["run"]["faults"], list) and rt["run"]["rtt"]["max_s"] > 0
    cold = mc["cold_cli"]
    assert cold["n"] == 4 and cold["workers"] == 2 and cold["speedup"] > 0
    json.dumps(results)                       # JSON-serialisable as --json prints it


def test_every_time_has_its_workloads_beside_it(results):
    """The workload was measured before and after every benchmark (2.0 s here, faked) and
    every ``*_s`` number of a result has its ``*_wl`` twin."""
    assert results["reference_workload"]["times_s"] == [2.0] * (1 + len(BENCHMARKS))
    assert results["workload_s"] == {name: 2.0 for name in BENCHMARKS}

    def check(obj):
        if isinstance(obj, dict):
            for k, v in obj.items():
                if k.endswith("_s") and not k.startswith("workload") and isinstance(v, float):
                    assert obj[k[:-2] + "_wl"] == v / 2.0, k
                check(v)
        elif isinstance(obj, list):
            for v in obj:
                check(v)
    check(results["results"])
    mc = results["results"]["montecarlo"]
    assert mc["cold_cli"]["one_worker_wl"] == mc["cold_cli"]["one_worker_s"] / 2.0
    text = format_report(results)
    assert "reference workload" in text and " wl" in text


def test_reference_workload_is_the_shared_definition():
    from viscoarm.bench.workload import WORKLOAD_CS, reference_workload, workload_data
    from viscoarm.studies.paper_tables import PAPER_CS

    X, y = workload_data()
    assert X.shape == (600, 4) and y.shape == (600,) and WORKLOAD_CS == PAPER_CS
    assert abs(X.mean()) < 0.1 and abs(X.std() - 1) < 0.05
    assert reference_workload() > 0


def test_full_controller_accuracy_block(results):
    acc = results["results"]["full"]["accuracy"]
    assert set(acc["variants"]) == {"fastloop rk4 (flexible)", "fastloop ros2 1 ms (flexible)",
                                    "fastloop ros2 0.5 ms (flexible)", "fastloop rk4 (rigid)",
                                    "fastloop exp4 (flexible)"}
    err = {k: np.array(v["max_error_rad"]) for k, v in acc["variants"].items()}
    assert all(np.all(np.isfinite(e) & (e > 0)) for e in err.values())
    # the reference is much tighter than what it measures
    assert max(acc["reference_self_error_rad"]) < 0.1 * err["fastloop rk4 (flexible)"].max()
    # on this 0.5 s reach (measured: RK4 9e-9, ROS2 1 ms 1.4e-5, 0.5 ms 3.9e-6 rad): ROS2 within
    # a tenth of an encoder count, second order (halving the step: ~4x), RK4 far below it
    count = np.array(acc["encoder_count_rad"])
    r1, r05 = err["fastloop ros2 1 ms (flexible)"], err["fastloop ros2 0.5 ms (flexible)"]
    assert np.all(r1 < 0.1 * count)
    assert np.all(r05 < r1 / 2.5)
    assert np.all(err["fastloop rk4 (flexible)"] < r05 / 100)
    assert "integration error" in format_report(results)
    # EXP4 within the aims 1e-7 / 1e-6 rad, far below ROS2 at 0.5 ms, reported with its ratios
    e4 = err["fastloop exp4 (flexible)"]
    assert e4[0] <= 1e-7 and e4[1] <= 1e-6 and np.all(e4 < r05 / 30), e4
    ex = results["results"]["full"]["exp4"]
    assert ex["max_error_rad"] == e4.tolist() and ex["time_ratio_loop"] > 0
    # the loop ratio is the median of the per-repetition ratios (variants timed in turn)
    lo, hi = ex["time_ratio_loop_spread"]
    assert 0 < lo <= ex["time_ratio_loop"] <= hi
    # ... of the same repetitions as the loops' medians (every pair within the spread, so the
    # ratio of the medians is too)
    v = results["results"]["full"]["variants"]
    k = v["fastloop exp4 (flexible)"]["kernel_s"] / v["fastloop rk4 (flexible)"]["kernel_s"]
    assert lo * (1 - 1e-12) <= k <= hi * (1 + 1e-12)
    assert "EXP4 against fused RK4" in format_report(results)


def test_full_controller_overhead_block(results):
    """Every fused variant reports the share of its call outside the compiled loop; the first
    call of a new controller is measured apart (its SVR plan is computed in the call)."""
    full = results["results"]["full"]
    for name, v in full["variants"].items():
        if name.startswith("fastloop"):
            assert 0 <= v["overhead"] < 1, name
    cold = full["cold_call"]
    assert cold["kernel_s"] > 0 and 0 <= cold["overhead"] < 1
    keys = [k for k in aims(results["results"]) if "outside the compiled loop" in k]
    assert len(keys) == 2 and any("first call" in k for k in aims(results["results"]))


def test_monte_carlo_linearity_aim():
    """The aim compares the cost per added run between consecutive N (synthetic numbers)."""
    def mc(times):
        t = np.array(times)
        n = np.array([10.0, 100.0, 1000.0])
        marg = np.diff(t) / np.diff(n)
        return {"montecarlo": {"one_worker": {str(int(k)): {"median_s": v} for k, v in zip(n, t)},
                               "marginal": {"s_per_run": marg.tolist(),
                                            "spread": float(marg.max() / marg.min() - 1)}}}
    key = next(k for k in aims(mc([0.02, 0.13, 1.25])) if "linear in N" in k)
    assert aims(mc([0.02, 0.13, 1.25]))[key]["met"]             # 1.22 vs 1.24 ms per run
    assert not aims(mc([0.02, 0.13, 2.5]))[key]["met"]          # 1.22 vs 2.6 ms per run


def test_refined_replay_is_the_simulated_arm_and_converges(params, short):
    """refine = 1 replays exactly what the RK4 fast loop integrated; finer substeps converge
    (fourth order shrinks the change ~16x per halving; on this short run the second change is
    already near the rounding floor of ~1e-11, so only a 4x shrink is required)."""
    cs = make_controller(params, short, feedforward="mechanical")
    run = fast_run(params, cs, short, seed=0, n_modes=1, describe=False, integrator="rk4")
    r1, r2, r4 = (refined_replay(params, short.q[0], run.tau, 0.01, n_modes=1, refine=f)
                  for f in (1, 2, 4))
    np.testing.assert_allclose(r1, run.q_true, rtol=0, atol=1e-12)
    d12, d24 = np.max(np.abs(r1 - r2)), np.max(np.abs(r2 - r4))
    assert 0 < d24 < d12 / 4 and d12 < 1e-7, (d12, d24)
    rigid = fast_run(params, cs, short, seed=0, n_modes=0, describe=False)
    np.testing.assert_allclose(refined_replay(params, short.q[0], rigid.tau, 0.01, n_modes=0,
                                              refine=1),
                               rigid.q_true, rtol=0, atol=1e-12)
    with pytest.raises(ParameterError, match="refine"):
        refined_replay(params, short.q[0], run.tau, 0.01, refine=0)


def test_exp4_accuracy_benchmark(results, params, short):
    """Benchmark 9 (quick: two runs of the short reach): EXP4's default replay is the runs' own
    q_true bit for bit, the tighter tolerance takes more attempts, and each summary is the
    runs' own errors (largest, aims counted)."""
    from viscoarm.bench.reference import exp4_replay
    acc = results["results"]["accuracy"]
    assert acc["n_runs"] == len(acc["runs"]) == 2 and acc["replay_equals_run"] == 0.0
    tols = acc["tolerances"]
    assert tols["x0.5"]["tol_rad_per_s"] == 0.5 * tols["default"]["tol_rad_per_s"]
    assert tols["x0.5"]["attempts"] > tols["default"]["attempts"] > 0
    aim = acc["aims"]["max_error_rad"]
    for lab, t in tols.items():
        E = np.array([r["max_error_rad"][lab] for r in acc["runs"]])
        assert np.all(np.isfinite(E) & (E > 0)) and t["max_error_rad"] == E.max(axis=0).tolist()
        assert t["runs_over_aim"] == int(np.sum((E[:, 0] > aim[0]) | (E[:, 1] > aim[1])))
    se = np.array(acc["reference_self_error_rad"])     # refine 4 against 8, on the worst run
    assert np.all(np.isfinite(se) & (se >= 0)) and acc["reference_self_error_run"] in {
        r["name"] for r in acc["runs"]}
    # the replay is the fused loop's arm: the same angles as an EXP4 run of those torques
    cs = make_controller(params, short, feedforward="mechanical", k=0.5)
    run = fast_run(params, cs, short, seed=3, n_modes=1, integrator="exp4", describe=False)
    q, attempts = exp4_replay(params, short.q[0], run.tau, 0.01, n_modes=1)
    np.testing.assert_array_equal(q, run.q_true)
    assert attempts > len(short.t)
    q2, attempts2 = exp4_replay(params, short.q[0], run.tau, 0.01, n_modes=1, tol=1e-6)
    assert attempts2 < attempts and np.abs(q2 - q).max() > 0
    with pytest.raises(ParameterError, match="n_modes"):
        exp4_replay(params, short.q[0], run.tau, 0.01, n_modes=0)


def test_exp4_accuracy_summary_counts_a_stopped_run_as_over_the_aim():
    from viscoarm.bench.accuracy import summarise
    s = summarise([[1e-8, 2e-8], [np.nan, 1e-8], [2e-7, 1e-8], [1e-8, 2e-6]], (1e-7, 1e-6))
    assert s["runs_over_aim"] == 3 and s["max_error_rad"][0] is None    # strict JSON: null
    assert s["max_error_rad"][1] == 2e-6
    s = summarise([[1e-8, 2e-8], [3e-8, 1e-8]], (1e-7, 1e-6))
    assert s["max_error_rad"] == [3e-8, 2e-8] and s["runs_over_aim"] == 0
    np.testing.assert_allclose(s["median_error_rad"], [2e-8, 1.5e-8], rtol=1e-12)


def test_mujoco_benchmark_runs_the_same_loop(results):
    mj = results["results"]["mujoco"]
    rm = mj["rmse_rad"]
    np.testing.assert_allclose(rm["mujoco_loop"], rm["mujoco_protocol"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rm["mujoco_loop"], rm["fastloop"], rtol=0.1)
    e = mj["max_error_rad"]
    assert 0 < e["fastloop"] < 1e-4 and 0 < e["mujoco_loop"] < 2e-3


def test_report_and_aims(results):
    text = format_report(results)
    for key in ("1. full controller", "2. rigid arm", "3. SVR", "4. Monte Carlo", "5. viscoarm",
                "9. EXP4 over", "aims:"):
        assert key in text
    a = aims(results["results"])
    assert any("MuJoCo" in k for k in a) and any("SVR" in k for k in a)
    assert all(isinstance(v["met"], bool) for v in a.values())


def test_tight_reference_agrees_with_fine_rk4(params, short):
    """The reference integrator against the compiled RK4 of the same held torques: the two
    agree to the RK4 error, which shrinks with the step (independent truth, not the same code)."""
    cs = make_controller(params, short, feedback="pd")
    run = fast_run(params, cs, short, seed=0, n_modes=0, describe=False)
    ref = tight_reference(params, short.q[0], run.tau, 0.01)
    err = np.max(np.abs(run.q_true - ref))
    assert err < 1e-4
    from viscoarm.equipment.kernels import rk4_advance
    from viscoarm.equipment.simulated import SimulatedArm
    arm = SimulatedArm(params, n_modes=0)
    x = np.array([*short.q[0], 0.0, 0.0])
    fine = [x[:2].copy()]
    for k in range(len(short.t) - 1):
        x = rk4_advance(x, run.tau[k], arm._fric, arm._consts, 0.01 / 200, 200)
        fine.append(x[:2].copy())
    assert np.max(np.abs(np.array(fine) - ref)) < 1e-8 < err


def test_cli_bench(capsys):
    assert main(["bench", "--only", "svr", "--quick", "--repeats", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert list(res["results"]) == ["svr"]
    assert main(["bench", "--only", "gpu"]) == 2
    assert "--only" in capsys.readouterr().err


def test_a_benchmarks_workload_is_the_faster_one_measured_around_it():
    from viscoarm.bench.workload import Workloads
    w = Workloads()
    w.times_s = [2.0, 4.6, 2.4]          # the VM slowed for a moment at the second
    assert [w.around(i) for i in range(3)] == [2.0, 2.4, 2.4]


def test_the_machine_record_says_whether_the_package_bytecode_is_compiled(tmp_path, monkeypatch):
    import importlib.util
    import os
    import viscoarm.bench.timing as T
    src = tmp_path / "timing.py"
    src.write_text("x = 1\n")
    monkeypatch.setattr(T, "__file__", str(src))
    assert T.package_bytecode() is False                 # no .pyc beside the source
    import py_compile
    py_compile.compile(str(src), cfile=importlib.util.cache_from_source(str(src)))
    assert T.package_bytecode() is True
    os.utime(src, (src.stat().st_atime, src.stat().st_mtime + 10))   # the source edited since
    assert T.package_bytecode() is False
