"""The benchmark suite (``viscoarm bench``): all of them measured in one run.

Each benchmark times its methods side by side (interleaved repetitions, medians) on this
machine and reports ratios; :func:`aims` compares the numbers with the performance aims. Numbers are
what they are: nothing is tuned to pass.

Absolute times do not travel between machines; ratios to a fixed workload do. The reference
workload (:mod:`viscoarm.bench.workload`: 21 scikit-learn SVR fits) is measured before the
first benchmark and after each one, and every absolute time of a benchmark is also given in
workloads (``..._wl`` beside each ``..._s`` in the JSON, "wl" in the report): its time over the
smaller of the workloads measured just before and just after that benchmark (a workload that
the VM slowed for a moment does not make a benchmark look faster).
"""
from __future__ import annotations

import time

import numpy as np

from .timing import machine
from .workload import Workloads

BENCHMARKS = ("full", "mujoco", "svr", "montecarlo", "reproduce", "environments", "realtime",
              "device", "accuracy")

#: the performance aims
AIMS = {"full_controller_s": 6e-3, "mujoco_ratio": 20.0, "svr_ratio": 30.0,
        "mc_1000_s": 2.0, "mc_two_worker_speedup": 1.6, "mc_cold_two_worker_speedup": 1.6,
        "reproduce_cold_workloads": 7.5, "reproduce_warm_workloads": 0.15,
        "env_single_ratio": 3.0, "env_vector_ratio": 30.0}


def with_workloads(obj, workload_s: float):
    """``obj`` with, beside every number or list of numbers under a key ending in ``_s`` (a
    time [s]), the same in reference workloads under the key ending in ``_wl``."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out[k] = with_workloads(v, workload_s)
            if (isinstance(k, str) and k.endswith("_s") and not k.startswith("workload")
                    and k[:-2] + "_wl" not in obj):
                if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None:
                    out[k[:-2] + "_wl"] = v / workload_s
                elif isinstance(v, list) and v and all(isinstance(x, (int, float))
                                                        and not isinstance(x, bool) for x in v):
                    out[k[:-2] + "_wl"] = [x / workload_s for x in v]
        return out
    if isinstance(obj, list):
        return [with_workloads(v, workload_s) for v in obj]
    return obj


def run_benchmarks(*, quick: bool = False, repeats: int | None = None, only=None,
                   traj=None, mc_sizes=None, mc_parallel_n=None, svr_kwargs=None,
                   reproduce_quick: bool | None = None, mc_cold_n: int | None = None,
                   progress=None) -> dict:
    """Run the selected benchmarks and return one JSON-serialisable dict.

    Parameters
    ----------
    quick : bool
        Fewer repetitions and smaller Monte Carlo sizes (10, 100; parallel at 200).
    repeats : int, optional
        Repetitions (default 5, quick 2).
    only : sequence of str, optional
        Subset of :data:`BENCHMARKS`.
    traj : Trajectory, optional
        Reference of benchmarks 1-2 (default: the 6 s default reach), and benchmark 9's one
        trajectory (default: the generalisation study's five); tests pass a short one.
    mc_sizes, mc_parallel_n : optional
        Monte Carlo sizes (default (10, 100, 1000), quick (10, 100)) and parallel N.
    svr_kwargs : dict, optional
        Extra arguments of :func:`viscoarm.bench.svr.bench_svr`.
    reproduce_quick : bool, optional
        Time ``viscoarm reproduce --quick`` (True) or the full study (False), cold then warm
        (default: ``quick``); the full study also runs cold on one job (parallel speed-up).
    mc_cold_n : int, optional
        N of the cold ``viscoarm montecarlo`` comparison, 1 against 2 workers in fresh
        processes (default 2000, quick 200; 0 skips it).
    progress : callable, optional
        ``progress(name)`` before each benchmark.
    """
    sel = list(BENCHMARKS if only is None else only)
    for s in sel:
        if s not in BENCHMARKS:
            from ..errors import ParameterError
            raise ParameterError(f"--only: expected names from {', '.join(BENCHMARKS)}, got {s!r}")
    rep = int(repeats if repeats is not None else (2 if quick else 5))
    reproduce_quick = quick if reproduce_quick is None else reproduce_quick
    out = {"machine": machine(), "quick": bool(quick), "repeats": rep, "results": {},
           "elapsed_s": {}, "workload_s": {}}
    wl = Workloads()
    if progress:
        progress("reference workload")
    wl.measure()
    for i, name in enumerate(sel):
        if progress:
            progress(name)
        t0 = time.perf_counter()
        if name == "full":
            from .closedloop import bench_full_controller
            r = bench_full_controller(rep, traj=traj, include_reference=not quick,
                                      seeds=0 if quick else 40)
        elif name == "mujoco":
            try:
                import mujoco  # noqa: F401
            except ImportError:
                r = {"skipped": "mujoco is not installed (pip install 'viscoarm[mujoco]')"}
            else:
                from .closedloop import bench_mujoco
                r = bench_mujoco(rep, traj=traj)
        elif name == "svr":
            try:
                from .svr import bench_svr
            except ImportError as exc:
                r = {"skipped": f"viscoarm.bench.svr is not available ({exc})"}
            else:
                kw = dict(svr_kwargs or ({"n_calls": 500, "n_sklearn_calls": 50,
                                          "features": ("paper",)} if quick else {}))
                r = bench_svr(max(rep, 3), **kw)
        elif name == "montecarlo":
            from .montecarlo import bench_montecarlo
            sizes = mc_sizes or ((10, 100) if quick else (10, 100, 1000))
            pn = mc_parallel_n or (200 if quick else max(sizes))
            r = bench_montecarlo(sizes, max(1, rep if not quick else 1), parallel_n=pn)
            cold_n = (200 if quick else 2000) if mc_cold_n is None else int(mc_cold_n)
            if cold_n > 0:
                from .montecarlo import bench_montecarlo_cold
                r["cold_cli"] = bench_montecarlo_cold(cold_n, 2, 1 if quick else 3)
        elif name == "environments":
            from .environments import bench_environments
            r = bench_environments(max(rep, 3), n_single=1000 if quick else 2000,
                                   vector_steps=20 if quick else 40,
                                   reacher_vector_steps=30 if quick else 60)
        elif name == "realtime":
            from .realtime import bench_realtime
            r = bench_realtime(0.5 if quick else 2.0)
        elif name == "device":
            from .device import bench_device
            r = bench_device(max(1, rep if not quick else 1), runs=2 if quick else 4)
        elif name == "accuracy":
            from .accuracy import bench_exp4_accuracy
            r = bench_exp4_accuracy(quick, trajs=None if traj is None else [traj],
                                    repeats=max(1, min(rep, 3)))
        else:
            from .reproduce import bench_reproduce
            r = bench_reproduce(quick=reproduce_quick, compare_jobs=not reproduce_quick)
        out["elapsed_s"][name] = time.perf_counter() - t0
        wl.measure()
        out["workload_s"][name] = wl.around(i)
        out["results"][name] = with_workloads(r, out["workload_s"][name])
    out["reference_workload"] = wl.summary()
    out["aims"] = aims(out["results"])
    return out


def aims(results: dict) -> dict:
    """Each performance aim with the measured value and whether it is met (None: not run)."""
    a = {}
    full = results.get("full")
    if full and "exp4" in full:
        e = full["exp4"]
        aim_err = e["aims"]["max_error_rad"]
        if "max_error_rad" in e:
            err = e["max_error_rad"]
            a["EXP4 max joint-angle error <= 1e-7 / 1e-6 rad (links 1 / 2) against the tight "
              "reference"] = {"value": err, "met": err[0] <= aim_err[0] and err[1] <= aim_err[1]}
        a["EXP4 fused loop <= 0.1x the fused RK4 loop's time"] = {
            "value": e["time_ratio_loop"], "met": e["time_ratio_loop"] <= e["aims"]["time_ratio"]}
        for name in ("fastloop exp4 (flexible)", "fastloop ros2 1 ms (flexible)"):
            v = full["variants"].get(name)
            if v is not None and v.get("overhead") is not None:
                a[f"full controller, time outside the compiled loop <= 25 % of the call: {name}"] = {
                    "value": v["overhead"], "met": v["overhead"] <= e["aims"]["overhead"]}
        c = full.get("cold_call")
        if c:
            a[f"same, first call of a new controller (plan computed): {c['variant']}"] = {
                "value": c["overhead"], "met": c["overhead"] <= e["aims"]["overhead"]}
    if full and "variants" in full:
        for name, v in full["variants"].items():
            if name.startswith("fastloop") and "flexible" in name:
                a[f"full controller 6 s run <= 6 ms: {name} (compiled loop)"] = {
                    "value_s": v["kernel_s"], "met": v["kernel_s"] <= AIMS["full_controller_s"]}
                a[f"full controller 6 s run <= 6 ms: {name} (whole call)"] = {
                    "value_s": v["median_s"], "met": v["median_s"] <= AIMS["full_controller_s"]}
    mj = results.get("mujoco")
    if mj and "ratio_mujoco_loop_over_fastloop" in mj:
        r = mj["ratio_mujoco_loop_over_fastloop"]
        a["MuJoCo / compiled path >= 20x (same rigid PD loop)"] = {"value": r,
                                                                   "met": r >= AIMS["mujoco_ratio"]}
        if "max_error_rad" in mj:
            e = mj["max_error_rad"]
            a["accuracy against the tight reference: compiled <= MuJoCo"] = {
                "value": e, "met": e["fastloop"] <= e["mujoco_loop"]}
    svr = results.get("svr")
    if svr and "results" in svr:
        for feats, v in svr["results"].items():
            a[f"SVR per tick >= 30x SVR.predict ({feats})"] = {
                "value": v["speedup_vs_svr_predict"],
                "met": v["speedup_vs_svr_predict"] >= AIMS["svr_ratio"]
                and v["max_abs_diff_V"] <= 1e-9}
    mc = results.get("montecarlo")
    if mc and "one_worker" in mc:
        if "1000" in mc["one_worker"]:
            t = mc["one_worker"]["1000"]["median_s"]
            a["1000 Monte Carlo runs <= 2 s on one core"] = {"value_s": t,
                                                           "met": t <= AIMS["mc_1000_s"]}
        if "marginal" in mc and len(mc["one_worker"]) >= 3:
            r = mc["marginal"]["spread"]
            a["Monte Carlo cost linear in N (cost per added run the same within 10 % between "
              "consecutive N)"] = {"value": r, "met": r <= 0.10}
        if "parallel" in mc:
            s = mc["parallel"]["speedup"]
            a["two workers >= 1.6x one"] = {"value": s, "met": s >= AIMS["mc_two_worker_speedup"]}
        if "cold_cli" in mc:
            c = mc["cold_cli"]
            s = c["speedup"]
            a[f"viscoarm montecarlo --n {c['n']}: two fresh workers >= 1.6x one, end to end"] = {
                "value": s, "met": s >= AIMS["mc_cold_two_worker_speedup"]}
    rp = results.get("reproduce")
    if rp and not rp.get("quick", True) and "cold" in rp:
        c, w = rp["cold"]["workloads"], rp["warm"]["workloads"]
        a["viscoarm reproduce cold <= 7.5 reference workloads"] = {
            "value": c, "met": c <= AIMS["reproduce_cold_workloads"]}
        a["viscoarm reproduce warm <= 0.15 reference workloads"] = {
            "value": w, "met": w <= AIMS["reproduce_warm_workloads"]}
        par = rp.get("aims", {}).get("parallel")
        if par:
            a["viscoarm reproduce: --jobs 2 >= 1.6x --jobs 1, cold"] = {
                "value": par["speedup"], "met": par["met"]}
    acc = results.get("accuracy")
    if acc and "tolerances" in acc:
        d, aim = acc["tolerances"]["default"], acc["aims"]["max_error_rad"]
        lim = " / ".join(f"{x:.0e}".replace("e-0", "e-") for x in aim)
        a[f"EXP4 max joint-angle error <= {lim} rad over the accuracy "
          f"benchmark's {acc['n_runs']} runs (exp_tolerance {d['tol_rad_per_s']:.2g} rad/s)"] = {
            "value": d["max_error_rad"], "met": d["runs_over_aim"] == 0}
    env = results.get("environments")
    if env and "ratio_single" in env:
        a["single environment >= 3x Reacher-v5 (steps/s)"] = {
            "value": env["ratio_single"], "met": env["ratio_single"] >= AIMS["env_single_ratio"]}
        a[f"vector environment (N = {env['n_vector']}) >= 30x Reacher-v5 sync (env-steps/s)"] = {
            "value": env["ratio_vector"], "met": env["ratio_vector"] >= AIMS["env_vector_ratio"]}
    return a


def _wl(t: float, w: float) -> str:
    """A time [s] beside its reference workloads."""
    return f"{t / w:.3g} wl"


def format_report(res: dict) -> str:
    """Plain-text report of :func:`run_benchmarks` (ratios first, then the details)."""
    m = res["machine"]
    L = [f"viscoarm bench ({'quick, ' if res['quick'] else ''}medians of {res['repeats']} "
         f"interleaved repetitions)",
         f"machine: {m.get('cpu', m.get('processor'))}, {m.get('cpu_count')} cores, "
         f"{m.get('platform')}, python {m.get('python')}, numba {m.get('numba')}, "
         f"mujoco {m.get('mujoco')}, load {m.get('load_average_1min', float('nan')):.2f}"
         + ("" if m.get("package_bytecode", True) else
            "; the package's bytecode is not compiled (each command compiles what it imports: "
            "about 0.1 s more per command; `python -m compileall` on the package, or "
            "`pip install .`, compiles it)")]
    ws = res.get("workload_s", {})
    rw = res.get("reference_workload")
    if rw:
        L.append(f"reference workload (wl: {rw['definition']}): "
                 + ", ".join(f"{t:.2f}" for t in rw["times_s"]) + " s, measured before the "
                 "first benchmark and after each; a benchmark's times in wl use the faster of "
                 "the two around it: " + ", ".join(f"{k} {v:.2f} s" for k, v in ws.items()))
    L.append("")
    r = res["results"]
    if "full" in r:
        f = r["full"]
        L.append(f"1. full controller ({f['controller']}), {f['duration_s']:.2f} s run, paper "
                 f"preset, SVR with {f['n_support']} support vectors")
        L.append(f"   {'variant':<52}{'call [ms]':>10}{'loop [ms]':>10}{'outside':>9}"
                 f"{'x real time':>13}{'max|dq| [rad]':>15}")
        for name, v in f["variants"].items():
            k = "-" if v["kernel_s"] is None else f"{1e3 * v['kernel_s']:.2f}"
            o = "-" if v.get("overhead") is None else f"{100 * v['overhead']:.0f} %"
            rt = v.get("kernel_realtime_factor", v["realtime_factor"])
            L.append(f"   {name:<52}{1e3 * v['median_s']:>10.2f}{k:>10}{o:>9}{rt:>13.0f}"
                     f"{v['max_dq_true_rad']:>15.2e}")
        c = f.get("cold_call")
        if c:
            L.append(f"   {c['variant'] + ', new controller':<52}{1e3 * c['median_s']:>10.2f}"
                     f"{1e3 * c['kernel_s']:>10.2f}{100 * c['overhead']:>7.0f} %")
        L.append("   (max|dq|: true angles against the RK4 reference run; 'x real time' uses the "
                 "compiled loop time where there is one; 'outside': the share of the call outside "
                 "the compiled loop, for repeated calls of one controller, whose feedforward plan "
                 "is kept, and for a new controller's first call)")
        e = f.get("exp4")
        if e:
            err = e.get("max_error_rad")
            es = "" if err is None else (f", max error {err[0]:.1e} / {err[1]:.1e} rad (aim "
                                         f"{e['aims']['max_error_rad'][0]:.0e} / "
                                         f"{e['aims']['max_error_rad'][1]:.0e})")
            sp = e.get("time_ratio_loop_spread")
            sps = "" if sp is None else f" ({sp[0]:.3f}-{sp[1]:.3f} over the repetitions)"
            L.append(f"   EXP4 against fused RK4: loop {e['time_ratio_loop']:.3f}x{sps}, call "
                     f"{e['time_ratio_call']:.3f}x (aim {e['aims']['time_ratio']:g}x){es}")
        if "full" in ws:
            L.append("   in reference workloads [1e-3 wl], call / loop: " + "; ".join(
                f"{n} {1e3 * v['median_s'] / ws['full']:.3f}"
                + ("" if v["kernel_s"] is None else f" / {1e3 * v['kernel_s'] / ws['full']:.3f}")
                for n, v in f["variants"].items()))
        acc = f.get("accuracy")
        if acc:
            L.append("   integration error on the run's own held torques, max |q_true - tight| "
                     "[rad] (link 1, link 2):")
            for name, v in acc["variants"].items():
                e = v["max_error_rad"]
                L.append(f"   {name:<52}{e[0]:>10.2e}{e[1]:>10.2e}  ({v['reference']})")
            if acc.get("reference_self_error_rad"):
                e, q = acc["reference_self_error_rad"], acc["encoder_count_rad"]
                L.append(f"   (flexible reference against half its substep: {e[0]:.1e}, {e[1]:.1e}; "
                         f"an encoder count is {q[0]:.1e}, {q[1]:.1e})")
        st = f.get("seed_statistics")
        if st:
            L.append(f"   RMSE over {st['n_seeds']} noise seeds [mrad] (mean +- std; mean paired "
                     f"difference to flexible RK4 +- its standard error):")
            for name, v in st.items():
                if name == "n_seeds":
                    continue
                m, sd, d = (1e3 * np.asarray(v[k]) for k in ("rmse_mean_rad", "rmse_std_rad",
                                                              "mean_diff_vs_rk4_rad"))
                se = 1e3 * np.asarray(v.get("diff_std_err_rad", [np.nan, np.nan]))
                L.append(f"   {name:<24} link 1 {m[0]:.3f} +- {sd[0]:.3f} ({d[0]:+.3f} +- "
                         f"{se[0]:.3f}), link 2 {m[1]:.3f} +- {sd[1]:.3f} ({d[1]:+.3f} +- "
                         f"{se[1]:.3f})")
    if "mujoco" in r:
        j = r["mujoco"]
        L.append("")
        if "skipped" in j:
            L.append(f"2. MuJoCo: skipped ({j['skipped']})")
        else:
            t = j["times_s"]
            L.append(f"2. rigid arm, PD loop, {j['n_ticks']} ticks, {j['mj_steps']} MuJoCo RK4 steps "
                     f"of 1 ms")
            L.append(f"   MuJoCo Python loop {1e3 * t['mujoco_loop']:.1f} ms | compiled "
                     f"{1e3 * t['fastloop']:.2f} ms (loop {1e3 * j['fastloop_kernel_s']:.2f} ms) | "
                     f"ratio {j['ratio_mujoco_loop_over_fastloop']:.1f}x "
                     f"({j['ratio_mujoco_loop_over_fastloop_kernel']:.1f}x loop only)")
            L.append(f"   mj_step alone {1e3 * t['mj_step_only']:.1f} ms; MuJoCo through the "
                     f"I/O protocol {1e3 * t['mujoco_protocol']:.1f} ms")
            if "mujoco" in ws:
                L.append("   in reference workloads: " + ", ".join(
                    f"{k} {_wl(v, ws['mujoco'])}" for k, v in t.items()))
            if "max_error_rad" in j:
                e = j["max_error_rad"]
                L.append(f"   max error vs solve_ivp DOP853 (rtol 1e-10) on the same held torques: "
                         f"MuJoCo {e['mujoco_loop']:.2e} rad, compiled {e['fastloop']:.2e} rad")
            rm = j["rmse_rad"]
            L.append(f"   RMSE MuJoCo {rm['mujoco_loop'][0]:.5f}/{rm['mujoco_loop'][1]:.5f}, "
                     f"compiled {rm['fastloop'][0]:.5f}/{rm['fastloop'][1]:.5f} rad")
    if "svr" in r:
        L.append("")
        if "skipped" in r["svr"]:
            L.append(f"3. SVR: skipped ({r['svr']['skipped']})")
        else:
            from .svr import format_bench
            L.append("3. " + format_bench(r["svr"]).replace("\n", "\n   "))
            if "svr" in ws:
                L.append("   in reference workloads [1e-9 wl] per tick, fast / SVR.predict: "
                         + ", ".join(f"{k} {1e3 * v['fast_us'] / ws['svr']:.3f} / "
                                     f"{1e3 * v['svr_predict_us'] / ws['svr']:.3f}"
                                     for k, v in r["svr"]["results"].items()))
    if "montecarlo" in r:
        c = r["montecarlo"]
        L.append("")
        L.append(f"4. Monte Carlo ({c['controller']}, default config), one worker:")
        w = ws.get("montecarlo", float("nan"))
        for n, v in c["one_worker"].items():
            L.append(f"   N = {n:>5}: {v['median_s']:.3f} s = {_wl(v['median_s'], w)}, "
                     f"{v['runs_per_s']:.0f} runs/s, {1e3 * v['s_per_run']:.2f} ms/run")
        L.append(f"   per-run cost largest / next largest N: {c['linearity']:.2f} (1 = linear)")
        if "fit" in c:
            L.append(f"   fit: {1e3 * c['fit']['overhead_s']:.1f} ms per study + "
                     f"{1e3 * c['fit']['s_per_run']:.3f} ms per run (largest residual "
                     f"{100 * c['fit']['max_rel_residual']:.1f} %)")
        if "marginal" in c:
            L.append("   cost per added run between consecutive N: "
                     + ", ".join(f"{1e3 * v:.3f}" for v in c["marginal"]["s_per_run"])
                     + f" ms (spread {100 * c['marginal']['spread']:.1f} %)")
        if "parallel" in c:
            p = c["parallel"]
            L.append(f"   N = {p['n']} on {p['workers']} warm workers: {p['median_s']:.3f} s "
                     f"({_wl(p['median_s'], w)}) vs {p['one_worker_s']:.3f} s "
                     f"({_wl(p['one_worker_s'], w)}): speed-up {p['speedup']:.2f}x")
        if "cold_cli" in c:
            p = c["cold_cli"]
            L.append(f"   viscoarm montecarlo --n {p['n']}, fresh processes end to end: "
                     f"--workers 1 {p['one_worker_s']:.2f} s ({_wl(p['one_worker_s'], w)}), "
                     f"--workers {p['workers']} {p['workers_s']:.2f} s "
                     f"({_wl(p['workers_s'], w)}): speed-up {p['speedup']:.2f}x")
    if "reproduce" in r:
        from .reproduce import format_bench as format_reproduce
        L.append("")
        L.append("5. " + format_reproduce([r["reproduce"]]).replace("\n", "\n   "))
    if "environments" in r:
        from .environments import format_bench as format_envs
        L.append("")
        L.append("6. " + format_envs(r["environments"]).replace("\n", "\n   "))
    if "realtime" in r:
        from .realtime import format_bench as format_realtime
        L.append("")
        L.append("7. " + format_realtime(r["realtime"]).replace("\n", "\n   "))
    if "device" in r:
        from .device import format_bench as format_device
        L.append("")
        L.append("8. " + format_device(r["device"]))
    if "accuracy" in r:
        from .accuracy import format_bench as format_accuracy
        L.append("")
        L.append("9. " + format_accuracy(r["accuracy"]))
    L.append("")
    L.append("aims:")
    for name, v in res["aims"].items():
        val = v.get("value_s", v.get("value"))
        if isinstance(val, float):
            val = f"{1e3 * val:.2f} ms" if "value_s" in v and val < 1 else f"{val:.3g}"
        L.append(f"   [{'met' if v['met'] else 'NOT met'}] {name}: {val}")
    return "\n".join(L)
